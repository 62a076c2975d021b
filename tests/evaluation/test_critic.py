"""NC neural-critic baseline: learns to tell demonstrations from perturbed plans, deterministic
under its seed, exported ONNX matches torch for any N, the runtime rejects bad input."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
import torch

from common.config import FloraConfig, load_config
from evaluation.baselines import critic, critic_training
from export.scorer import ScorerInputError
from features.catalogue import SIGNAL_INDEX, SIGNAL_NAMES
from features.tensors import negatives_schema, parquet_schema

REPO = Path(__file__).resolve().parents[2]
STEPS, S = 80, len(SIGNAL_NAMES)
TYPE = "stopping"


def _windows(rng: np.random.Generator, n: int) -> np.ndarray:
    """Demonstration-like windows: noise around per-channel offsets, speed ≈ 8 m/s."""
    x = rng.normal(0.0, 1.0, (n, STEPS, S)).astype(np.float32)
    x[..., SIGNAL_INDEX["speed"]] += 8.0
    return x


def _perturbed(rng: np.random.Generator, n: int, kind: str) -> np.ndarray:
    x = _windows(rng, n)
    if kind == "speeding":
        x[..., SIGNAL_INDEX["speed"]] += 6.0
    else:  # harsh_brake
        x[..., SIGNAL_INDEX["accel_lon"]] -= 5.0
    return x


def _write(path: Path, signals: np.ndarray, split: str, kinds: list[str] | None = None) -> None:
    n = len(signals)
    cols = {
        "window_id": [f"log-{split}/{i:06d}/{TYPE}" for i in range(n)],
        "log_name": [f"log-{split}"] * n,
        "scenario_token": ["00"] * n,
        "scenario_tag": ["stopping_with_lead"] * n,
        "location": ["us-nv-las-vegas-strip"] * n,
        "map_name": ["us-nv-las-vegas-strip"] * n,
        "start_timestamp_us": list(range(n)),
        "start_frame": list(range(n)),
        "split": [split] * n,
        "signals": pa.FixedShapeTensorArray.from_numpy_ndarray(signals),
    }
    schema = parquet_schema(STEPS)
    if kinds is not None:
        cols["perturbation"] = kinds
        schema = negatives_schema(STEPS)
    path.parent.mkdir(parents=True, exist_ok=True)
    pq.write_table(pa.table(cols, schema=schema), path)


@pytest.fixture(scope="module")
def cfg(tmp_path_factory: pytest.TempPathFactory) -> FloraConfig:
    """Tiny hand-made predicate tensors and negatives (fixed seed) and a small critic."""
    root = tmp_path_factory.mktemp("critic")
    rng = np.random.default_rng(7)
    for split, n in (("train", 40), ("val", 16)):
        part = f"scenario_type={TYPE}/part-log-{split}.parquet"
        _write(root / "pred" / part, _windows(rng, n), split)
        kinds = ["speeding", "harsh_brake"] * (n // 2 if split == "train" else n)
        neg = np.concatenate(
            [_perturbed(rng, 1, k) for k in kinds]  # one kind per train window, all for val
        )
        _write(root / "neg" / part, neg, split, kinds)
    return load_config(
        REPO / "params.yaml",
        {
            "paths.predicates": str(root / "pred"),
            "paths.negatives": str(root / "neg"),
            "paths.models": str(root / "models"),
            "paths.metrics": str(root / "metrics"),
            "critic.hidden": 8,
            "critic.batch_size": 16,
            "critic.max_epochs": 6,
            "critic.patience": 3,
            "critic.max_train_windows": 32,
            "critic.seed": 3,
        },
    )


@pytest.fixture(scope="module")
def stage(cfg: FloraConfig) -> dict:
    return critic_training.run(cfg, TYPE, progress=False)


def test_stage_learns_to_separate_and_writes_outputs(stage: dict, cfg: FloraConfig) -> None:
    assert stage["val_auroc"] > 0.9
    assert set(stage["val_auroc_by_perturbation"]) == {"speeding", "harsh_brake"}
    assert stage["val_score_demonstrations"] > stage["val_score_negatives"]
    assert stage["parity"]["max_abs_diff"] <= 1e-5
    assert stage["parity"]["real_windows"] > 0
    assert (stage["train_positives"], stage["train_negatives"]) == (32, 32)  # capped, seeded
    assert (stage["val_positives"], stage["val_negatives"]) == (16, 32)
    assert 1 <= stage["epochs"] <= cfg.critic.max_epochs
    written = json.loads((cfg.path("metrics") / "critic" / f"{TYPE}.json").read_text())
    assert written == {k: stage[k] for k in critic_training.KEY_METRICS}  # what DVC compares
    model_dir = cfg.path("models") / TYPE
    assert json.loads((model_dir / "critic_report.json").read_text()) == json.loads(
        json.dumps(stage))  # the full record beside the model
    # no temp files left
    assert sorted(p.name for p in model_dir.iterdir()) == ["critic.onnx", "critic_report.json"]


def test_onnx_graph_metadata_and_opset(stage: dict, cfg: FloraConfig) -> None:
    import onnx

    proto = onnx.load(str(cfg.path("models") / TYPE / "critic.onnx"))
    onnx.checker.check_model(proto)
    meta = {p.key: p.value for p in proto.metadata_props}
    assert json.loads(meta["signal_names"]) == list(SIGNAL_NAMES)
    assert meta["scenario_type"] == TYPE and meta["window_steps"] == "80"
    assert "re-creation" in meta["model"]
    assert max(o.version for o in proto.opset_import if o.domain in ("", "ai.onnx")) >= 18
    assert [i.name for i in proto.graph.input] == ["signals"]
    assert [o.name for o in proto.graph.output] == ["score"]


def test_training_is_deterministic_under_seed(cfg: FloraConfig) -> None:
    data = critic_training.load_data(cfg, TYPE, cfg.path("predicates"), cfg.path("negatives"))
    a = critic_training.train(cfg, data, progress=False)["model"].state_dict()
    b = critic_training.train(cfg, data, progress=False)["model"].state_dict()
    assert all(torch.equal(a[k], b[k]) for k in a)
    other = cfg.model_copy(update={"critic": cfg.critic.model_copy(update={"seed": 4})})
    c = critic_training.train(other, data, progress=False)["model"].state_dict()
    assert not torch.equal(a["encoder.0.weight"], c["encoder.0.weight"])


def test_runtime_matches_torch_for_dynamic_n(stage: dict, cfg: FloraConfig) -> None:
    # same seed and data → the same weights as the stage exported
    data = critic_training.load_data(cfg, TYPE, cfg.path("predicates"), cfg.path("negatives"))
    model = critic_training.train(cfg, data, progress=False)["model"]
    runtime = critic.Critic.load(cfg.path("models") / TYPE)
    assert runtime.signal_names == SIGNAL_NAMES and runtime.window_steps == STEPS
    rng = np.random.default_rng(0)
    for n in (1, 7):
        x = np.concatenate([_windows(rng, n - n // 2), _perturbed(rng, n // 2, "speeding")])
        got = runtime.score(x)
        assert got.shape == (n,) and got.dtype == np.float32
        assert np.all(np.abs(got) < 1.0)
        with torch.no_grad():
            want = model(torch.from_numpy(x)).numpy()
        assert np.abs(got - want).max() <= 1e-5
    assert runtime.score(data.val_pos).mean() > runtime.score(data.val_neg).mean()


@pytest.mark.parametrize(
    ("signals", "message"),
    [
        (np.zeros((2, STEPS, S - 1), np.float32), "expected shape"),
        (np.zeros((STEPS, S), np.float32), "expected shape"),
        (np.zeros((0, STEPS, S), np.float32), "N ≥ 1"),
        (np.zeros((2, STEPS, S), np.int64), "expected float32"),
        ([[0.0]], "numpy array"),
    ],
)
def test_runtime_rejects_bad_input(stage: dict, cfg: FloraConfig, signals, message: str) -> None:
    runtime = critic.Critic.load(cfg.path("models") / TYPE)
    with pytest.raises(critic.CriticInputError, match=message):
        runtime.score(signals)


def test_runtime_rejects_nan_naming_the_channel(stage: dict, cfg: FloraConfig) -> None:
    runtime = critic.Critic.load(cfg.path("models") / TYPE)
    x = np.zeros((3, STEPS, S), np.float32)
    x[2, 5, SIGNAL_INDEX["accel_lon"]] = np.nan
    with pytest.raises(ScorerInputError, match=r"candidate 2, step 5, .*'accel_lon'"):
        runtime.score(x)
    assert runtime.score(x.astype(np.float64)[:2]).dtype == np.float32  # float64 is converted


def test_runtime_does_not_import_torch(stage: dict, cfg: FloraConfig) -> None:
    code = (
        "import sys, numpy as np; from evaluation.baselines.critic import Critic; "
        f"c = Critic.load({str(cfg.path('models') / TYPE)!r}); "
        f"c.score(np.zeros((2, {STEPS}, {S}), np.float32)); "
        "assert 'torch' not in sys.modules, 'torch was imported'"
    )
    subprocess.run([sys.executable, "-c", code], check=True, cwd=REPO, timeout=60)


def test_missing_partition_says_which_path(cfg: FloraConfig) -> None:
    with pytest.raises(FileNotFoundError, match="scenario_type=turn"):
        critic_training.load_data(cfg, "turn", cfg.path("predicates"), cfg.path("negatives"))
