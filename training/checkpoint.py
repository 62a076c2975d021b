"""``models/<type>/ensemble.pt``: a trained ensemble's weights with the configuration that
rebuilds it (docs/architecture.md §4).

The file is a torch zip of tensors and plain values only (str, int, float, bool, None, lists,
dicts). It is loaded with ``weights_only=True``: a checkpoint from a DVC remote or the MLflow
registry is data, and a pickle that asks to build any other object (and so could run code) is
refused with `CheckpointError` before anything of it is used.
"""

from __future__ import annotations

import pickle
import re
import zipfile
from pathlib import Path

import torch

from common.config import FloraConfig
from features.catalogue import SIGNAL_NAMES
from features.predicates.layer import PredicateLayer
from training.sln import ScoringLogicNetwork

CHECKPOINT_VERSION = 1
_KEYS = ("version", "predicates", "signals", "training", "window_steps", "hz", "state_dict")


class CheckpointError(ValueError):
    """A checkpoint file that is not a FLoRA ensemble of tensors and plain values."""


def save_checkpoint(
    path: Path,
    model: ScoringLogicNetwork,
    cfg: FloraConfig,
    scenario_type: str,
    names: list[str],
    run_id: str | None,
) -> None:
    """Write the ensemble atomically (a temporary file renamed onto ``path``)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp")
    torch.save(
        {
            "version": CHECKPOINT_VERSION,
            "scenario_type": scenario_type,
            "predicates": names,
            "signals": list(SIGNAL_NAMES),
            "training": cfg.training.model_dump(),
            "window_steps": cfg.etl.window_steps,
            "hz": cfg.etl.hz,
            "run_id": run_id,
            "state_dict": {k: v.cpu() for k, v in model.state_dict().items()},
        },
        tmp,
    )
    tmp.replace(path)


def read_checkpoint(path: Path) -> dict:
    """The checkpoint's contents, unpickling tensors and plain values only."""
    path = Path(path)
    if not zipfile.is_zipfile(path):
        raise CheckpointError(f"{path}: not a readable torch checkpoint (expected a torch zip)")
    try:
        ckpt = torch.load(path, map_location="cpu", weights_only=True)
    except pickle.UnpicklingError as exc:
        found = re.search(r"Unsupported global: GLOBAL (\S+)", str(exc))
        raise CheckpointError(
            f"{path}: refused to load: the checkpoint holds objects other than tensors and "
            "plain values, which could run code when unpickled"
            + (f" (it asks for {found.group(1)})" if found else "")
        ) from exc
    except (RuntimeError, EOFError, OSError) as exc:
        raise CheckpointError(f"{path}: not a readable torch checkpoint ({exc})") from exc
    missing = [k for k in _KEYS if not isinstance(ckpt, dict) or k not in ckpt]
    if missing:
        raise CheckpointError(f"{path}: not a FLoRA ensemble checkpoint (missing {missing})")
    if ckpt["version"] != CHECKPOINT_VERSION:
        raise CheckpointError(
            f"{path}: checkpoint version {ckpt['version']!r}, expected {CHECKPOINT_VERSION}"
        )
    return ckpt


def load_checkpoint(path: Path) -> tuple[ScoringLogicNetwork, dict]:
    """Rebuild the ensemble saved by `save_checkpoint` (CPU)."""
    ckpt = read_checkpoint(path)
    t = ckpt["training"]
    layer = PredicateLayer(ckpt["predicates"], ckpt["signals"], members=t["members"])
    model = ScoringLogicNetwork(
        layer,
        members=t["members"],
        temporal_layers=t["temporal_layers"],
        hardness=t["hardness"],
        aggregation=t["aggregation"],
        seed=t["seed"],
        crisp_off=t.get("crisp_off", 0.0),  # checkpoints before it: sign(w) (docs/method.md §5)
        crisp_and=t.get("crisp_and", 0.5),  # … and the argmax of each ∧/∨ gate
        pairs=t.get("pairs", "all"),  # checkpoints before it: all C(P, 2) pairs
        aggregate_ops=t.get("aggregate_ops", "gated"),  # … learned ∧/∨ gates
        gates=t.get("gates", "soft"),  # … softmax gates and tanh negations
    )
    state = dict(ckpt["state_dict"])
    state.setdefault("propositional.pruned", model.propositional.pruned)  # … nothing pruned
    model.load_state_dict(state)
    theta = model.predicates.theta_raw
    # members that share θ bit for bit read it once (the same values, `_shared_atoms`)
    model.shared_inputs = (model.gates == "straight" and len(model.temporal) <= 2
                           and theta.dim() == 2 and bool((theta == theta[:1]).all()))
    model.eval()
    return model, ckpt
