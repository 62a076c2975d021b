"""ONNX helpers shared by the SLN export (`export.onnx`) and the neural critic
(`evaluation.baselines.critic_training`): graphs written node by node, atomic saves, metadata,
the parity check's random inputs.

A module of its own so that the critic's DVC stage depends on this file and not on
export/onnx.py: a change to the SLN's graphs no longer retrains the critics (whose 2-thread
training is not bit-reproducible, so each retrain moved NC's closed-loop scores a little).
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

SCHEMA_VERSION = 1
OPSET = 18
PARITY_TOL = 1e-5


class Nodes:
    """ONNX nodes and folded constants written one by one (names under ``prefix/``)."""

    prefix = "sln"

    def __init__(self) -> None:
        self.nodes: list = []  # onnx NodeProto
        self.inits: list = []  # onnx TensorProto (the folded constants)
        self._n = 0

    def op(self, kind: str, *inputs: str, **attrs) -> str:
        """Append one node; returns its output's name."""
        from onnx import helper

        self._n += 1
        out = f"{self.prefix}/{kind}_{self._n}"
        self.nodes.append(helper.make_node(kind, list(inputs), [out], **attrs))
        return out

    def const(self, value, dtype=np.float32) -> str:
        """A folded constant (initializer); returns its name."""
        from onnx import numpy_helper

        self._n += 1
        name = f"{self.prefix}/c_{self._n}"
        self.inits.append(numpy_helper.from_array(np.asarray(value, dtype), name))
        return name

    def ints(self, values) -> str:
        return self.const(values, np.int64)

    def model(self, name: str, inputs: list, outputs: list):
        """A ModelProto of these nodes and constants (opset `OPSET`); ``inputs`` / ``outputs``:
        onnx ValueInfoProto."""
        from onnx import helper

        graph = helper.make_graph(self.nodes, name, inputs, outputs, self.inits)
        proto = helper.make_model(graph, opset_imports=[helper.make_opsetid("", OPSET)],
                                  producer_name="flora-pipeline")
        proto.ir_version = 10  # what onnxruntime ≥ 1.17 reads (torch.export writes the same)
        return proto


def save(proto, path: Path) -> None:
    """onnx.save, atomically (temp file + rename)."""
    import onnx

    tmp = path.with_name(f".{path.name}.tmp")
    onnx.save(proto, str(tmp))
    os.replace(tmp, path)


def set_metadata(path: Path, meta: dict[str, str]) -> None:
    """Replace the model's metadata_props with ``meta``, check it fully, save atomically."""
    import onnx

    proto = onnx.load(str(path))
    del proto.metadata_props[:]
    for k, v in meta.items():
        proto.metadata_props.add(key=k, value=v)
    onnx.checker.check_model(proto, full_check=True)
    save(proto, path)


def session(path: Path | bytes, threads: int = 1):
    """An onnxruntime session with ``threads`` intra-op threads (`export.scorer.onnx_session`)."""
    from export.session import onnx_session

    return onnx_session(path, threads)


def random_windows(n: int, steps: int, caps: np.ndarray, seed: int) -> np.ndarray:
    """Fresh random inputs in the catalogue's ranges (uniform in ±cap, caps default 10)."""
    rng = np.random.default_rng(seed)
    return (rng.uniform(-1, 1, (n, steps, len(caps))) * caps).astype(np.float32)
