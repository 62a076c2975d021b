"""The predicate catalogue: 20 action + 63 condition predicates over one step's signals.

One definition, three uses (DESIGN §4): each `Predicate` below is declared once — name, kind,
category, learnable thresholds θ (init, range, unit), fixed scale k and its margin as a small
formula — and that declaration gives the manifest entry and the rule text (`formula`), the
torch value (`Predicate.value`, a per-predicate reference) and the vectorised, ONNX-exportable
`PredicateLayer` that training and the scorer run.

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

Scale k: ``1 / (a typical deviation of the signal around its threshold)``, so one typical
deviation gives tanh(1) ≈ 0.76 (distances of tens of metres: 0.1 /m; accelerations: 1–2 s²/m;
yaw rates: 10 s/rad; flags: 10, i.e. ±0.9999).

Order: `CATALOGUE` is actions first (the 20 that every model uses), then the conditions in the
groups of PREDICATES.md (traffic control, road & route, vehicles, VRU & static, ego state).
"""

from __future__ import annotations

import difflib
import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import torch
from torch import Tensor, nn

from features.catalogue import DIST_CAP_M, SIGNAL_INDEX, SIGNAL_NAMES, SIGNALS

if TYPE_CHECKING:
    from common.config import PredicatesConfig

KINDS = ("action", "condition")
CATEGORIES = ("safety", "comfort", "efficiency", "environment")
FLAG_K = 10.0  # scale of pure flag predicates: tanh(±5) = ±0.9999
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
        th = {k: torch.as_tensor(v) for k, v in (theta or self.theta_init).items()}
        per_clause = [
            torch.stack([t.margin(values, th) for t in clause]).amin(0) for clause in self.clauses
        ]
        return torch.stack(per_clause).amax(0)

    def value(
        self, values: Mapping[str, Tensor], theta: Mapping[str, Tensor | float] | None = None
    ) -> Tensor:
        """Reference torch value tanh(k·margin) ∈ [-1, 1]."""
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


th = Theta  # short name for the declarations below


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


ACT, COND = KINDS
SAF, COM, EFF, ENV = CATEGORIES
HALF_PI = math.pi / 2

