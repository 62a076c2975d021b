"""⊤ / ⊥ where the CNF is capped or has clauses longer than 2: a small DPLL (`_satisfiable`),
and on the Tseitin encoding of a tree's negation whether it can be false (`_falsifiable`)."""

from __future__ import annotations

from export.rules.atoms import _Atoms
from export.rules.formula import Formula, _deep


def _satisfiable(clauses: list[list[int]], n_vars: int, budget: int) -> bool | None:
    """DPLL with two watched literals, no learning: True / False, None when ``budget``
    decisions did not decide. Literals 2v (v true) / 2v + 1."""
    value = [-1] * n_vars
    watches: list[list[int]] = [[] for _ in range(2 * n_vars)]
    cls = [list(c) for c in clauses]
    trail: list[int] = []

    def val(x: int) -> int:
        v = value[x >> 1]
        return -1 if v < 0 else v ^ (x & 1)

    def assign(x: int) -> bool:
        v = val(x)
        if v == 0:
            return False
        if v < 0:
            value[x >> 1] = 1 ^ (x & 1)
            trail.append(x)
        return True

    for i, c in enumerate(cls):
        if not c:
            return False
        if len(c) == 1:
            if not assign(c[0]):
                return False
        else:
            watches[c[0]].append(i)
            watches[c[1]].append(i)

    def propagate(head: int) -> bool:
        while head < len(trail):
            false = trail[head] ^ 1
            head += 1
            ws, keep = watches[false], []
            for n, i in enumerate(ws):
                c = cls[i]
                if c[0] == false:
                    c[0], c[1] = c[1], c[0]
                if val(c[0]) == 1:
                    keep.append(i)
                    continue
                for j in range(2, len(c)):
                    if val(c[j]) != 0:
                        c[1], c[j] = c[j], c[1]
                        watches[c[1]].append(i)
                        break
                else:
                    keep.append(i)
                    if not assign(c[0]):
                        keep.extend(ws[n + 1 :])
                        watches[false] = keep
                        return False
            watches[false] = keep
        return True

    stack: list[tuple[int, int, bool]] = []  # (trail size before, literal, second branch)
    head, nxt = 0, 0
    while True:
        if not propagate(head):
            while stack:
                size, x, second = stack.pop()
                for y in trail[size:]:
                    value[y >> 1] = -1
                    nxt = min(nxt, y >> 1)
                del trail[size:]
                if not second:
                    stack.append((size, x ^ 1, True))
                    assign(x ^ 1)
                    head = size
                    break
            else:
                return False
            continue
        head = len(trail)
        while nxt < n_vars and value[nxt] >= 0:
            nxt += 1
        if nxt == n_vars:
            return True
        budget -= 1
        if budget < 0:
            return None
        stack.append((len(trail), 2 * nxt, False))
        assign(2 * nxt)


def _falsifiable(formula: Formula, atoms: _Atoms, budget: int) -> bool | None:
    """Can ``formula`` be false (with theory-consistent atoms)? DPLL on the Tseitin encoding of
    ¬φ, deciding atoms first: every gate is then fixed by propagation (a partial evaluation of
    the tree), so conflicts show as soon as the decided atoms settle φ."""
    n = len(atoms)
    clauses: list[list[int]] = [[a ^ 1, b] for a, bs in atoms.imp.items() for b in bs if not a & 1]
    gates = [n]

    def enc(node: Formula, negated: bool) -> int:
        op = node["op"]
        if op == "not":
            return enc(node["args"][0], not negated)
        if op in ("pred", "G", "F"):
            return atoms.lit(node, negated)
        g = 2 * gates[0]
        gates[0] += 1
        kids = [enc(a, negated) for a in node["args"]]
        if (op == "and") == negated:  # g ↔ ∨ kids: as ¬g ↔ ∧ ¬kids
            g, kids = g ^ 1, [k ^ 1 for k in kids]
        clauses.extend([g ^ 1, k] for k in kids)  # g ↔ ∧ kids
        clauses.append([g, *(k ^ 1 for k in kids)])
        return g if (op == "and") != negated else g ^ 1

    with _deep():
        root = enc(formula, True)  # ¬φ
    clauses.append([root])
    return _satisfiable(clauses, gates[0], budget)
