"""Predicate declarations: thresholds θ, inequality terms, the `Predicate` type and the
helpers the catalogue (`features.predicates.library`) is written with.

Semantics. A predicate's value at a step is ``tanh(k · margin)`` ∈ [-1, 1], positive = holds.
The margin is an OR of ANDs of inequality terms (``max_clauses min_terms``; almost every
predicate is a single term). A term ``lhs ≥ rhs`` has margin ``w·(lhs − rhs)`` (``≤``: ``w·(rhs −
lhs)``) with

    lhs = s  or  |s|                       (s a signal of `features.catalogue`)
    rhs = c + coef·θ [· s2] [+ max(σ·q, 0)² / (2·θ)]

so a term is true exactly when its inequality holds, and the positive weights w (which bring the
terms of a composite to a common unit) and k never change the sign: the crisp formula (h = ∞,
rules.json) is the printed `formula`. Flags (0/1) are ``flag ≥ 0.5`` with a large k. Temporal
structure (G/F) is not here; the network learns it.

The torch reference values (`Term.margin`, `Predicate.margin`, `Predicate.value`) import torch
inside, so that the declarations and the catalogue load without it.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

from features.catalogue import SIGNAL_INDEX, SIGNALS

if TYPE_CHECKING:
    from torch import Tensor

KINDS = ("action", "condition")
CATEGORIES = ("safety", "comfort", "efficiency", "environment")
_UNITS = {s.name: s.unit for s in SIGNALS}


class UnknownPredicateError(ValueError):
    """A predicate name that the catalogue does not define."""


class PredicateDefinitionError(ValueError):
    """A predicate declaration is inconsistent (raised at import time, so it never ships)."""


# ------------------------------------------------------------------------------ declarations
@dataclass(frozen=True)
class Theta:
    """A learnable threshold: init value, allowed range [lo, hi] (θ is clamped to it), unit."""

    name: str
    init: float
    lo: float
    hi: float
    unit: str


@dataclass(frozen=True)
class Term:
    """One inequality ``lhs op rhs`` as a margin (see the module docstring).

    lhs = |signal| if `absolute` else signal;
    rhs = const + coef·θ·[times] + [max(stop_sign·stopping, 0)² / (2·θ)]  (θ = `theta`).
    """

    signal: str
    op: str  # ">=" | "<="
    theta: str | None = None
    coef: float = 1.0
    const: float = 0.0
    times: str | None = None  # rhs θ is multiplied by this signal (θ is then a ratio)
    stopping: str | None = None  # rhs adds the braking distance of this speed at deceleration θ
    stop_sign: float = 1.0  # +1: max(q, 0); −1: max(−q, 0) (closing speed from a relative speed)
    absolute: bool = False
    weight: float = 1.0

    @property
    def sign(self) -> float:
        return 1.0 if self.op == ">=" else -1.0

    @property
    def kind(self) -> str:
        """Which vectorised branch of `PredicateLayer` evaluates it."""
        if self.stopping is not None:
            return "stopping"
        if self.times is not None:
            return "scaled"
        return "abs" if self.absolute else "linear"

    @property
    def signals(self) -> tuple[str, ...]:
        return tuple(s for s in (self.signal, self.times, self.stopping) if s is not None)

    def margin(self, values: Mapping[str, Tensor], theta: Mapping[str, Tensor]) -> Tensor:
        """Reference margin (unweighted units × weight) from named signal tensors and θ."""
        import torch

        s = values[self.signal]
        lhs = s.abs() if self.absolute else s
        rhs = torch.full_like(s, self.const)
        if self.stopping is not None:
            q = torch.relu(self.stop_sign * values[self.stopping])
            rhs = rhs + q * q / (2.0 * theta[self.theta])
        elif self.theta is not None:
            th = self.coef * theta[self.theta]
            rhs = rhs + (th * values[self.times] if self.times is not None else th)
        return self.weight * self.sign * (lhs - rhs)

    def render(self, theta: Mapping[str, float] | None = None) -> str:
        """The inequality as text; with `theta` values, the numbers instead of θ names."""
        if _UNITS.get(self.signal) == "flag" and self.theta is None and self.const == 0.5:
            return self.signal if self.op == ">=" else f"¬{self.signal}"
        lhs = f"|{self.signal}|" if self.absolute else self.signal
        if theta is None or self.theta is None:
            th = f"θ_{self.theta}"
        else:
            th = f"{theta[self.theta]:.4g}"
        parts: list[tuple[float, str]] = []  # (sign, text)
        if self.stopping is not None:
            q = self.stopping if self.stop_sign > 0 else f"max(−{self.stopping}, 0)"
            parts.append((1.0, f"{q}²/(2·{th})"))
        elif self.theta is not None:
            mag = abs(self.coef)
            text = th if mag == 1.0 else f"{mag:g}·{th}"
            text = f"{text}·{self.times}" if self.times else text
            parts.append((math.copysign(1.0, self.coef), text))
        if self.const != 0.0 or not parts:
            parts.append((math.copysign(1.0, self.const), f"{abs(self.const):g}"))
        rhs = ("−" if parts[0][0] < 0 else "") + parts[0][1]
        for sgn, text in parts[1:]:
            rhs += f" {'+' if sgn > 0 else '−'} {text}"
        return f"{lhs} {'≥' if self.op == '>=' else '≤'} {rhs}"


@dataclass(frozen=True)
class Predicate:
    """One predicate: declaration + documented examples (a step where it holds / does not)."""

    name: str
    kind: str  # "action" | "condition"
    category: str  # "safety" | "comfort" | "efficiency" | "environment"
    description: str
    scale: float  # k, in 1 / (unit of the margin)
    clauses: tuple[tuple[Term, ...], ...]  # OR over clauses of AND over terms
    thetas: tuple[Theta, ...]
    true_example: Mapping[str, float]  # signal values (all it reads) where it holds at init θ
    false_example: Mapping[str, float]  # … and where it does not
    signals: tuple[str, ...] = field(init=False)  # signals read, in first-use order
    formula: str = field(init=False)  # crisp formula, e.g. "ttc ≥ θ_ttc"

    def __post_init__(self) -> None:
        terms = [t for clause in self.clauses for t in clause]
        signals = tuple(dict.fromkeys(s for t in terms for s in t.signals))
        object.__setattr__(self, "signals", signals)
        object.__setattr__(self, "formula", self.render())
        self._check(terms)

    def _check(self, terms: list[Term]) -> None:
        def fail(msg: str) -> None:
            raise PredicateDefinitionError(f"predicate {self.name}: {msg}")

        if self.kind not in KINDS or self.category not in CATEGORIES:
            fail(f"kind {self.kind!r} / category {self.category!r}; "
                 f"expected one of {KINDS} / {CATEGORIES}")
        if not self.scale > 0:
            fail(f"scale k must be > 0, got {self.scale}")
        unknown = [s for s in self.signals if s not in SIGNAL_INDEX]
        if unknown:
            fail(f"reads {unknown}, which features/catalogue.py does not define")
        names = {th.name for th in self.thetas}
        used = {t.theta for t in terms if t.theta is not None}
        if used != names or len(names) != len(self.thetas):
            fail(f"θ declared {sorted(names)} but terms use {sorted(used)}")
        for th in self.thetas:
            if not th.lo <= th.init <= th.hi:
                fail(f"θ_{th.name} init {th.init} outside [{th.lo}, {th.hi}]")
        for t in terms:
            if t.op not in (">=", "<=") or not t.weight > 0:
                fail(f"term {t}: op must be >= or <=, weight > 0")
            if t.absolute and t.kind != "abs":
                fail(f"term {t}: |·| only on plain terms")
            if (t.times or t.stopping) and t.theta is None:
                fail(f"term {t}: `times`/`stopping` need a θ")
            if t.stopping and next(x for x in self.thetas if x.name == t.theta).lo <= 0:
                fail(f"term {t}: braking-distance θ must have lo > 0")
        for example in (self.true_example, self.false_example):
            if set(example) != set(self.signals):
                fail(f"example {dict(example)} must give exactly the signals {self.signals}")

    @property
    def theta_init(self) -> dict[str, float]:
        return {th.name: th.init for th in self.thetas}

    def render(self, theta: Mapping[str, float] | None = None) -> str:
        """Crisp formula text (θ names, or the numbers of `theta`)."""
        clauses = [" ∧ ".join(t.render(theta) for t in clause) for clause in self.clauses]
        if len(clauses) == 1:
            return clauses[0]
        return " ∨ ".join(f"({c})" if " ∧ " in c else c for c in clauses)

    def margin(
        self, values: Mapping[str, Tensor], theta: Mapping[str, Tensor | float] | None = None
    ) -> Tensor:
        """Reference torch margin (positive = holds) from named signal tensors; θ default init."""
        import torch

        th = {k: torch.as_tensor(v) for k, v in (theta or self.theta_init).items()}
        per_clause = [
            torch.stack([t.margin(values, th) for t in clause]).amin(0) for clause in self.clauses
        ]
        return torch.stack(per_clause).amax(0)

    def value(
        self, values: Mapping[str, Tensor], theta: Mapping[str, Tensor | float] | None = None
    ) -> Tensor:
        """Reference torch value tanh(k·margin) ∈ [-1, 1]."""
        import torch

        return torch.tanh(self.scale * self.margin(values, theta))

    def manifest_entry(self) -> dict[str, Any]:
        return {
            "name": self.name,
            "kind": self.kind,
            "category": self.category,
            "signals": list(self.signals),
            "formula": self.formula,
            "description": self.description,
            "thetas": [
                {"name": th.name, "init": th.init, "range": [th.lo, th.hi], "unit": th.unit}
                for th in self.thetas
            ],
            "scale": self.scale,
        }


# ------------------------------------------------------------------------------ helpers to declare
def ge(signal: str, theta: str | None = None, **kw: Any) -> Term:
    """``signal ≥ rhs`` (see `Term` for the keyword arguments)."""
    return Term(signal, ">=", theta, **kw)


def le(signal: str, theta: str | None = None, **kw: Any) -> Term:
    """``signal ≤ rhs``."""
    return Term(signal, "<=", theta, **kw)


def flag(signal: str, weight: float = 1.0) -> Term:
    """The 0/1 signal is set (``signal ≥ 0.5``)."""
    return ge(signal, const=0.5, weight=weight)


def no_flag(signal: str, weight: float = 1.0) -> Term:
    """The 0/1 signal is clear (``signal ≤ 0.5``)."""
    return le(signal, const=0.5, weight=weight)


th = Theta  # short name for the declarations of the catalogue


def _p(
    name: str,
    kind: str,
    category: str,
    k: float,
    margin: Term | Sequence[Term] | tuple[str, Sequence[Sequence[Term]]],
    thetas: Sequence[Theta],
    true: Mapping[str, float],
    false: Mapping[str, float],
    description: str,
) -> Predicate:
    """Declare a predicate; `margin` is a term, a list of terms (∧) or ``any_of(...)`` (∨ of ∧)."""
    if isinstance(margin, Term):
        clauses: tuple[tuple[Term, ...], ...] = ((margin,),)
    elif isinstance(margin, tuple) and margin and margin[0] == "any":
        clauses = tuple(tuple(c) for c in margin[1])
    else:
        clauses = (tuple(margin),)  # type: ignore[arg-type]
    return Predicate(name, kind, category, description, k, clauses, tuple(thetas), true, false)


def any_of(*clauses: Sequence[Term]) -> tuple[str, Sequence[Sequence[Term]]]:
    return ("any", clauses)