# ------------------------------------------------------------------------------ 20 actions
ACTIONS: tuple[Predicate, ...] = (
    _p("InDrivable", ACT, SAF, 2.0, ge("drivable_margin", "margin", coef=-1.0),
       [th("margin", 0.3, 0.1, 0.5, "m")],
       {"drivable_margin": 1.0}, {"drivable_margin": -1.0},
       "The ego footprint is inside the drivable area, or out by at most θ."),
    _p("NoCollision", ACT, SAF, 2.0,
       [*(ge(d, "clearance") for d in
          ("dist_vehicle", "dist_pedestrian", "dist_bicycle", "dist_static")),
        no_flag("collision", weight=4.0)],
       [th("clearance", 0.0, 0.0, 0.5, "m")],
       {"dist_vehicle": 5.0, "dist_pedestrian": 8.0, "dist_bicycle": 20.0, "dist_static": 3.0,
        "collision": 0.0},
       {"dist_vehicle": 0.0, "dist_pedestrian": 8.0, "dist_bicycle": 20.0, "dist_static": 3.0,
        "collision": 1.0},
       "The footprint keeps more than θ from every vehicle, VRU and static object (dist_static "
       "covers cones and barriers too) and overlaps no agent box."),
    _p("SafeTTC", ACT, SAF, 1.0, ge("ttc", "ttc"), [th("ttc", 3.0, 1.0, 5.0, "s")],
       {"ttc": 5.0}, {"ttc": 1.0},
       "Time to collision with anything in the ego's path is at least θ."),
    _p("SpeedLimit", ACT, SAF, 1.0, le("speed_over_limit", "tolerance"),
       [th("tolerance", 0.5, 0.0, 3.0, "m/s")],
       {"speed_over_limit": -2.0}, {"speed_over_limit": 3.0},
       "Speed is at most the lane's speed limit + θ."),
    _p("Comfortable", ACT, COM, 1.0,
       [le("accel_lon", "forward"), ge("accel_lon", "backward", coef=-1.0),
        le("accel_lat", "left"), ge("accel_lat", "right", coef=-1.0)],
       [th("forward", 1.0, 0.0, 5.0, "m/s^2"), th("backward", 1.0, 0.0, 5.0, "m/s^2"),
        th("left", 0.5, 0.0, 5.0, "m/s^2"), th("right", 0.5, 0.0, 5.0, "m/s^2")],
       {"accel_lon": 0.2, "accel_lat": 0.1}, {"accel_lon": -3.0, "accel_lat": 0.0},
       "Forward, backward, left and right acceleration each stay within their θ."),
    _p("SmoothSteering", ACT, COM, 3.0, le("yaw_accel", "yaw_accel", absolute=True),
       [th("yaw_accel", 0.3, 0.1, 2.0, "rad/s^2")],
       {"yaw_accel": 0.0}, {"yaw_accel": -1.0},
       "The absolute yaw acceleration is at most θ."),
    _p("AccelerateNormal", ACT, COM, 2.0, ge("accel_lon", "accel"),
       [th("accel", 0.5, 0.2, 2.0, "m/s^2")],
       {"accel_lon": 1.0}, {"accel_lon": 0.0},
       "The ego accelerates by at least θ."),
    _p("AccelerateHard", ACT, COM, 1.0, ge("accel_lon", "accel"),
       [th("accel", 2.5, 1.5, 4.0, "m/s^2")],
       {"accel_lon": 3.5}, {"accel_lon": 1.0},
       "The ego accelerates hard, by at least θ."),
    _p("DecelerateNormal", ACT, COM, 2.0, le("accel_lon", "decel", coef=-1.0),
       [th("decel", 0.5, 0.2, 2.0, "m/s^2")],
       {"accel_lon": -1.0}, {"accel_lon": 0.0},
       "The ego decelerates by at least θ."),
    _p("DecelerateHard", ACT, SAF, 1.0, le("accel_lon", "decel", coef=-1.0),
       [th("decel", 3.0, 2.0, 5.0, "m/s^2")],
       {"accel_lon": -4.5}, {"accel_lon": -1.0},
       "The ego brakes hard, by at least θ."),
    _p("Cruise", ACT, EFF, 3.0,
       [le("accel_lon", "accel", absolute=True), ge("speed", const=1.0, weight=0.33)],
       [th("accel", 0.3, 0.1, 1.0, "m/s^2")],
       {"accel_lon": 0.0, "speed": 10.0}, {"accel_lon": 1.0, "speed": 10.0},
       "The ego keeps its speed (|a_lon| ≤ θ) while moving faster than 1 m/s."),
    _p("Stop", ACT, EFF, 3.0, le("speed", "speed"), [th("speed", 0.3, 0.1, 1.0, "m/s")],
       {"speed": 0.1}, {"speed": 2.0},
       "The ego is (nearly) stopped: speed at most θ."),
    _p("Start", ACT, EFF, 1.0, ge("speed", "speed"), [th("speed", 1.5, 0.5, 4.0, "m/s")],
       {"speed": 3.0}, {"speed": 0.0},
       "The ego moves at least θ (used with F after a stop)."),
    _p("TurnLeft", ACT, ENV, 10.0, ge("yaw_rate", "rate"), [th("rate", 0.1, 0.05, 0.5, "rad/s")],
       {"yaw_rate": 0.3}, {"yaw_rate": 0.0},
       "The ego turns left: yaw rate at least θ."),
    _p("TurnRight", ACT, ENV, 10.0, le("yaw_rate", "rate", coef=-1.0),
       [th("rate", 0.1, 0.05, 0.5, "rad/s")],
       {"yaw_rate": -0.3}, {"yaw_rate": 0.0},
       "The ego turns right: yaw rate at most −θ."),
    _p("ChangeLaneLeft", ACT, EFF, 1.0,
       ge("lateral_from_start_lane", "fraction", times="lane_width"),
       [th("fraction", 0.5, 0.3, 0.9, "lane widths")],
       {"lateral_from_start_lane": 3.0, "lane_width": 3.5},
       {"lateral_from_start_lane": 0.2, "lane_width": 3.5},
       "The ego has moved left of its start lane's centre line by at least θ lane widths."),
    _p("ChangeLaneRight", ACT, EFF, 1.0,
       le("lateral_from_start_lane", "fraction", coef=-1.0, times="lane_width"),
       [th("fraction", 0.5, 0.3, 0.9, "lane widths")],
       {"lateral_from_start_lane": -3.0, "lane_width": 3.5},
       {"lateral_from_start_lane": 0.2, "lane_width": 3.5},
       "The ego has moved right of its start lane's centre line by at least θ lane widths."),
    _p("CenterInLane", ACT, COM, 2.0, le("lane_offset", "offset", absolute=True),
       [th("offset", 0.5, 0.1, 1.5, "m")],
       {"lane_offset": 0.1}, {"lane_offset": 1.2},
       "The rear axle is within θ of the lane centre line."),
    _p("FollowDistance", ACT, SAF, 1.0, ge("time_headway", "headway"),
       [th("headway", 1.5, 0.5, 3.0, "s")],
       {"time_headway": 3.0}, {"time_headway": 0.5},
       "Time headway to the lead vehicle is at least θ (true with no lead: headway is capped "
       "at 10 s)."),
    _p("Overtaking", ACT, EFF, 1.0,
       [ge("overtake_rel_speed", "rel_speed"),
        le("overtake_rel_pos", const=10.0, absolute=True, weight=0.2)],
       [th("rel_speed", 1.0, 0.5, 3.0, "m/s")],
       {"overtake_rel_pos": 2.0, "overtake_rel_speed": 3.0},
       {"overtake_rel_pos": -100.0, "overtake_rel_speed": 0.0},
       "The ego is alongside (within 10 m) a slower vehicle in an adjacent lane and faster than "
       "it by at least θ: the per-step part of passing it; the crossing of the relative "
       "position through 0 is left to the temporal layers."),
)

# ------------------------------------------------------------------------------ 63 conditions
_TRAFFIC_CONTROL = (
    _p("TrafficLightRed", COND, SAF, FLAG_K, flag("light_red"), [],
       {"light_red": 1.0}, {"light_red": 0.0},
       "The ego's next signalised connector shows red."),
    _p("TrafficLightYellow", COND, SAF, FLAG_K, flag("light_yellow"), [],
       {"light_yellow": 1.0}, {"light_yellow": 0.0},
       "The ego's next signalised connector shows yellow."),
    _p("TrafficLightGreen", COND, ENV, FLAG_K, flag("light_green"), [],
       {"light_green": 1.0}, {"light_green": 0.0},
       "The ego's next signalised connector shows green."),
    _p("NearStopLine", COND, ENV, 0.2, le("stop_line_ahead", "dist"),
       [th("dist", 15.0, 5.0, 40.0, "m")],
       {"stop_line_ahead": 5.0}, {"stop_line_ahead": 40.0},
       "The next stop line is at most θ ahead of the front bumper."),
    _p("AtStopLine", COND, ENV, 1.0, le("stop_line_ahead", "dist"),
       [th("dist", 3.0, 0.5, 8.0, "m")],
       {"stop_line_ahead": 1.0}, {"stop_line_ahead": 10.0},
       "The front bumper is at the next stop line: at most θ before it."),
    _p("StopSignAhead", COND, ENV, FLAG_K, flag("stop_sign_ahead"), [],
       {"stop_sign_ahead": 1.0}, {"stop_sign_ahead": 0.0},
       "The next stop line is controlled by a stop sign (not a light)."),
    _p("InIntersection", COND, ENV, 1.0, ge("in_intersection"), [],
       {"in_intersection": 2.0}, {"in_intersection": -10.0},
       "Part of the footprint is inside an intersection."),
    _p("ApproachingIntersection", COND, ENV, 0.2,
       [le("intersection_ahead", "dist"), le("in_intersection", weight=5.0)],
       [th("dist", 25.0, 5.0, 60.0, "m")],
       {"intersection_ahead": 15.0, "in_intersection": -15.0},
       {"intersection_ahead": 80.0, "in_intersection": -50.0},
       "The next intersection entry is at most θ ahead and the ego is not yet inside one."),
    _p("OnCrosswalk", COND, SAF, 1.0, ge("in_crosswalk"), [],
       {"in_crosswalk": 1.0}, {"in_crosswalk": -10.0},
       "The footprint overlaps a crosswalk."),
    _p("CrosswalkAhead", COND, SAF, 0.1, le("crosswalk_ahead", "dist"),
       [th("dist", 20.0, 5.0, 50.0, "m")],
       {"crosswalk_ahead": 5.0}, {"crosswalk_ahead": 60.0},
       "The next crosswalk along the lanes is at most θ ahead."),
    _p("InCarpark", COND, ENV, 1.0, ge("in_carpark"), [],
       {"in_carpark": 3.0}, {"in_carpark": -20.0},
       "Part of the footprint is inside a carpark area."),
)

