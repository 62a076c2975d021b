"""Tree → CNF under `CNFLimits`: negations pushed to the atoms, ∨ distributed over ∧, and the
2-SAT pass. The converter and the 2-SAT pass call each other (the converter shrinks large parts
with the pass, the pass subsumes with the converter's theory), so they share this module."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from export.rules.atoms import BOTTOM, Clause, _Atoms
from export.rules.formula import Formula


@dataclass(frozen=True)
class CNFLimits:
    """Caps of the tree → CNF conversion (distributing ∨ over ∧ can grow exponentially).

    ``max_clauses`` / ``max_literals`` bound every intermediate CNF; ``max_pairs`` bounds the
    clause pairs one distribution step may form (the work), so a blow-up stops early
    (docs/tuning.md, "CNF distribution cap").
    """

    max_clauses: int = 5000
    max_literals: int = 50_000
    max_pairs: int = 200_000
    qm_max_atoms: int = 8  # exact Quine–McCluskey on connected residues of at most this many atoms
    sat_budget: int = 20_000  # DPLL decisions for ⊤/⊥ of a capped formula


DEFAULT_LIMITS = CNFLimits()


class CNFCapped(Exception):
    """The CNF would exceed `CNFLimits` (internal: the tree stays the stored form)."""


class _Converter:
    def __init__(self, atoms: _Atoms, limits: CNFLimits) -> None:
        self.atoms, self.limits = atoms, limits
        self.theory = bool(atoms.imp)
        self.presimplify = 4  # clauses of a disjunct from which it is simplified first

    def _reduce(self, c: Clause) -> Clause | None:
        """Modulo the theory: None if c is valid (¬l ⇒ m ∈ c), else c less literals l ⇒ m ∈ c."""
        if not self.theory:
            return c
        drop = set()
        for lit in c:
            if not self.atoms.imp.get(lit ^ 1, set()).isdisjoint(c):
                return None
            if not self.atoms.imp.get(lit, set()).isdisjoint(c):
                drop.add(lit)
        return c - drop if drop else c

    def subsume(self, clauses: Any) -> list[Clause]:
        """Drop duplicate and subsumed clauses (d ⊆ c, modulo the theory)."""
        uniq = sorted(set(clauses), key=lambda c: (len(c), sorted(c)))
        if uniq and not uniq[0]:
            return list(BOTTOM)
        kept: list[Clause] = []
        occ: dict[int, list[Clause]] = {}  # each kept clause indexed by its smallest literal
        for c in uniq:
            cs = c
            if self.theory:  # literals that imply one of c's: a clause of them implies c
                cs = c.union(*(self.atoms.impby.get(x, ()) for x in c))
            if any(d <= cs for x in cs for d in occ.get(x, ())):
                continue
            kept.append(c)
            occ.setdefault(min(c), []).append(c)
        return kept

    def _check(self, clauses: list[Clause]) -> list[Clause]:
        lim = self.limits
        if len(clauses) > lim.max_clauses:
            raise CNFCapped(f"more than {lim.max_clauses} clauses")
        if sum(map(len, clauses)) > lim.max_literals:
            raise CNFCapped(f"more than {lim.max_literals} literals")
        return clauses

    def _product(self, a: list[Clause], b: list[Clause]) -> list[Clause]:
        """(∧ a) ∨ (∧ b) = ∧ {x ∪ y}, without valid clauses."""
        if len(a) * len(b) > self.limits.max_pairs:
            raise CNFCapped(
                f"a distribution step of {len(a)} × {len(b)} clauses "
                f"(> {self.limits.max_pairs} pairs)"
            )
        out: set[Clause] = set()
        for x in a:
            for y in b:
                small, big = (x, y) if len(x) <= len(y) else (y, x)
                if any(lit ^ 1 in big for lit in small):
                    continue
                c = self._reduce(x | y)
                if c is not None:
                    out.add(c)
            if len(out) > self.limits.max_clauses:
                raise CNFCapped(f"more than {self.limits.max_clauses} clauses")
        return self._check(self.subsume(out))

    def clauses(self, node: Formula, negated: bool = False) -> list[Clause]:
        op = node["op"]
        if op == "not":
            return self.clauses(node["args"][0], not negated)
        if op in ("pred", "G", "F"):
            return [frozenset([self.atoms.lit(node, negated)])]
        if op not in ("and", "or"):
            raise ValueError(f"formula node with unknown op {op!r}")
        parts = [self.clauses(a, negated) for a in node["args"]]
        if (op == "and") != negated:  # a conjunction: union
            union = self.subsume(c for p in parts for c in p)
            if len(union) > self.limits.max_clauses:
                # too many (an ensemble's members flatten into one ∧ of ~10 × 780 pair
                # clauses): the 2-SAT pass shrinks them to what they force (~40 unit clauses
                # a member), an equivalent CNF
                union = _two_sat(union, self.atoms, self, _Stats())
            return self._check(union)
        # a disjunction: distribute, smallest parts first; a part of several clauses is first
        # simplified by the 2-SAT pass (a ⊥ part drops out, forced literals shrink the product)
        parts = [
            _two_sat(p, self.atoms, self, _Stats()) if len(p) >= self.presimplify else p
            for p in parts
        ]
        acc = list(BOTTOM)
        for p in sorted(parts, key=len):
            acc = self._product(acc, p)
            if not acc:  # ⊤ absorbs the rest
                break
        return acc


def _bits(lits: Any) -> int:
    m = 0
    for x in lits:
        m |= 1 << x
    return m


def _closure(n_nodes: int, edges: dict[int, set[int]]) -> tuple[list[int], list[int], list[int]]:
    """SCCs (Tarjan, iterative) and reachability bitsets of an implication graph.

    Returns (comp [node] → SCC id, comp_reach [SCC] → bitset of nodes reachable from it,
    reach [node] → the same per node). SCC ids come out in reverse topological order.
    """
    index = [-1] * n_nodes
    low = [0] * n_nodes
    on = [False] * n_nodes
    comp = [-1] * n_nodes
    stack: list[int] = []
    comps: list[list[int]] = []
    counter = 0
    for root in range(n_nodes):
        if index[root] >= 0:
            continue
        work = [(root, iter(edges.get(root, ())))]
        index[root] = low[root] = counter
        counter += 1
        stack.append(root)
        on[root] = True
        while work:
            v, it = work[-1]
            pushed = False
            for w in it:
                if index[w] < 0:
                    index[w] = low[w] = counter
                    counter += 1
                    stack.append(w)
                    on[w] = True
                    work.append((w, iter(edges.get(w, ()))))
                    pushed = True
                    break
                if on[w]:
                    low[v] = min(low[v], index[w])
            if pushed:
                continue
            work.pop()
            if work:
                low[work[-1][0]] = min(low[work[-1][0]], low[v])
            if low[v] == index[v]:
                members = []
                while True:
                    w = stack.pop()
                    on[w] = False
                    comp[w] = len(comps)
                    members.append(w)
                    if w == v:
                        break
                comps.append(members)
    comp_reach = [0] * len(comps)
    for cid, members in enumerate(comps):  # sinks first
        r = _bits(members)
        for v in members:
            for w in edges.get(v, ()):
                if comp[w] != cid:
                    r |= comp_reach[comp[w]]
        comp_reach[cid] = r
    return comp, comp_reach, [comp_reach[comp[v]] for v in range(n_nodes)]


@dataclass
class _Stats:
    clauses_in: int = 0
    forced: int = 0
    redundant: int = 0
    strengthened: int = 0
    qm_components: int = 0

    def as_dict(self) -> dict[str, int]:
        return dict(self.__dict__)


def _two_sat(clauses: list[Clause], atoms: _Atoms, conv: _Converter, stats: _Stats) -> list[Clause]:
    """Unit propagation and the implication graph of the 2-literal clauses (+ the theory):
    forced literals, ⊥ (x ≡ ¬x), redundant binary clauses (transitive reduction), and longer
    clauses implied by (or strengthened with) the implications."""
    n_nodes = 2 * len(atoms)
    true: set[int] = set()
    for _ in range(100):
        if clauses == BOTTOM:
            return list(BOTTOM)
        edges: dict[int, set[int]] = {a: set(bs) for a, bs in atoms.imp.items()}
        binary = [c for c in clauses if len(c) == 2]
        for c in binary:
            a, b = sorted(c)
            edges.setdefault(a ^ 1, set()).add(b)
            edges.setdefault(b ^ 1, set()).add(a)
        comp, comp_reach, reach = _closure(n_nodes, edges)
        if any(comp[2 * i] == comp[2 * i + 1] for i in range(len(atoms))):
            return list(BOTTOM)
        forced = {next(iter(c)) for c in clauses if len(c) == 1}
        forced |= {x ^ 1 for x in range(n_nodes) if reach[x] >> (x ^ 1) & 1}  # x ⇒ ¬x
        forced -= true
        if forced:
            mask = 0
            for x in forced:
                mask |= reach[x]
            new = {x for x in range(n_nodes) if mask >> x & 1}
            if any(x ^ 1 in new or x ^ 1 in true for x in new):
                return list(BOTTOM)
            true |= new
            kept = []
            for c in clauses:
                if not c.isdisjoint(true):
                    continue
                c = frozenset(x for x in c if x ^ 1 not in true)
                if not c:
                    return list(BOTTOM)
                kept.append(c)
            clauses = conv.subsume(kept)
            continue
        changed = False
        # longer clauses: drop if (l1 ∨ l2) ⊆ c is implied (¬l1 ⇒ l2); drop l1 if l1 ⇒ l2 ∈ c
        out: list[Clause] = []
        for c in clauses:
            if len(c) <= 2:
                out.append(c)
                continue
            m = _bits(c)
            if any(reach[x ^ 1] & (m & ~(1 << x)) for x in c):
                stats.redundant += 1
                changed = True
                continue
            keep = set(c)
            for x in sorted(c):
                if reach[x] & _bits(keep - {x}):
                    keep.discard(x)
            if len(keep) < len(c):
                stats.strengthened += 1
                changed = True
            out.append(frozenset(keep))
        if changed:
            clauses = conv.subsume(out)
            continue
        # binary clauses: transitive reduction of the condensation (a DAG): drop ¬a → b when b
        # is reachable through another successor, or when another clause / the theory gives the
        # same SCC edge
        succ: dict[int, set[int]] = {}
        for v, ws in edges.items():
            for w in ws:
                if comp[v] != comp[w]:
                    succ.setdefault(comp[v], set()).add(comp[w])
        theory_edges = {(comp[a], comp[b]) for a, bs in atoms.imp.items() for b in bs}
        groups: set[frozenset[tuple[int, int]]] = set()
        redundant = set()
        for c in sorted(binary, key=sorted):
            a, b = sorted(c)
            u, v = comp[a ^ 1], comp[b]
            if u == v:
                continue
            if any(w != v and comp_reach[w] >> b & 1 for w in succ.get(u, ())):
                redundant.add(c)
                continue
            key = frozenset({(u, v), (comp[b ^ 1], comp[a])})
            if (u, v) in theory_edges or key in groups:
                redundant.add(c)
                continue
            groups.add(key)
        stats.redundant += len(redundant)
        clauses = [c for c in clauses if c not in redundant]
        break
    # forced literals become unit clauses, less those the theory derives from another one
    stats.forced += len(true)
    units = [
        frozenset([x])
        for x in sorted(true)
        if not any(x in atoms.imp.get(y, ()) for y in true if y != x)
    ]
    return conv.subsume(units + clauses)
