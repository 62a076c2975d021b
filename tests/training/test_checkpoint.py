"""``ensemble.pt`` holds tensors and plain values only and is loaded without unpickling code: a
shared checkpoint (DVC remote, MLflow registry) that carries a crafted pickle is refused."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch

from common.config import load_config
from features.catalogue import NUM_SIGNALS
from training.checkpoint import CheckpointError, load_checkpoint, save_checkpoint
from training.train import build_model

REPO = Path(__file__).resolve().parents[2]
NAMES = ["InDrivable", "SafeTTC", "LeadClose"]


class _Payload:
    """Unpickling this object would create ``marker``: the code a crafted pickle runs."""

    def __init__(self, marker: Path) -> None:
        self.marker = marker

    def __reduce__(self):
        return (Path.touch, (self.marker,))


@pytest.fixture()
def saved(tmp_path: Path) -> tuple[Path, torch.nn.Module]:
    cfg = load_config(REPO / "params.yaml", {"training.members": 2})
    torch.manual_seed(0)
    model = build_model(cfg, NAMES)
    path = tmp_path / "ensemble.pt"
    save_checkpoint(path, model, cfg, "stopping", NAMES, "run-1")
    return path, model


def test_a_saved_ensemble_loads_back_with_the_same_weights(saved) -> None:
    path, model = saved
    loaded, ckpt = load_checkpoint(path)
    assert ckpt["predicates"] == NAMES and ckpt["run_id"] == "run-1"
    for (k, a), (k2, b) in zip(model.state_dict().items(), loaded.state_dict().items(),
                               strict=True):
        assert k == k2 and torch.equal(a, b)
    assert [p.name for p in path.parent.iterdir()] == ["ensemble.pt"]  # no temp file left
    # one θ for all members (params.yaml's shared_theta): read once, the same scores
    assert model.shared_inputs and loaded.shared_inputs
    x = torch.randn(3, 20, NUM_SIGNALS)
    with torch.no_grad():
        shared = loaded(x)[0]
        loaded.shared_inputs = False
        assert torch.allclose(shared, loaded(x)[0], atol=1e-6)


def test_a_checkpoint_carrying_a_crafted_pickle_is_refused(saved, tmp_path: Path) -> None:
    path, _ = saved
    marker = tmp_path / "pwned"
    ckpt = torch.load(path, weights_only=True)
    ckpt["run_id"] = _Payload(marker)
    torch.save(ckpt, path)
    with pytest.raises(CheckpointError, match=r"ensemble\.pt: refused to load.*could run code"):
        load_checkpoint(path)
    assert not marker.exists()  # nothing of the pickle ran


@pytest.mark.parametrize(
    ("content", "message"),
    [
        (b"not a zip", r"not a readable torch checkpoint"),
        ({"version": 1}, r"not a FLoRA ensemble checkpoint \(missing \['predicates'"),
    ],
)
def test_other_files_are_refused_with_the_file_named(tmp_path: Path, content, message) -> None:
    path = tmp_path / "ensemble.pt"
    if isinstance(content, bytes):
        path.write_bytes(content)
    else:
        torch.save(content, path)
    with pytest.raises(CheckpointError, match=rf"{path.name}: {message}"):
        load_checkpoint(path)