_ROAD_AND_ROUTE = (
    _p("LaneCurvatureHigh", COND, COM, 100.0, ge("lane_curvature_ahead", "curvature"),
       [th("curvature", 0.02, 0.005, 0.1, "1/m")],
       {"lane_curvature_ahead": 0.05}, {"lane_curvature_ahead": 0.0},
       "The lanes ahead (within 30 m) bend with |curvature| at least θ."),
    _p("NarrowLane", COND, COM, 2.0, le("lane_width", "width"), [th("width", 3.2, 2.5, 4.0, "m")],
       {"lane_width": 2.8}, {"lane_width": 4.0},
       "The current lane is at most θ wide."),
    _p("HighSpeedLimit", COND, EFF, 0.5, ge("speed_limit", "limit"),
       [th("limit", 15.0, 10.0, 25.0, "m/s")],
       {"speed_limit": 20.0}, {"speed_limit": 10.0},
       "The current lane's speed limit is at least θ (an unknown limit reads as 30 m/s)."),
    _p("LowSpeedLimit", COND, EFF, 0.5, le("speed_limit", "limit"),
       [th("limit", 9.0, 5.0, 15.0, "m/s")],
       {"speed_limit": 6.0}, {"speed_limit": 13.0},
       "The current lane's speed limit is at most θ."),
    _p("LeftLaneAvailable", COND, EFF, FLAG_K, flag("left_lane"), [],
       {"left_lane": 1.0}, {"left_lane": 0.0},
       "A same-direction lane exists to the left."),
    _p("RightLaneAvailable", COND, EFF, FLAG_K, flag("right_lane"), [],
       {"right_lane": 1.0}, {"right_lane": 0.0},
       "A same-direction lane exists to the right."),
    _p("OnRoute", COND, EFF, FLAG_K, flag("on_route"), [],
       {"on_route": 1.0}, {"on_route": 0.0},
       "The rear axle is on the route's roadblocks."),
    _p("RouteTurnsLeft", COND, ENV, FLAG_K, ge("route_turn", const=0.5), [],
       {"route_turn": 1.0}, {"route_turn": 0.0},
       "The next connector of the route turns left."),
    _p("RouteTurnsRight", COND, ENV, FLAG_K, le("route_turn", const=-0.5), [],
       {"route_turn": -1.0}, {"route_turn": 0.0},
       "The next connector of the route turns right."),
    _p("RouteStraight", COND, ENV, FLAG_K, le("route_turn", const=0.5, absolute=True), [],
       {"route_turn": 0.0}, {"route_turn": 1.0},
       "The next connector of the route goes straight."),
    _p("DrivableMarginSmall", COND, SAF, 2.0, le("drivable_margin", "margin"),
       [th("margin", 1.0, 0.2, 3.0, "m")],
       {"drivable_margin": 0.5}, {"drivable_margin": 3.0},
       "The footprint is within θ of the drivable-area edge (or outside it)."),
    _p("WrongWay", COND, SAF, 2.0, ge("heading_error", "heading", absolute=True),
       [th("heading", round(HALF_PI, 4), round(math.pi / 4, 4), round(3 * math.pi / 4, 4), "rad")],
       {"heading_error": 3.0}, {"heading_error": 0.1},
       "The ego heads against its lane: |heading error| at least θ (π/2)."),
    _p("OnPickupDropoff", COND, ENV, 0.5, ge("in_carpark", "dist", coef=-1.0),
       [th("dist", 5.0, 0.0, 9.0, "m")],  # in_carpark saturates at -10 m (REGION_CAP_M)
       {"in_carpark": -2.0}, {"in_carpark": -10.0},
       "Approximation (no pick-up/drop-off channel in the catalogue): the footprint is in or "
       "within θ of a carpark area, where nuPlan's pick-up/drop-off zones lie."),
    _p("NearRouteEnd", COND, EFF, 0.1, le("route_end_ahead", "dist"),
       [th("dist", 20.0, 5.0, 50.0, "m")],
       {"route_end_ahead": 5.0}, {"route_end_ahead": 80.0},
       "The end of the route is at most θ ahead."),
)


def _adjacent(name: str, channel: str, side: str, where: str) -> Predicate:
    return _p(name, COND, SAF, 0.2, le(channel, "gap"), [th("gap", 15.0, 5.0, 40.0, "m")],
              {channel: 5.0}, {channel: 50.0},
              f"A vehicle {where} in the {side} lane is at most θ away.")


