"""Norm calibration (`training.calibrate`): each listed norm's θ ends at the tightest value
that keeps the ensemble's acceptance of the demonstrations within the tolerance."""

from __future__ import annotations

import torch

from tests.training.test_train import NAMES, _cfg, _demos, _negatives
from training.calibrate import _accept, calibrate_norms_, tight_direction
from training.train import Data, train

NORMS = ["SpeedLimit", "Comfortable"]


def _trained():
    cfg = _cfg(**{"training.norms": NORMS, "training.max_epochs": 3})
    demos = _demos(160, 3)
    data = Data(demos[:128], demos[128:], _negatives(demos[128:]), NAMES)
    return train(cfg, data, torch.device("cpu"))["model"], demos[:128]


def test_calibration_tightens_only_the_listed_norms_as_far_as_the_tolerance_allows() -> None:
    model, x = _trained()
    layer = model.predicates
    before = layer.theta.detach().clone()
    base = _accept(model, x)
    tol = 4 / len(x)
    out = calibrate_norms_(model, x, NORMS, tol)
    share = tol / len(out)  # each θ's part of the tolerance
    after = layer.theta.detach()
    moved = {r["theta"] for r in out}
    assert moved and all(r["theta"].split(".")[0] in NORMS for r in out)
    for i, name in enumerate(layer.theta_names):
        if name not in moved:  # not listed (or not moving its predicate): untouched
            assert torch.equal(after[..., i], before[..., i]), name
    assert _accept(model, x) >= base - tol - 1e-9  # the demonstrations kept
    for r in out:
        i = layer.theta_names.index(r["theta"])
        d = tight_direction(layer, i, x)
        assert d != 0 and (r["after"] - r["before"]) * d >= 0  # moved the tight way (or not)
        bound = float(layer.theta_hi[i] if d > 0 else layer.theta_lo[i])
        if abs(r["after"] - bound) > 1e-6:  # stopped short of the range's end: one step on
            step = (bound - r["before"]) / 2**7  # (the bisection's resolution) loses too much
            alone = after.clone()
            alone[..., :] = before  # the others at their trained values
            alone[..., i] = r["after"] + 2 * step
            with torch.no_grad():
                layer.theta_raw.copy_(alone)
            assert _accept(model, x) < base - share
            with torch.no_grad():
                layer.theta_raw.copy_(after)
    assert torch.equal(layer.theta.detach(), after)


def test_tight_direction_reads_the_way_theta_lowers_its_predicate() -> None:
    model, x = _trained()
    layer = model.predicates
    # speed_over_limit ≤ θ and accel_lon ≤ θ: a lower θ is tighter
    assert tight_direction(layer, layer.theta_names.index("SpeedLimit.tolerance"), x) == -1
    assert tight_direction(layer, layer.theta_names.index("Comfortable.forward"), x) == -1


def test_train_records_the_calibration_and_the_figures_after_it() -> None:
    cfg = _cfg(**{"training.norms": NORMS, "training.max_epochs": 2,
                  "training.calibrate": ["SpeedLimit"]})
    demos = _demos(96, 4)
    data = Data(demos[:64], demos[64:], _negatives(demos[64:]), NAMES)
    res = train(cfg, data, torch.device("cpu"))
    (rec,) = res["calibration"]
    assert rec["theta"] == "SpeedLimit.tolerance" and rec["after"] <= rec["before"]
    i = res["model"].predicates.theta_names.index("SpeedLimit.tolerance")
    assert float(res["model"].predicates.theta.detach()[..., i].reshape(-1)[0]) == rec["after"]

