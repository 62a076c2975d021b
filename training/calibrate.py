"""Norm calibration (``training.calibrate``, docs/method.md §4): after training, move each
listed norm's θ to the tightest value the training demonstrations still keep.

J rewards loosening a θ wherever its literal binds, satisfied or not, and the α step loses to
Adam's, so an efficiency norm's θ runs to the loose end of its range and slow plans pass it.
Calibration is the one-class reading of the same positive data: the smallest set of plans
that holds the demonstrations. Each θ is tightened by bisection, the others at their trained
values, while the share of sampled train windows the soft ensemble accepts (score > 0) stays
within its part of ``tolerance`` of the share before (all together: the 1 % the pruning's
``min_confidence`` allows a rule). A norm's literals are positive (`fix_norm_signs_`) and
G, F, ∧, ∨ are monotone, so the acceptance falls monotonically as its θ tightens, which
bisection needs. Windows rejected at any θ do not hold a θ back: only the share it loses
counts.
"""

from __future__ import annotations

import logging

import torch

logger = logging.getLogger(__name__)


@torch.no_grad()
def _accept(model, windows: torch.Tensor, batch: int = 256) -> float:
    model.eval()
    ok = 0
    for i in range(0, len(windows), batch):
        s, _ = model(windows[i : i + batch])
        ok += int((s > 0).sum())
    return ok / max(len(windows), 1)


@torch.no_grad()
def _set_theta(layer, i: int, value: float) -> None:
    if layer.theta_raw.dim() == 2:
        layer.theta_raw[:, i] = value
    else:
        layer.theta_raw[i] = value


@torch.no_grad()
def tight_direction(layer, i: int, windows: torch.Tensor) -> int:
    """+1 / −1: the way θ ``i`` lowers its predicate on ``windows`` (0 where it does not move
    it, e.g. a θ whose terms never bind there). Measured, not read from the terms: the
    braking-distance and θ·signal terms have no constant sign of slope."""
    theta = layer.theta.detach()
    t0 = float(theta[..., i].reshape(-1)[0])
    lo, hi = float(layer.theta_lo[i]), float(layer.theta_hi[i])
    step = 0.05 * (hi - lo)
    pred = layer.names.index(layer.theta_specs[i][0].name)
    vals = []
    for v in (max(lo, t0 - step), min(hi, t0 + step)):
        _set_theta(layer, i, v)  # every member's row: member 0's values are all members'
        vals.append(float(layer.predicate_major(windows, first_member=True)[0, pred].sum()))
    _set_theta(layer, i, t0)
    if vals[0] == vals[1]:
        return 0
    return 1 if vals[1] < vals[0] else -1


@torch.no_grad()
def calibrate_norms_(
    model, windows: torch.Tensor, names: list[str], tolerance: float, iterations: int = 7,
) -> list[dict]:
    """Tighten the θ of the predicates ``names`` (norms) in place; one record per θ moved:
    name, before, after, and the acceptance with it alone moved. Each θ is calibrated alone
    against the trained values of the others and may lose 1 / n of ``tolerance`` (n: the θ
    that move their predicate), then all are set together: the order of ``names`` does not
    matter and all together lose at most ``tolerance``. The last record has the acceptance
    before and with all moved.
    ``windows`` [W, T, S]: a sample of the train windows."""
    layer = model.predicates
    wanted = set(names)
    moving = [(i, full, tight_direction(layer, i, windows))
              for i, full in enumerate(layer.theta_names)
              if layer.theta_specs[i][0].name in wanted]
    moving = [(i, full, d) for i, full, d in moving if d != 0]
    base = _accept(model, windows)
    # each θ alone may lose its share of the tolerance, so all together lose at most all of it
    floor = base - tolerance / max(len(moving), 1)
    out = []
    for i, full, d in moving:
        t0 = float(layer.theta.detach()[..., i].reshape(-1)[0])
        bound = float(layer.theta_hi[i] if d > 0 else layer.theta_lo[i])
        good, bad = t0, bound
        _set_theta(layer, i, bound)
        if _accept(model, windows) >= floor:
            good = bound
        else:
            for _ in range(iterations):
                mid = 0.5 * (good + bad)
                _set_theta(layer, i, mid)
                if _accept(model, windows) >= floor:
                    good = mid
                else:
                    bad = mid
        _set_theta(layer, i, good)
        good = float(layer.theta.detach()[..., i].reshape(-1)[0])  # as stored (float32)
        out.append({"theta": full, "before": t0, "after": good,
                    "accept_alone": _accept(model, windows)})
        _set_theta(layer, i, t0)  # the next θ is calibrated against the trained values
    for r in out:
        _set_theta(layer, layer.theta_names.index(r["theta"]), r["after"])
        logger.info("calibrate %s: %.3f -> %.3f", r["theta"], r["before"], r["after"])
    if out:
        out[-1] |= {"accept_before": base, "accept_after": _accept(model, windows)}
    return out