def _can_change(name: str, side: str) -> Predicate:
    lane, front, rear = f"{side}_lane", f"{side}_front_gap", f"{side}_rear_gap"
    return _p(name, COND, EFF, 0.3, [flag(lane, weight=20.0), ge(front, "gap"), ge(rear, "gap")],
              [th("gap", 10.0, 3.0, 30.0, "m")],
              {lane: 1.0, front: 30.0, rear: 30.0}, {lane: 1.0, front: 30.0, rear: 2.0},
              f"A {side} lane exists and the gaps to the vehicles ahead and behind in it are both "
              "at least θ.")


_VEHICLES = (
    _p("LeadVehicle", COND, ENV, 0.1, le("lead_gap", "gap"), [th("gap", 50.0, 20.0, 90.0, "m")],
       {"lead_gap": 20.0}, {"lead_gap": 100.0},
       "A vehicle ahead in the ego's path is at most θ away."),
    _p("LeadClose", COND, SAF, 0.3, le("lead_gap", "gap"), [th("gap", 10.0, 3.0, 25.0, "m")],
       {"lead_gap": 4.0}, {"lead_gap": 30.0},
       "The lead vehicle is close: gap at most θ."),
    _p("LeadSlower", COND, EFF, 1.0, le("lead_rel_speed", "rel_speed", coef=-1.0),
       [th("rel_speed", 1.0, 0.2, 3.0, "m/s")],
       {"lead_rel_speed": -3.0}, {"lead_rel_speed": 0.0},
       "The lead vehicle is slower than the ego by at least θ (false with no lead)."),
    _p("LeadStopped", COND, EFF, 2.0,
       [le("lead_speed", "speed"), le("lead_gap", const=50.0, weight=0.1)],
       [th("speed", 0.5, 0.1, 2.0, "m/s")],
       {"lead_speed": 0.0, "lead_gap": 10.0}, {"lead_speed": 0.0, "lead_gap": 100.0},
       "A lead vehicle within 50 m moves at most θ (the gap term excludes 'no lead', where "
       "lead_speed reads as the ego speed)."),
    _p("LeadBraking", COND, SAF, 1.0, le("lead_accel", "decel", coef=-1.0),
       [th("decel", 1.0, 0.3, 4.0, "m/s^2")],
       {"lead_accel": -2.5}, {"lead_accel": 0.0},
       "The lead vehicle decelerates by at least θ."),
    _p("TrailingClose", COND, SAF, 0.3, le("trailing_gap", "gap"), [th("gap", 8.0, 3.0, 20.0, "m")],
       {"trailing_gap": 3.0}, {"trailing_gap": 30.0},
       "A vehicle behind in the ego lane is at most θ away."),
    _p("CutIn", COND, SAF, 0.1, le("cut_in", "dist"), [th("dist", 20.0, 5.0, 50.0, "m")],
       {"cut_in": 8.0}, {"cut_in": 100.0},
       "A vehicle moving into the ego corridor is at most θ ahead."),
    _p("CutInBehind", COND, SAF, 0.5, le("trailing_gap", "gap"), [th("gap", 4.0, 1.0, 10.0, "m")],
       {"trailing_gap": 1.5}, {"trailing_gap": 20.0},
       "Approximation (the catalogue's cut_in looks ahead only): a vehicle is very close behind "
       "in the ego lane (gap at most θ), as right after one merges in behind."),
    _adjacent("VehicleLeftFront", "left_front_gap", "left", "ahead"),
    _adjacent("VehicleLeftRear", "left_rear_gap", "left", "behind"),
    _adjacent("VehicleRightFront", "right_front_gap", "right", "ahead"),
    _adjacent("VehicleRightRear", "right_rear_gap", "right", "behind"),
    _can_change("CanChangeLaneLeft", "left"),
    _can_change("CanChangeLaneRight", "right"),
    _p("MultipleVehiclesNear", COND, ENV, 1.0, ge("vehicles_near", "count", const=-0.5),
       [th("count", 4.0, 2.0, 10.0, "vehicles")],
       {"vehicles_near": 5.0}, {"vehicles_near": 2.0},
       "At least θ vehicles are within 30 m (−0.5 so that an integer count equal to θ holds)."),
    _p("LongVehicleNear", COND, SAF, 0.1, le("long_vehicle_near", "dist"),
       [th("dist", 20.0, 5.0, 50.0, "m")],
       {"long_vehicle_near": 10.0}, {"long_vehicle_near": 100.0},
       "A vehicle longer than 8 m is at most θ from the footprint."),
    _p("HighSpeedVehicleNear", COND, SAF, 0.5, ge("fast_vehicle_speed", "speed"),
       [th("speed", 20.0, 10.0, 30.0, "m/s")],
       {"fast_vehicle_speed": 25.0}, {"fast_vehicle_speed": 10.0},
       "A vehicle within 30 m drives at least θ."),
    _p("OncomingVehicle", COND, SAF, 0.1, le("oncoming_vehicle", "dist"),
       [th("dist", 30.0, 10.0, 80.0, "m")],
       {"oncoming_vehicle": 15.0}, {"oncoming_vehicle": 100.0},
       "An oncoming vehicle ahead is at most θ away."),
    _p("CrossingVehicle", COND, SAF, 1.0, le("crossing_vehicle_time", "time"),
       [th("time", 4.0, 1.0, 8.0, "s")],
       {"crossing_vehicle_time": 2.0}, {"crossing_vehicle_time": 10.0},
       "A vehicle crossing the ego's path reaches it within θ."),
    _p("StalledTraffic", COND, EFF, 1.0,
       [le("lane_traffic_speed", "speed"), le("lead_gap", const=50.0, weight=0.1)],
       [th("speed", 1.0, 0.2, 3.0, "m/s")],
       {"lane_traffic_speed": 0.2, "lead_gap": 10.0},
       {"lane_traffic_speed": 10.0, "lead_gap": 10.0},
       "The vehicles ahead in the ego lane (within 50 m) move at most θ on average (the gap "
       "term excludes 'no vehicles', where the channel reads as the ego speed)."),
)

