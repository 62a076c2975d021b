"""The evaluation's per-scenario results, stored as each scenario completes, so that a killed
run restarted with the same inputs skips what is done (docs/method.md §6).

``<reports>/records/<fingerprint>/<scenario>.json`` holds one scenario's records, written
atomically. The fingerprint covers everything a record depends on: the configuration that
reaches the simulation, the source of the packages it runs, and the bytes of every model file
of the evaluated types; so a retrained model, a code change or another parameter starts a
fresh directory, and the stale ones are removed once a run completes.
"""

from __future__ import annotations

import hashlib
import json
import shutil
from pathlib import Path

from common.atomic import write_json
from common.config import FloraConfig
from common.fingerprint import file_digest, source_digest

MODEL_FILES = ("ensemble.pt", "scorer.onnx", "predicates.onnx", "rules.json", "critic.onnx")
PACKAGES = ("common", "etl", "features", "training", "export", "evaluation")


def fingerprint(cfg: FloraConfig, scenario_types: list[str]) -> str:
    """Digest of what the evaluation's records depend on (not of where they run)."""
    e = cfg.evaluation.model_dump(mode="json", exclude={"workers", "scenario_list"})
    models = cfg.path("models")
    h = hashlib.sha256(json.dumps({
        "evaluation": e, "etl": {"hz": cfg.etl.hz, "window_steps": cfg.etl.window_steps},
        "code": source_digest(PACKAGES),
        "models": {t: {f: file_digest(models / t / f) for f in MODEL_FILES}
                   for t in sorted(set(scenario_types))},
    }, sort_keys=True).encode())
    return h.hexdigest()[:20]


class RecordStore:
    """One directory of per-scenario record files."""

    def __init__(self, root: Path, key: str) -> None:
        self.root = Path(root)
        self.dir = self.root / key

    def _file(self, scenario_id: str) -> Path:
        return self.dir / f"{hashlib.sha1(scenario_id.encode()).hexdigest()[:20]}.json"

    def done(self, scenario_ids: list[str]) -> dict[str, list[dict]]:
        """The stored records of those scenarios that have them."""
        out = {}
        for sid in scenario_ids:
            f = self._file(sid)
            if f.exists():
                doc = json.loads(f.read_text())
                if doc.get("scenario_id") == sid:
                    out[sid] = doc["records"]
        return out

    def put(self, scenario_id: str, records: list[dict]) -> None:
        write_json(self._file(scenario_id), {"scenario_id": scenario_id, "records": records})

    def drop_others(self) -> None:
        """Remove the directories of other fingerprints (results of older inputs)."""
        for d in self.root.glob("*"):
            if d.is_dir() and d != self.dir:
                shutil.rmtree(d)
