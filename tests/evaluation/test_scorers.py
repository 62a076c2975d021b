"""The crisp scorer of the evaluation is the extracted rules: the hard network of a saved
checkpoint scores every candidate exactly as `export.rules.robustness` of the extracted
ensemble formula (members with their own θ)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

from common.config import load_config
from evaluation.scorers import CrispScorer, make_scorer
from export import rules as R
from features.catalogue import SIGNAL_NAMES
from training.checkpoint import save_checkpoint
from training.train import build_model

ROOT = Path(__file__).resolve().parents[2]
NAMES = ["InDrivable", "SafeTTC", "Stop", "LeadClose", "TrafficLightRed"]


def test_crisp_scorer_equals_the_extracted_rules(tmp_path: Path) -> None:
    cfg = load_config(ROOT / "params.yaml", {"training.members": 3})
    torch.manual_seed(0)
    model = build_model(cfg, NAMES)
    with torch.no_grad():  # most pairs pruned (⊤): the ∧ of the rest varies between candidates
        prop = model.propositional
        prop.pruned.copy_(torch.rand(prop.pruned.shape, generator=torch.Generator().manual_seed(1))
                          < 0.8)
    save_checkpoint(tmp_path / "ensemble.pt", model, cfg, "stopping", NAMES, None)
    rng = np.random.default_rng(0)
    signals = rng.normal(0.0, 1.0, (9, 80, len(SIGNAL_NAMES))).astype(np.float32)
    crisp = CrispScorer(tmp_path).score(signals)
    assert crisp.std() > 1e-3  # the candidates differ: a real comparison
    assert crisp.shape == (9,) and crisp.dtype == np.float32
    # the same formula through the rule extraction (each member's own predicate values)
    with torch.no_grad():
        x = model.predicates(torch.from_numpy(signals))  # [M, N, T, P]
        members = np.stack([
            R.robustness(R.extract(model, m), {n: x[m, ..., i].numpy()
                                               for i, n in enumerate(NAMES)})
            for m in range(3)])  # [M, N]
        expected = model.ensemble(torch.from_numpy(members).T[None].float(), 1.0, True)[0]
    # the same formula; torch and onnxruntime compute the predicates to the last bit apart
    np.testing.assert_allclose(crisp, expected.numpy(), rtol=0, atol=1e-6)
    # with the type's scorer.onnx, the crisp scorer runs its predicates + the crisp logic graph
    # in onnxruntime: the same formula up to the predicates' export parity (≤ 1e−5)
    from export import onnx as onnx_export

    onnx_export.export(model, tmp_path, {"scenario_type": "stopping", "signal_names": SIGNAL_NAMES,
                                         "window_steps": 80, "hz": 20.0, "predicate_names": NAMES})
    on_onnx = CrispScorer(tmp_path)
    assert on_onnx.session is not None
    assert np.abs(on_onnx.score(signals) - expected.numpy()).max() <= 1e-5


def test_make_scorer_rejects_unknown_kinds(tmp_path: Path) -> None:
    import pytest

    with pytest.raises(ValueError, match="sln, crisp, er, nc"):
        make_scorer("oracle", tmp_path)


def test_crisp_scorer_runs_the_compiled_rules_where_the_export_wrote_them(tmp_path: Path
                                                                         ) -> None:
    """With rules.onnx (`export.stage.compile_and_check`), the crisp scorer is the simplified
    rules' robustness: the hard network's sign on every candidate it does not score 0."""
    from export import onnx as onnx_export
    from export.stage import compile_and_check

    cfg = load_config(ROOT / "params.yaml", {"training.members": 3})
    torch.manual_seed(0)
    model = build_model(cfg, NAMES)
    with torch.no_grad():
        prop = model.propositional
        prop.pruned.copy_(torch.rand(prop.pruned.shape, generator=torch.Generator().manual_seed(1))
                          < 0.8)
    save_checkpoint(tmp_path / "ensemble.pt", model, cfg, "stopping", NAMES, None)
    onnx_export.export(model, tmp_path, {"scenario_type": "stopping", "signal_names": SIGNAL_NAMES,
                                         "window_steps": 80, "hz": 20.0, "predicate_names": NAMES})
    ckpt = {"scenario_type": "stopping", "predicates": NAMES, "signals": list(SIGNAL_NAMES),
            "window_steps": 80, "hz": 20.0}
    doc = R.build_rules(model, ckpt)
    signals = np.random.default_rng(0).normal(0.0, 1.0, (9, 80, len(SIGNAL_NAMES))).astype(
        np.float32)
    assert compile_and_check(doc, tmp_path, signals, 0)["compiled_rules"]
    crisp = CrispScorer(tmp_path)
    assert crisp.model is None  # no torch model loaded: the compiled graph alone
    got = crisp.score(signals)
    with torch.no_grad():
        hard = model(torch.from_numpy(signals), hard=True)[0].numpy()
    assert got.std() > 1e-3
    sure = np.abs(hard) > 1e-6
    assert sure.sum() >= 5 and np.array_equal(np.sign(got[sure]), np.sign(hard[sure]))