_VRU_AND_STATIC = (
    _p("PedestrianNear", COND, SAF, 0.3, le("dist_pedestrian", "dist"),
       [th("dist", 10.0, 2.0, 30.0, "m")],
       {"dist_pedestrian": 3.0}, {"dist_pedestrian": 40.0},
       "A pedestrian is at most θ from the footprint."),
    _p("BikeNear", COND, SAF, 0.3, le("dist_bicycle", "dist"), [th("dist", 10.0, 2.0, 30.0, "m")],
       {"dist_bicycle": 3.0}, {"dist_bicycle": 40.0},
       "A bicycle is at most θ from the footprint."),
    _p("VRUCrossing", COND, SAF, 0.1,
       [le("vru_on_crosswalk", "dist"), le("vru_in_path", "dist")],
       [th("dist", 20.0, 5.0, 50.0, "m")],
       {"vru_on_crosswalk": 10.0, "vru_in_path": 10.0},
       {"vru_on_crosswalk": 10.0, "vru_in_path": 100.0},
       "A VRU on a crosswalk and a VRU in the ego corridor ahead, both within θ: someone "
       "crossing in front of the ego."),
    _p("VRUInPath", COND, SAF, 0.1, le("vru_in_path", "dist"), [th("dist", 30.0, 5.0, 60.0, "m")],
       {"vru_in_path": 10.0}, {"vru_in_path": 100.0},
       "A pedestrian or bicycle in the ego corridor is at most θ ahead."),
    _p("MultipleVRUs", COND, SAF, 1.0, ge("vrus_near", "count", const=-0.5),
       [th("count", 3.0, 2.0, 10.0, "VRUs")],
       {"vrus_near": 4.0}, {"vrus_near": 1.0},
       "At least θ pedestrians and bicycles are within 20 m."),
    _p("VRUInCrosswalk", COND, SAF, 0.1, le("vru_on_crosswalk", "dist"),
       [th("dist", 30.0, 5.0, 60.0, "m")],
       {"vru_on_crosswalk": 10.0}, {"vru_on_crosswalk": 100.0},
       "A pedestrian on a crosswalk is at most θ from the footprint."),
    _p("StaticObstacleAhead", COND, SAF, 0.1, le("dist_static", "dist"),
       [th("dist", 30.0, 5.0, 60.0, "m")],
       {"dist_static": 10.0}, {"dist_static": 100.0},
       "Approximation (no 'ahead in any lane' channel for static objects): a static object is "
       "at most θ from the footprint."),
    _p("StaticObstacleInLane", COND, SAF, 0.1, le("static_in_path", "dist"),
       [th("dist", 30.0, 5.0, 60.0, "m")],
       {"static_in_path": 10.0}, {"static_in_path": 100.0},
       "A static object in the ego corridor is at most θ ahead."),
    _p("ConstructionZoneNear", COND, ENV, 0.1, le("dist_construction", "dist"),
       [th("dist", 20.0, 5.0, 50.0, "m")],
       {"dist_construction": 5.0}, {"dist_construction": 100.0},
       "A barrier or construction sign is at most θ from the footprint."),
    _p("TrafficConeNear", COND, ENV, 0.3, le("dist_cone", "dist"),
       [th("dist", 10.0, 2.0, 30.0, "m")],
       {"dist_cone": 3.0}, {"dist_cone": 50.0},
       "A traffic cone is at most θ from the footprint."),
)

_EGO_STATE = (
    _p("EgoStopped", COND, EFF, 3.0, le("speed", "speed"), [th("speed", 0.3, 0.1, 1.0, "m/s")],
       {"speed": 0.0}, {"speed": 2.0},
       "The ego is stopped: speed at most θ."),
    _p("EgoSlow", COND, EFF, 1.0, le("speed", "speed"), [th("speed", 3.0, 1.0, 6.0, "m/s")],
       {"speed": 1.0}, {"speed": 8.0},
       "The ego is slow: speed at most θ."),
    _p("EgoFast", COND, EFF, 0.5, ge("speed", "speed"), [th("speed", 12.0, 6.0, 25.0, "m/s")],
       {"speed": 16.0}, {"speed": 5.0},
       "The ego is fast: speed at least θ."),
    _p("EgoOverSpeed", COND, SAF, 1.0, ge("speed_over_limit", "tolerance"),
       [th("tolerance", 1.0, 0.0, 5.0, "m/s")],
       {"speed_over_limit": 3.0}, {"speed_over_limit": -2.0},
       "The ego exceeds the speed limit by at least θ."),
    _p("CanStop", COND, SAF, 0.2,
       any_of([ge("stop_line_ahead", "decel", stopping="speed")],
              [ge("stop_line_ahead", const=DIST_CAP_M - 1.0, weight=5.0)]),
       [th("decel", 3.0, 1.0, 6.0, "m/s^2")],
       {"stop_line_ahead": 50.0, "speed": 10.0}, {"stop_line_ahead": 10.0, "speed": 15.0},
       "The ego can stop before the next stop line braking at θ: distance ≥ v²/(2θ) (smooth, "
       "and = distance at v = 0); true when there is no stop line within 100 m."),
    _p("CanStart", COND, EFF, 0.5, [ge("lead_gap", "gap"), no_flag("light_red", weight=10.0)],
       [th("gap", 5.0, 2.0, 15.0, "m")],
       {"lead_gap": 20.0, "light_red": 0.0}, {"lead_gap": 20.0, "light_red": 1.0},
       "Nothing holds the ego: no lead vehicle within θ and the next light is not red."),
    _p("CanCruise", COND, EFF, 0.1, ge("lead_gap", "gap"), [th("gap", 30.0, 10.0, 80.0, "m")],
       {"lead_gap": 60.0}, {"lead_gap": 10.0},
       "No lead vehicle within θ: the ego may keep its speed."),
    _p("CanDecelerateNormal", COND, SAF, 0.2,
       ge("lead_gap", "decel", stopping="lead_rel_speed", stop_sign=-1.0),
       [th("decel", 2.0, 0.5, 4.0, "m/s^2")],
       {"lead_gap": 30.0, "lead_rel_speed": -5.0}, {"lead_gap": 5.0, "lead_rel_speed": -10.0},
       "Decelerating at θ is enough for the lead vehicle: gap ≥ closing speed²/(2θ)."),
)

