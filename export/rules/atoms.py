"""The CNF simplifier's atoms and the theory between them; a literal is an int (2i = atom i,
2i + 1 = ¬atom i), a clause a frozenset of literals.

A predicate under its temporal operators is one Boolean atom. On a finite window the temporal
classes are ``p`` (x₀), ``G p`` (min), ``F p`` (max) and any mix of G and F, which is the last
step's value (``G F p = F G p = x_{T−1}``): mixed atoms are written ``["G", "F"]``. Between atoms
of one predicate the theory ``G p → p → F p`` and ``G p → G F p → F p`` holds; the CNF
simplifier uses it (and only matters where one predicate appears under several operators, i.e.
in the ensemble). An atom is true when its value is > 0.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

from export.rules.formula import Formula, Literal

_CLASS_RANK = {(): 0, ("G",): 1, ("F",): 2, ("G", "F"): 3}
# a ⇒ b between temporal classes of one predicate (value > 0 at t = 0)
_CLASS_IMPLIES = {
    (("G",), ()),
    ((), ("F",)),
    (("G",), ("G", "F")),
    (("G", "F"), ("F",)),
    (("G",), ("F",)),
}


def _canonical(ops: Sequence[str]) -> tuple[str, ...]:
    kinds = set(ops)
    return () if not kinds else (ops[0],) if len(kinds) == 1 else ("G", "F")


def _atom_of(node: Formula) -> tuple[str, int, tuple[str, ...]]:
    """(predicate, member whose θ it reads or −1 for a shared atom, temporal class)."""
    ops: list[str] = []
    while node["op"] in ("G", "F"):
        ops.append(node["op"])
        node = node["args"][0]
    if node["op"] != "pred":
        raise ValueError(
            "CNF: a temporal operator over a compound formula is not an atom "
            "(the network only puts G/F directly on predicates)"
        )
    return node["name"], int(node.get("member", -1)), _canonical(ops)


class _Atoms:
    """Atom table: literal 2i = atom i, 2i + 1 = ¬atom i; atoms sorted by predicate order (the
    model's names, else alphabetical), member, then temporal class, so sorted literals read in
    order.

    ``strength``: predicate → member → rank r, for predicates that rise monotonically with r
    (direction × θ, `ensemble_theory`): where r_i ≤ r_j, p read with member i's θ is ≤ p with
    member j's at every input, so each temporal class of the first implies that of the second.
    """

    def __init__(
        self,
        formula: Formula,
        order: Sequence[str] | None,
        strength: Mapping[str, Mapping[int, float]] | None = None,
    ) -> None:
        keys: set[tuple[str, int, tuple[str, ...]]] = set()
        stack = [formula]
        while stack:
            node = stack.pop()
            if node["op"] in ("pred", "G", "F"):
                keys.add(_atom_of(node))
            else:
                stack.extend(node.get("args", []))
        rank = {n: i for i, n in enumerate(order or ())}
        self.keys = sorted(
            keys, key=lambda k: (rank.get(k[0], len(rank)), k[0], k[1], _CLASS_RANK[k[2]])
        )
        self.index = {k: i for i, k in enumerate(self.keys)}
        # theory: imp[l] = literals of the same predicate (and θ) that l implies (both polarities)
        self.imp: dict[int, set[int]] = {}
        strength = strength or {}

        def below(name: str, mi: int, mj: int) -> bool:  # p with θ_i ≤ p with θ_j everywhere
            if mi == mj:
                return True
            r = strength.get(name)
            return r is not None and mi in r and mj in r and r[mi] <= r[mj]

        for i, (name_i, mi, ci) in enumerate(self.keys):
            for j, (name_j, mj, cj) in enumerate(self.keys):
                if (
                    i != j
                    and name_i == name_j
                    and (ci == cj or (ci, cj) in _CLASS_IMPLIES)
                    and below(name_i, mi, mj)
                ):
                    self.imp.setdefault(2 * i, set()).add(2 * j)  # a ⇒ b
                    self.imp.setdefault(2 * j + 1, set()).add(2 * i + 1)  # ¬b ⇒ ¬a
        self.impby: dict[int, set[int]] = {}
        for a, bs in self.imp.items():
            for b in bs:
                self.impby.setdefault(b, set()).add(a)

    def __len__(self) -> int:
        return len(self.keys)

    def lit(self, node: Formula, negated: bool) -> int:
        return 2 * self.index[_atom_of(node)] + int(negated)

    def literal(self, lit: int) -> Literal:
        name, member, cls = self.keys[lit >> 1]
        out: Literal = {"predicate": name, "temporal": list(cls), "negated": bool(lit & 1)}
        if member >= 0:
            out["member"] = member
        return out


Clause = frozenset[int]
BOTTOM: list[Clause] = [frozenset()]  # ⊥: one empty clause; ⊤: no clauses
