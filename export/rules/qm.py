"""Quine–McCluskey: the exact minimum CNF of each small connected residue of a CNF (at most
`CNFLimits.qm_max_atoms` atoms), assignments that break the theory as don't-cares."""

from __future__ import annotations

from export.rules.atoms import BOTTOM, Clause, _Atoms
from export.rules.cnf import CNFLimits, _Stats


def _prime_implicants(on: set[int], dc: set[int], k: int) -> list[tuple[int, int]]:
    """Prime implicants (value, mask of free bits) of the function on ∪ dc over k bits."""
    terms = {(v, 0) for v in on | dc}
    primes: set[tuple[int, int]] = set()
    while terms:
        merged: set[tuple[int, int]] = set()
        used: set[tuple[int, int]] = set()
        for v, mask in terms:
            for bit in range(k):
                b = 1 << bit
                if mask & b or v & b:
                    continue
                if (v | b, mask) in terms:
                    merged.add((v, mask | b))
                    used.add((v, mask))
                    used.add((v | b, mask))
        primes |= terms - used
        terms = merged
    return sorted(p for p in primes if any((m & ~p[1]) == p[0] for m in on))


def _min_cover(
    on: list[int], primes: list[tuple[int, int]], k: int, budget: int = 20_000
) -> list[tuple[int, int]]:
    """Fewest primes covering ``on`` (then fewest literals): branch and bound, greedy-seeded."""
    covers = {m: [i for i, (v, mask) in enumerate(primes) if (m & ~mask) == v] for m in on}
    cost = [k - bin(mask).count("1") for _, mask in primes]

    def score(sel: list[int]) -> tuple[int, int]:
        return len(sel), sum(cost[i] for i in sel)

    # greedy seed
    left, greedy = set(on), []
    while left:
        best = max(
            range(len(primes)),
            key=lambda i: (sum((m & ~primes[i][1]) == primes[i][0] for m in left), -cost[i]),
        )
        greedy.append(best)
        left = {m for m in left if best not in covers[m]}
    best_sel = [greedy]
    nodes = [0]

    def search(left: frozenset[int], sel: list[int]) -> None:
        nodes[0] += 1
        if nodes[0] > budget or len(sel) + (1 if left else 0) > len(best_sel[0]):
            return
        if not left:
            if score(sel) < score(best_sel[0]):
                best_sel[0] = list(sel)
            return
        m = min(left, key=lambda x: len(covers[x]))
        for i in sorted(covers[m], key=lambda i: cost[i]):
            v, mask = primes[i]
            search(frozenset(x for x in left if (x & ~mask) != v), [*sel, i])

    search(frozenset(on), [])
    return [primes[i] for i in best_sel[0]]


def _qm(clauses: list[Clause], atoms: _Atoms, limits: CNFLimits, stats: _Stats) -> list[Clause]:
    """Exact minimum CNF of each connected residue of ≤ `qm_max_atoms` atoms (atoms linked by a
    clause or by the theory); assignments that break the theory are don't-cares."""
    parent = list(range(len(atoms)))

    def find(i: int) -> int:
        while parent[i] != i:
            parent[i] = parent[parent[i]]
            i = parent[i]
        return i

    for c in clauses:
        xs = [x >> 1 for x in c]
        for y in xs[1:]:
            parent[find(y)] = find(xs[0])
    for a, bs in atoms.imp.items():
        for b in bs:
            parent[find(b >> 1)] = find(a >> 1)
    groups: dict[int, list[Clause]] = {}
    for c in clauses:
        groups.setdefault(find(next(iter(c)) >> 1), []).append(c)
    out: list[Clause] = []
    for group in groups.values():
        vars_ = sorted({x >> 1 for c in group for x in c})
        if len(group) < 2 or len(vars_) > limits.qm_max_atoms:
            out.extend(group)
            continue
        k = len(vars_)
        pos = {v: i for i, v in enumerate(vars_)}
        theory = [
            (pos[a >> 1], a & 1, pos[b >> 1], b & 1)
            for a, bs in atoms.imp.items()
            for b in bs
            if a >> 1 in pos and b >> 1 in pos and not a & 1
        ]

        local = [[(pos[x >> 1], x & 1) for x in c] for c in group]  # (bit, negated)
        zeros, dc = set(), set()
        for bits in range(1 << k):
            if any(bits >> i & 1 and not bits >> j & 1 for i, _, j, _ in theory):
                dc.add(bits)
            elif not all(any((bits >> i & 1) != neg for i, neg in c) for c in local):
                zeros.add(bits)
        if not zeros:  # ⊤ on this residue
            stats.qm_components += 1
            continue
        if len(zeros) + len(dc) == 1 << k:  # ⊥
            return list(BOTTOM)
        cover = _min_cover(sorted(zeros), _prime_implicants(zeros, dc, k), k)
        # an implicant of ¬f (bits fixed to `value`) is the clause of the complemented literals
        new = [
            frozenset(2 * vars_[i] + (value >> i & 1) for i in range(k) if not mask >> i & 1)
            for value, mask in cover
        ]
        if (len(new), sum(map(len, new))) <= (len(group), sum(map(len, group))):
            stats.qm_components += 1
            out.extend(new)
        else:
            out.extend(group)
    return out