CONDITIONS: tuple[Predicate, ...] = (
    *_TRAFFIC_CONTROL, *_ROAD_AND_ROUTE, *_VEHICLES, *_VRU_AND_STATIC, *_EGO_STATE
)
CATALOGUE: tuple[Predicate, ...] = ACTIONS + CONDITIONS  # actions first, then conditions
NAMES: tuple[str, ...] = tuple(p.name for p in CATALOGUE)
ACTION_NAMES: tuple[str, ...] = tuple(p.name for p in ACTIONS)
CONDITION_NAMES: tuple[str, ...] = tuple(p.name for p in CONDITIONS)
_BY_NAME: dict[str, Predicate] = {p.name: p for p in CATALOGUE}
assert len(_BY_NAME) == len(CATALOGUE), "duplicate predicate names"


def get(name: str) -> Predicate:
    """The predicate called `name` (UnknownPredicateError with close matches otherwise)."""
    return select([name])[0]


def select(names: Iterable[str]) -> tuple[Predicate, ...]:
    """The predicates called `names`, in that order; all unknown names are reported at once."""
    names = list(names)
    unknown = [n for n in names if n not in _BY_NAME]
    if unknown:
        hints = {n: difflib.get_close_matches(n, NAMES, n=2) for n in unknown}
        hint = "; ".join(f"{n!r}: did you mean {h}?" for n, h in hints.items() if h)
        raise UnknownPredicateError(
            f"unknown predicate(s) {unknown}" + (f" ({hint})" if hint else "")
            + f"; the catalogue (features/predicates.py) defines {len(NAMES)}: {', '.join(NAMES)}"
        )
    return tuple(_BY_NAME[n] for n in names)


def manifest_entries() -> list[dict[str, Any]]:
    """The catalogue as JSON-ready records, in catalogue order (actions first)."""
    return [p.manifest_entry() for p in CATALOGUE]


def predicate_names(cfg_predicates: PredicatesConfig, scenario_type: str) -> list[str]:
    """All 20 actions + the conditions params.yaml selects for `scenario_type`, in catalogue
    order. ``scenario_type="all"`` gives the "all types" model's set (``all_types``)."""
    if scenario_type == "all":
        chosen = cfg_predicates.all_types
        conditions = CONDITION_NAMES if chosen == "all" else chosen
    else:
        if scenario_type not in cfg_predicates.conditions:
            raise KeyError(
                f"params.yaml predicates.conditions has no entry for scenario type "
                f"{scenario_type!r}; it lists {sorted(cfg_predicates.conditions)}"
            )
        conditions = cfg_predicates.conditions[scenario_type]
    chosen_preds = select(conditions)
    bad = [p.name for p in chosen_preds if p.kind != "condition"]
    if bad:
        raise UnknownPredicateError(f"predicates.conditions.{scenario_type}: {bad} are actions")
    wanted = {p.name for p in chosen_preds}
    return [*ACTION_NAMES, *(n for n in CONDITION_NAMES if n in wanted)]


# ------------------------------------------------------------------------------ torch layer
def _idx(values: Iterable[int]) -> Tensor:
    return torch.tensor(list(values), dtype=torch.long)


def _f32(values: Iterable[float]) -> Tensor:
    return torch.tensor(list(values), dtype=torch.float32)


