"""Table I where the truth is known: the learned θ beside the synthetic experts' own parameters
(`etl.synth.actors.sample_driver`, the demonstrator's draw) and beside the quantiles of the
same quantity in the demonstration windows (docs/method.md §6, "Report").

A learned θ "agrees" where it lies within the generator's range or within 10 % of the
demonstrations' 95 % quantile (5 % for a θ the predicate must stay above, the headway).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from features.catalogue import SIGNAL_INDEX

# θ → (the expert's DriverParams field, what the θ bounds, the sense): "≤" where the predicate
# holds below θ (its 95 % quantile is the one to meet), "≥" above it (the 5 %)
EXPERT_FIELDS = {
    "Comfortable.forward": ("a_max", "comfortable acceleration (IDM a)", "≤"),
    "Comfortable.backward": ("b_comf", "comfortable deceleration (IDM b)", "≤"),
    "Comfortable.left": ("a_lat_max", "lateral acceleration of the curve speed", "≤"),
    "Comfortable.right": ("a_lat_max", "lateral acceleration of the curve speed", "≤"),
    "FollowDistance.headway": ("headway_s", "desired time headway (IDM T)", "≥"),
    "SpeedLimit.tolerance": ("speed_factor", "desired speed / speed limit (m/s over the "
                             "limit: (factor − 1) × the towns' limits)", "≤"),
}
AGREE_WITHIN = 0.10  # of the 95 % (5 %) quantile


def generator_ranges(draws: int = 20_000, seed: int = 0) -> dict[str, tuple[float, float]]:
    """Per DriverParams field of EXPERT_FIELDS, (min, max) over ``draws`` expert drivers: the
    generator's own range, asked of it rather than copied."""
    from etl.synth.actors import sample_driver

    rng = np.random.default_rng(seed)
    drivers = [sample_driver(rng, expert=True) for _ in range(draws)]
    fields = {f for f, _, _ in EXPERT_FIELDS.values()}
    return {f: (min(getattr(d, f) for d in drivers), max(getattr(d, f) for d in drivers))
            for f in fields}


def truth(key: str, ranges: dict[str, tuple[float, float]],
          limits: tuple[float, float] | None) -> tuple[float, float] | None:
    """The generator's range of θ ``key`` in θ's unit (None where it has none: the speed
    tolerance without known limits)."""
    field = EXPERT_FIELDS[key][0]
    lo, hi = ranges[field]
    if key != "SpeedLimit.tolerance":
        return lo, hi
    if limits is None:
        return None
    return (lo - 1.0) * limits[1], (hi - 1.0) * limits[0]  # m/s over the limit, ≤ 0


def rows(learned: dict[str, dict[str, float]], values: dict[str, np.ndarray],
         limits: tuple[float, float] | None, ranges: dict[str, tuple[float, float]] | None = None
         ) -> list[dict]:
    """One row per θ of EXPERT_FIELDS: the generator's range, the demonstrations' 50/90/99 %
    (or 50/10/1 %) and 95 % (5 %) quantiles, the learned θ per type and whether it agrees.
    ``learned``: type → θ → value; ``values``: θ → the demonstrations' values of its
    quantity (`evaluation.windows.human_values`)."""
    ranges = ranges or generator_ranges()
    out = []
    for key, (_, meaning, sense) in EXPERT_FIELDS.items():
        v = np.asarray(values.get(key, np.zeros(0)), dtype=np.float64)
        qs = (50, 90, 99, 95) if sense == "≤" else (50, 10, 1, 5)
        q = dict(zip(qs, np.percentile(v, qs), strict=True)) if len(v) else {}
        rng = truth(key, ranges, limits)
        per_type = {}
        for typ, th in learned.items():
            if key not in th:
                continue
            x = th[key]
            in_range = rng is not None and rng[0] <= x <= rng[1]
            ref = q.get(qs[3])
            near = ref is not None and abs(x - ref) <= AGREE_WITHIN * max(abs(ref), 1e-9)
            per_type[typ] = {"value": x, "in_range": bool(in_range),
                             "near_quantile": bool(near), "agrees": bool(in_range or near)}
        out.append({"theta": key, "meaning": meaning, "sense": sense,
                    "generator": rng, "quantiles": {f"p{k}": float(val) for k, val in q.items()},
                    "samples": int(len(v)), "learned": per_type})
    return out


def demonstration_values(data_dir: Path, types: list[str], cap: int = 2000, seed: int = 0):
    """(θ → values of its quantity over ≤ ``cap`` train windows a type, the (min, max) known
    speed limit) of the demonstrations under ``data_dir`` (the ETL's predicate tensors)."""
    from evaluation.windows import CAP, human_values, load

    parts: dict[str, list[np.ndarray]] = {}
    lo, hi = np.inf, -np.inf
    for typ in types:
        got = load(Path(data_dir), typ, "train", cap, seed)
        if got is None:
            continue
        x = got[0]
        for k, v in human_values(x).items():
            parts.setdefault(k, []).append(v)
        lim = x[..., SIGNAL_INDEX["speed_limit"]]
        known = lim[lim != np.float32(CAP["speed_limit"])]
        if known.size:
            lo, hi = min(lo, float(known.min())), max(hi, float(known.max()))
    values = {k: np.concatenate(v) for k, v in parts.items()}
    return values, ((lo, hi) if np.isfinite(lo) else None)

