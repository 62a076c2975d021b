"""Algorithm 1 on tiny data: the regularisation steps, learning, determinism, tracking."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest
import torch

from common.config import load_config
from features.catalogue import SIGNAL_NAMES
from training.auroc import auroc
from training.checkpoint import load_checkpoint
from training.train import Data, build_model, tighten_, train

REPO = Path(__file__).resolve().parents[2]
NAMES = [
    "InDrivable",
    "SafeTTC",
    "SpeedLimit",
    "Comfortable",
    "Stop",
    "Start",
    "EgoStopped",
    "TrafficLightRed",
    "LeadClose",
    "EgoFast",
]


def _cfg(**over):
    base = {
        "training.members": 3,
        "training.max_epochs": 6,
        "training.batch_size": 16,
        "training.patience": 10,
        "training.threads": 1,
    }
    base.update(over)
    return load_config(REPO / "params.yaml", base)


def _demos(n: int, seed: int) -> torch.Tensor:
    """Tiny 'demonstrations': comfortable, in lane, under the limit, keeping a gap."""
    rng = np.random.default_rng(seed)
    x = np.zeros((n, 20, len(SIGNAL_NAMES)), np.float32)
    idx = {s: i for i, s in enumerate(SIGNAL_NAMES)}
    x[..., idx["speed"]] = rng.uniform(3, 10, (n, 1))
    x[..., idx["accel_lon"]] = rng.normal(0, 0.3, (n, 20))
    x[..., idx["drivable_margin"]] = rng.uniform(0.8, 3, (n, 1))
    x[..., idx["ttc"]] = 10.0
    x[..., idx["speed_limit"]] = 13.4
    x[..., idx["speed_over_limit"]] = x[..., idx["speed"]] - 13.4
    x[..., idx["lead_gap"]] = rng.uniform(20, 60, (n, 1))
    x[..., idx["time_headway"]] = 10.0
    return torch.from_numpy(x)


def _negatives(demos: torch.Tensor) -> torch.Tensor:
    idx = {s: i for i, s in enumerate(SIGNAL_NAMES)}
    bad = demos.clone()
    bad[..., idx["drivable_margin"]] = -2.0  # off the road
    bad[..., idx["accel_lon"]] = -6.0  # harsh braking
    bad[..., idx["ttc"]] = 0.8
    return bad


def test_tightening_moves_theta_to_lower_the_score() -> None:
    cfg = _cfg(**{"training.alpha": 0.05, "training.beta": 0.0})
    model = build_model(cfg, NAMES)
    x = _demos(16, 0)
    s, _ = model(x)
    (-s.mean()).backward()
    before = model.predicates.theta.detach().clone()
    with torch.no_grad():
        s0 = model(x)[0].mean()
    tighten_(model, 0.05)
    after = model.predicates.theta.detach()
    assert not torch.equal(before, after)
    lo, hi = model.predicates.theta_lo, model.predicates.theta_hi
    assert (after >= lo - 1e-6).all() and (after <= hi + 1e-6).all()  # clamped to ranges
    with torch.no_grad():
        s1 = model(x)[0].mean()
    assert s1 < s0  # θ moved against the score's gradient


def test_short_training_raises_val_score_gives_auroc_above_half_and_is_deterministic() -> None:
    # the regularisation deliberately trades score for non-trivial rules (the paper's Table IV):
    # the optimiser's own progress is checked without it, the default run's AUROC below
    cfg = _cfg(**{"training.alpha": 0.0, "training.beta": 0.0})
    demos = _demos(96, 1)
    data = Data(demos[:64], demos[64:], _negatives(demos[64:]), NAMES)
    a = train(cfg, data, torch.device("cpu"))
    b = train(cfg, data, torch.device("cpu"))
    hist = a["history"]
    assert hist[a["loss_epoch"]]["val_score"] > hist[0]["val_score"] or a["loss_epoch"] == 0
    aurocs = [h["auroc"] for h in hist]  # the default keeps the epoch of the best val AUROC
    assert aurocs[a["best_epoch"]] >= max(aurocs) - 1e-6
    assert max(h["val_score"] for h in hist) > hist[0]["val_score"] - 1e-9
    # straight-through gates flip operators and literals, so the score is not monotone over
    # epochs (this tiny run climbs, then drops at epoch 3): the optimiser must climb at first
    assert max(h["train_score"] for h in hist[1:3]) > hist[0]["train_score"]
    assert hist[a["best_epoch"]]["auroc"] > 0.5
    for (ka, va), (kb, vb) in zip(
        a["model"].state_dict().items(), b["model"].state_dict().items(), strict=True
    ):
        assert ka == kb and torch.equal(va, vb), ka  # same seed → identical weights
    regularised = train(_cfg(), data, torch.device("cpu"))
    assert regularised["history"][regularised["best_epoch"]]["auroc"] > 0.5
    by_loss = train(_cfg(**{"training.select": "val_loss"}), data, torch.device("cpu"))
    assert by_loss["best_epoch"] == by_loss["loss_epoch"] == regularised["loss_epoch"]
    c = train(
        _cfg(**{"training.alpha": 0.0, "training.beta": 0.0, "training.seed": 7}),
        data,
        torch.device("cpu"),
    )
    assert any(
        not torch.equal(va, vc)
        for va, vc in zip(
            a["model"].state_dict().values(), c["model"].state_dict().values(), strict=True
        )
    )


def test_selection_breaks_auroc_ties_by_val_score_and_the_stop_follows_the_selection() -> None:
    """AUROC saturates (stationary: 0.992 from epoch 7 while the val score still rose from
    −0.30 to +0.04): of the tied epochs the one with the best val score is kept, not the
    earliest, whose members were negative on every demonstration (⊥ rules)."""
    from training.train import _better, _selection_key

    def row(a, v):
        return {"auroc": a, "val_score": v}

    assert _better(_selection_key(row(0.99, 0.1), "val_auroc", 3),
                   _selection_key(row(0.99, -0.3), "val_auroc", 1))
    assert not _better(_selection_key(row(0.98, 0.5), "val_auroc", 3),
                       _selection_key(row(0.99, -0.3), "val_auroc", 1))
    assert _better(_selection_key(row(0.5, 0.2), "val_loss", 2),
                   _selection_key(row(0.9, 0.1), "val_loss", 1))  # val_loss: AUROC unused
    nan = float("nan")  # no negatives: the val score decides
    assert _better(_selection_key(row(nan, 0.2), "val_auroc", 2),
                   _selection_key(row(nan, 0.1), "val_auroc", 1))
    # separable negatives: AUROC 1 at every epoch, so the val score picks among them
    demos = _demos(96, 1)
    data = Data(demos[:64], demos[64:], _negatives(demos[64:]), NAMES)
    out = train(_cfg(**{"training.patience": 2, "training.max_epochs": 12,
                        "training.select": "val_auroc", "training.stop": "selected"}), data,
                torch.device("cpu"))
    hist = out["history"]
    top = max(h["auroc"] for h in hist)
    tied = [h["val_score"] for h in hist if h["auroc"] >= top - 1e-6]
    assert len(tied) > 1 and hist[out["best_epoch"]]["val_score"] == max(tied)
    # early stop: `patience` epochs without a better selected epoch, whatever the val loss did
    assert len(hist) == 12 or len(hist) == out["best_epoch"] + 1 + 2


def test_accept_auroc_keeps_the_most_discriminating_epoch_that_accepts_enough() -> None:
    from training.train import _better, _selection_key

    def row(acc, a, v):
        return {"val_accept": acc, "auroc": a, "val_score": v}

    key = lambda r: _selection_key(r, "accept_auroc", 0, 0.95)  # noqa: E731
    assert _better(key(row(0.96, 0.90, 0.1)), key(row(0.99, 0.80, 0.5)))  # both accept 95 %
    assert _better(key(row(0.97, 0.80, 0.1)), key(row(0.90, 0.99, 0.5)))  # one does not
    assert _better(key(row(0.90, 0.50, 0.1)), key(row(0.80, 0.99, 0.5)))  # neither: accept
    assert not _better(key(row(0.96, 0.90, 0.1)), key(row(0.97, 0.90, 0.1)))  # equal: no


def test_the_val_loss_stop_counts_epochs_since_the_best_val_loss() -> None:
    demos = _demos(96, 1)
    data = Data(demos[:64], demos[64:], _negatives(demos[64:]), NAMES)
    out = train(_cfg(**{"training.patience": 2, "training.max_epochs": 12,
                        "training.stop": "val_loss"}), data, torch.device("cpu"))
    hist = out["history"]
    best = int(np.argmin([h["val_loss"] for h in hist]))
    assert out["loss_epoch"] == best
    assert len(hist) == 12 or len(hist) == best + 1 + 2
    assert out["final"]["val_accept"] is not None and "pruned_fraction" in out["final"]


def test_min_epoch_windows_gives_small_types_whole_extra_passes(monkeypatch) -> None:
    from training import train as train_mod

    steps = []
    real = train_mod.tighten_
    monkeypatch.setattr(train_mod, "tighten_",
                        lambda m, a, *rest: (steps.append(1), real(m, a, *rest)))
    demos = _demos(56, 2)
    data = Data(demos[:40], demos[40:], _negatives(demos[40:]), NAMES)
    for windows, want in ((0, 3), (40, 3), (41, 5), (100, 8)):  # batch 16: ⌈passes·40 / 16⌉
        steps.clear()
        train(_cfg(**{"training.max_epochs": 1, "training.min_epoch_windows": windows}), data,
              torch.device("cpu"))
        assert len(steps) == want, windows


def test_auroc() -> None:
    assert auroc(np.array([1.0, 2.0]), np.array([0.0, -1.0])) == 1.0
    assert auroc(np.array([0.0]), np.array([0.0])) == 0.5
    assert auroc(np.array([-1.0, 0.5]), np.array([0.0, 1.0])) == 0.25


def test_run_writes_checkpoint_metrics_and_mlflow(
    etl_small: Path, tmp_path: Path, mlflow_uri: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    from training import train as train_mod

    monkeypatch.setenv("MLFLOW_TRACKING_URI", mlflow_uri)
    cfg = _cfg(**{"training.max_epochs": 2, "training.max_train_windows": 64})
    m = train_mod.run(
        cfg,
        "traversing",
        data_dir=etl_small / "pred",
        negatives_dir=etl_small / "neg",
        models_dir=tmp_path / "models",
        metrics_dir=tmp_path / "metrics",
    )
    report = json.loads((tmp_path / "models/traversing/train_report.json").read_text())
    assert report == m and m["mlflow_run_id"] and m["epochs"] == 2 and 0 <= m["auroc"] <= 1
    # DVC's metrics file keeps the figures compared across experiments
    saved = json.loads((tmp_path / "metrics/train/traversing.json").read_text())
    assert saved == {k: m[k] for k in train_mod.KEY_METRICS}
    model, ckpt = load_checkpoint(tmp_path / "models/traversing/ensemble.pt")
    assert ckpt["run_id"] == m["mlflow_run_id"] and ckpt["signals"] == list(SIGNAL_NAMES)
    import mlflow

    mlflow.set_tracking_uri(mlflow_uri)
    run = mlflow.get_run(m["mlflow_run_id"])
    assert run.data.tags["scenario_type"] == "traversing" and "git_commit" in run.data.tags
    assert float(run.data.params["alpha"]) == cfg.training.alpha
    hist = mlflow.tracking.MlflowClient().get_metric_history(m["mlflow_run_id"], "val_score")
    assert len(hist) == 2
    arts = {a.path for a in mlflow.tracking.MlflowClient().list_artifacts(m["mlflow_run_id"])}
    assert {"ensemble.pt", "curves.png"} <= arts
    shutil.rmtree(tmp_path / "models")


def test_ablation_scales_the_papers_grid_to_our_lr_and_writes_the_table(
    monkeypatch, tmp_path: Path
) -> None:
    """`flora ablate`: the paper's α/β (for its lr 1e−4) scaled by lr / 1e−4, the figures taken
    at the best-val-loss epoch, one row per grid point, Markdown + JSON written."""
    from training import ablation

    demos = _demos(48, 4)
    data = Data(demos[:32], demos[32:], _negatives(demos[32:]), NAMES)
    monkeypatch.setattr(ablation, "load_data", lambda *a, **k: data)
    monkeypatch.setattr(ablation, "grid", lambda: [("α", 0.0, 1e-3), ("α", 1e-5, 1e-3)])
    cfg = _cfg(**{"training.max_epochs": 3, "training.lr": 1e-2})
    rows = ablation.run(cfg, "stopping", seeds=2, out_dir=tmp_path, track=False, progress=False)
    assert [(r["alpha_used"], r["beta_used"]) for r in rows] == [
        pytest.approx((0.0, 0.1)),
        pytest.approx((1e-3, 0.1)),
    ]
    assert all(len(r["runs"]) == 2 and 1 <= r["mean"]["epochs_to_converge"] <= 3 for r in rows)
    table = (tmp_path / "ablation_stopping.md").read_text()
    assert "| α used | β used |" in table and table.count("\n| α |") == 2
    assert "| 11 |" in table and "| 37 |" in table  # the paper's Table IV beside (α 0, 1e−5)
    assert json.loads((tmp_path / "ablation_stopping.json").read_text())[1]["alpha"] == 1e-5


def test_data_sign_init_makes_every_literal_true_on_the_demos_so_no_member_is_bottom() -> None:
    """Random negation signs over all C(P, 2) pairs make a dense random 2-CNF, ⊥ once the β
    step turns the aggregation into ∧; with the signs set from the demonstrations the
    assignment "every atom as on the demos on average" satisfies every cluster."""
    from export import rules as R
    from training.train import init_signs_from_data

    cfg = _cfg(**{"training.members": 4})
    model = build_model(cfg, NAMES)
    demos = _demos(64, seed=0)
    before = model.propositional.neg.detach().clone()
    mean = init_signs_from_data(model, demos, samples=32, seed=0)
    neg = model.propositional.neg.detach()
    j, k = model.propositional.j, model.propositional.k
    for side, idx in ((0, j), (1, k)):
        m = mean[:, idx]
        assert torch.equal(torch.sign(neg[..., side])[m != 0], torch.sign(m)[m != 0])
        assert torch.equal(neg[..., side].abs(), before[..., side].abs())  # magnitudes kept
    with torch.no_grad():  # every aggregation gate ∧, as the β step makes it
        model.aggregate.gate[..., 0] = 5.0
        model.aggregate.gate[..., 1] = 0.0
    kinds = dict.fromkeys(NAMES, "action")
    for m in range(cfg.training.members):
        assert R.describe(R.extract(model, m), NAMES, kinds)["contradiction"] is False


def test_norm_literals_stay_positive_through_training_and_other_literals_may_flip() -> None:
    """``training.norms``: every literal of a norm action (here Comfortable, SafeTTC) is
    positive at the start and after training, so no extracted rule asks for its negation;
    the other literals keep whatever sign they learn (some are negative)."""
    from export import rules as R
    from training.train import fix_norm_signs_, norm_indices

    norms = ["Comfortable", "SafeTTC"]
    cfg = _cfg(**{"training.norms": norms, "training.max_epochs": 3})
    demos = _demos(96, 2)
    data = Data(demos[:64], demos[64:], _negatives(demos[64:]), NAMES)
    model = train(cfg, data, torch.device("cpu"))["model"]
    prop = model.propositional
    idx = norm_indices(NAMES, norms)
    assert idx is not None and sorted(idx.tolist()) == [NAMES.index(n) for n in sorted(
        norms, key=NAMES.index)]
    for side, col in ((0, prop.j), (1, prop.k)):
        w = prop.neg[..., side]
        on = torch.isin(col, idx)
        assert on.any() and bool((w[:, on] > 0).all())
        assert bool((w[:, ~on] < 0).any())  # the others are free
    cnf = R.to_cnf(R.extract(model), NAMES).clauses or []
    assert not any(x["negated"] and x["predicate"] in norms for c in cnf for x in c)
    with torch.no_grad():  # the fix itself: a negative norm literal turns positive
        prop.neg[:, 0, 0] = -abs(prop.neg[:, 0, 0])
    fix_norm_signs_(model, torch.tensor([int(prop.j[0])]))
    assert bool((prop.neg[:, 0, 0] > 0).all())