class PredicateLayer(nn.Module):
    """Evaluates a subset of the catalogue on signal tensors, all predicates at once.

    ``forward(signals [B, T, S]) → [B, T, P]`` (or ``[M, B, T, P]`` with ``members=M``: one θ
    set per ensemble member, all computed together), contiguous. P follows `names`; S follows
    `signal_names` (default: the catalogue's channel order). θ is one raw parameter
    ``theta_raw`` (``[Θ]``, or ``[M, Θ]``; order `theta_names`), clamped to each θ's range in
    forward; `clamp_()` projects it in place (call it after an optimiser step).

    Vectorisation. Steps are flattened to R = B·T columns laid out last (``[.., rows, R]``), so
    every gather copies contiguous rows; the input rows are the channels plus |channel| for
    those read as |s|. Each term is one row ``a·x + c + b·θ`` (k, the term weight and the
    inequality's sign are folded into a, b, c), in two paths:

    * bulk — the predicates that are one plain term (68 of the 83): output row j directly;
    * general — the terms of the others: rows ``a·x + c + b·θ``, the θ·signal terms adding
      ``b2·θ·s2`` and the braking-distance terms ``e·max(σ·q, 0)²/θ`` (these few rows last);
      then clauses take the min over their terms and predicates the max over their clauses
      (single-entry groups are gathered; the others are gathered into a padded ``[groups,
      width]`` table, padding repeating an entry, which min/max ignore, and reduced), and the
      results replace their rows of the bulk.

    Only standard ops and no control flow on tensor values: exports to ONNX as it is. Inputs
    must be finite (the catalogue's caps make them so).
    """

    def __init__(
        self,
        names: Sequence[str],
        signal_names: Sequence[str] = SIGNAL_NAMES,
        members: int | None = None,
        jitter: float = 0.0,
        seed: int = 0,
    ) -> None:
        super().__init__()
        self.predicates = select(names)
        self.names = tuple(p.name for p in self.predicates)
        if len(set(self.names)) != len(self.names):
            raise ValueError(f"PredicateLayer: duplicate predicate names in {list(names)}")
        self.signal_names = tuple(signal_names)
        channel = {s: i for i, s in enumerate(self.signal_names)}
        missing = sorted({s for p in self.predicates for s in p.signals} - set(channel))
        if missing:
            users = [p.name for p in self.predicates if set(p.signals) & set(missing)]
            raise ValueError(f"PredicateLayer: the input signal order lacks {missing} "
                             f"(read by {users})")
        self.members = members

        # θ: one vector, plus a constant-1 slot (index Θ) for terms without θ
        self.theta_specs = tuple((p, t) for p in self.predicates for t in p.thetas)
        self.theta_names = tuple(f"{p.name}.{t.name}" for p, t in self.theta_specs)
        slot = {(p.name, t.name): i for i, (p, t) in enumerate(self.theta_specs)}
        one = len(self.theta_specs)
        init = _f32(t.init for _, t in self.theta_specs)
        self._const("theta_lo", _f32(t.lo for _, t in self.theta_specs))
        self._const("theta_hi", _f32(t.hi for _, t in self.theta_specs))
        raw = init.clone() if members is None else init.expand(members, one).clone()
        if members is not None and jitter > 0:
            gen = torch.Generator().manual_seed(seed)
            noise = torch.randn(members, one, generator=gen)
            raw = raw + jitter * (self.theta_hi - self.theta_lo) * noise
            raw = torch.minimum(torch.maximum(raw, self.theta_lo), self.theta_hi)
        self.theta_raw = nn.Parameter(raw)

        # input rows: the S channels, then |channel| for each channel some term reads as |s|
        terms = [t for p in self.predicates for c in p.clauses for t in c]
        abs_channels = list(dict.fromkeys(channel[t.signal] for t in terms if t.absolute))
        self._const("abs_channels", _idx(abs_channels))
        row = {(c, False): c for c in range(len(self.signal_names))}
        row |= {(c, True): len(self.signal_names) + i for i, c in enumerate(abs_channels)}

        def coefficients(p: Predicate, t: Term) -> dict[str, Any]:
            g = p.scale * t.weight * t.sign  # the term's value = g·(lhs − rhs)
            th_slot = slot[(p.name, t.theta)] if t.theta else one
            return {
                "x": row[(channel[t.signal], t.absolute)], "a": g, "c": -g * t.const,
                "theta": th_slot,
                "b": -g * t.coef if t.theta and not (t.times or t.stopping) else 0.0,
                "b2": -g * t.coef if t.times else 0.0,
                "y": channel[t.times] if t.times else 0,
                "q": channel[t.stopping] if t.stopping else 0, "sq": t.stop_sign,
                "e": -g / 2.0 if t.stopping else 0.0,
                "div": th_slot if t.stopping else one,
            }

        bulk: list[dict[str, Any]] = []
        special: list[Predicate] = []
        for p in self.predicates:
            plain = len(p.clauses) == 1 and len(p.clauses[0]) == 1
            if plain and p.clauses[0][0].kind in ("linear", "abs"):
                bulk.append(coefficients(p, p.clauses[0][0]))
            else:  # computed by the general path
                special.append(p)
        self._register("bulk", bulk, "x a c theta b")

        self.has_general, self.n_extra = bool(special), 0
        if not special:
            return
        # general rows: plain terms first, then the n_extra θ·signal / braking-distance terms
        flat = [(p, t) for p in special for clause in p.clauses for t in clause]
        order = sorted(range(len(flat)), key=lambda i: flat[i][1].kind in ("scaled", "stopping"))
        general = [coefficients(*flat[i]) for i in order]
        position = {i: r for r, i in enumerate(order)}  # term number → general row
        self.n_extra = sum(flat[i][1].kind in ("scaled", "stopping") for i in order)
        self._register("gen", general, "x a c theta b")
        self._register("extra", general[len(general) - self.n_extra:], "theta b2 y q sq e div")

        clause_rows, pred_clauses, n = [], [], 0
        for p in special:
            pred_clauses.append([])
            for clause in p.clauses:
                pred_clauses[-1].append(len(clause_rows))
                clause_rows.append([position[n + k] for k in range(len(clause))])
                n += len(clause)
        clause_pos = self._table("clause", clause_rows)
        pred_pos = self._table("pred", [[clause_pos[c] for c in cs] for cs in pred_clauses])
        # [bulk rows; general results in internal order] → catalogue order: one gather
        # (an index_copy into the bulk exports to two transposes around a ScatterND, 3× the
        # time of a Gather in onnxruntime; measured)
        internal = sorted(range(len(special)), key=lambda i: pred_pos[i])
        rank = {special[i].name: len(bulk) + r for r, i in enumerate(internal)}
        plain = iter(range(len(bulk)))
        self._const("final_order", _idx(rank[n] if n in rank else next(plain) for n in self.names))

    def _const(self, name: str, value: Tensor) -> None:
        """A constant table derived from the declarations (not saved: `state_dict()` holds only
        ``theta_raw``; rebuild the layer from its names to load one)."""
        self.register_buffer(name, value, persistent=False)

    def _register(self, prefix: str, rows: list[dict[str, Any]], keys: str) -> None:
        for key in keys.split():
            values = [r[key] for r in rows]
            if key in ("x", "theta", "y", "q", "div"):
                self._const(f"{prefix}_{key}", _idx(values))  # [N] row indices
            else:
                self._const(f"{prefix}_{key}", _f32(values)[:, None])  # [N, 1]

    def _table(self, what: str, groups: list[list[int]]) -> list[int]:
        """Index tables for group j = reduce(rows groups[j]); internally the single-entry
        groups come first, then the padded others. Returns each group's internal position."""
        singles = [j for j, g in enumerate(groups) if len(g) == 1]
        multis = [j for j, g in enumerate(groups) if len(g) > 1]
        width = max((len(groups[j]) for j in multis), default=1)
        padded = [i for j in multis for i in groups[j] + [groups[j][0]] * (width - len(groups[j]))]
        self._const(f"{what}_single", _idx(groups[j][0] for j in singles))
        self._const(f"{what}_multi", _idx(padded))
        setattr(self, f"_{what}_width", width if multis else 0)
        position = {j: i for i, j in enumerate(singles + multis)}
        return [position[j] for j in range(len(groups))]

    def _reduce(self, what: str, x: Tensor, op: str) -> Tensor:
        """[M, rows, R] → [M, groups, R] (internal order)."""
        out = x.index_select(1, getattr(self, f"{what}_single"))
        width = getattr(self, f"_{what}_width")
        if width:
            multi = x.index_select(1, getattr(self, f"{what}_multi")).unflatten(1, (-1, width))
            out = torch.cat([out, multi.amin(2) if op == "min" else multi.amax(2)], 1)
        return out

    @property
    def num_predicates(self) -> int:
        return len(self.names)

    @property
    def theta(self) -> Tensor:
        """θ clamped to its ranges, ``[Θ]`` or ``[M, Θ]``."""
        return torch.minimum(torch.maximum(self.theta_raw, self.theta_lo), self.theta_hi)

    @torch.no_grad()
    def clamp_(self) -> PredicateLayer:
        """Project the raw θ onto their ranges in place."""
        self.theta_raw.copy_(self.theta)
        return self

    def theta_monotone(self) -> dict[str, int]:
        """Predicate → +1 / −1 where its value rises / falls with its one θ at every input.

        A term's margin is sign·weight·(lhs − const − coef·θ), so it moves with θ as
        −sign·weight·coef; min (∧ over a clause's terms), max (∨ over clauses) and tanh keep a
        common direction. Listed: the predicates with one θ whose θ-terms are all linear and
        agree in direction (θ-free terms do not matter). Not listed: θ scaled by a signal or in
        a braking distance, or terms that disagree. The rules use it: ``p`` read with one
        member's θ implies ``p`` read with another's that it lies below of (export.rules).
        """
        out = {}
        for p in self.predicates:
            if len(p.thetas) != 1 or p.scale <= 0:
                continue
            directions = set()
            for term in (t for clause in p.clauses for t in clause if t.theta is not None):
                slope = -term.sign * term.weight * term.coef
                if term.kind in ("scaled", "stopping") or slope == 0:
                    directions.add(0)
                else:
                    directions.add(1 if slope > 0 else -1)
            if len(directions) == 1 and 0 not in directions:
                out[p.name] = directions.pop()
        return out

    def thetas(self) -> dict[str, dict[str, Any]]:
        """``"Pred.θ" → {value (a float, or a list over members), unit, init, range}``."""
        theta = self.theta.detach()
        values = (theta.T if theta.dim() == 2 else theta).tolist()
        return {
            name: {"value": v, "unit": t.unit, "init": t.init, "range": [t.lo, t.hi]}
            for name, (_, t), v in zip(self.theta_names, self.theta_specs, values, strict=True)
        }

    def forward(self, signals: Tensor) -> Tensor:
        """[B, T, S] → [B, T, P] (or [M, B, T, P] with members)."""
        out = self._rows(signals)  # [M, P, R]
        out = torch.tanh(out.transpose(1, 2).contiguous())  # [M, R, P]
        out = out.unflatten(1, signals.shape[:2])  # [M, B, T, P]
        return out if self.members is not None else out[0]

    def predicate_major(self, signals: Tensor) -> Tensor:
        """[B, T, S] → [M, P, B, T] (M = 1 without members): the internal layout, no transpose
        (what the network's temporal scans want: time last)."""
        return torch.tanh(self._rows(signals)).unflatten(2, signals.shape[:2])

    def _rows(self, signals: Tensor) -> Tensor:
        """[B, T, S] → pre-tanh predicate values [M, P, R = B·T]."""
        _, _, n_sig = signals.shape
        s = signals.reshape(-1, n_sig).T  # [S, R] (a view)
        s = torch.cat([s, s.index_select(0, self.abs_channels).abs()], 0)  # [S + S_abs, R]
        theta = self.theta
        theta = theta.unsqueeze(0) if theta.dim() == 1 else theta  # [M, Θ]
        theta = torch.cat([theta, theta.new_ones(theta.shape[0], 1)], 1)[..., None]  # [M,Θ+1,1]

        def rows(prefix: str) -> Tensor:  # a·x + c + b·θ → [M, N, R]
            th = theta.index_select(1, getattr(self, f"{prefix}_theta"))  # [M, N, 1]
            return torch.addcmul(getattr(self, f"{prefix}_c") + getattr(self, f"{prefix}_b") * th,
                                 getattr(self, f"{prefix}_a"),
                                 s.index_select(0, getattr(self, f"{prefix}_x")))

        out = rows("bulk")  # [M, P_bulk, R] (all P when none is general)
        if self.has_general:
            terms = rows("gen")  # [M, N, R]
            if self.n_extra:  # the last rows: + b2·θ·s2 + e·max(σ·q, 0)²/θ
                th = theta.index_select(1, self.extra_theta)  # [M, n_extra, 1]
                q = torch.relu(self.extra_sq * s.index_select(0, self.extra_q))
                extra = (self.extra_b2 * th * s.index_select(0, self.extra_y)
                         + self.extra_e * q * q / theta.index_select(1, self.extra_div))
                n_plain = terms.shape[1] - self.n_extra
                terms = torch.cat([terms[:, :n_plain], terms[:, n_plain:] + extra], 1)
            clauses = self._reduce("clause", terms, "min")  # [M, C, R]
            special = self._reduce("pred", clauses, "max")  # [M, P_general, R]
            out = torch.cat([out, special], 1).index_select(1, self.final_order)  # [M, P, R]
        return out
