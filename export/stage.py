"""`flora export`: a trained ensemble → scorer.onnx (+ predicates.onnx), rules.json, MLflow model.

For one scenario type: load ``models/<type>/ensemble.pt``, export the fused ONNX graph and check
it against torch on random and real (val) windows (≤ 1e−5, recorded), extract and simplify the
crisp rules (``rules.json``, validated against ``export/rules.schema.json``) and compile them
(``rules.onnx``, `export.compiled`, checked exact against their robustness), log the ONNX model
to the type's MLflow training run (explicit signature with a dynamic N, explicit pip
requirements), register it as ``flora-<type>`` with the alias ``champion``, and write
``metrics/export/<type>.json``.
"""

from __future__ import annotations

import json
import logging
import time
from pathlib import Path

import numpy as np

from common.atomic import write_json
from common.config import FloraConfig

logger = logging.getLogger(__name__)

# metrics/export/<type>.json (what `dvc metrics show` compares); the rest: export_report.json
KEY_METRICS = ("rules", "rules_without_action", "fidelity_sign_agreement", "onnx_max_abs_diff")

ALIAS = "champion"  # MLflow reserves "latest"


def _log_to_mlflow(
    cfg: FloraConfig,
    scenario_type: str,
    run_id: str | None,
    model_dir: Path,
    members: int,
    report: dict,
    rules_summary: dict,
) -> str | None:
    """Log the ONNX model to the training run and register it; returns the model version."""
    import onnx
    import onnxruntime
    from mlflow.models import ModelSignature
    from mlflow.types import Schema, TensorSpec

    from common.tracking import mlflow_client
    from features.catalogue import NUM_SIGNALS

    mlflow = mlflow_client(cfg)
    steps = cfg.etl.window_steps

    signature = ModelSignature(
        inputs=Schema([TensorSpec(np.dtype(np.float32), (-1, steps, NUM_SIGNALS), "signals")]),
        outputs=Schema(
            [
                TensorSpec(np.dtype(np.float32), (-1,), "score"),
                TensorSpec(np.dtype(np.float32), (-1, members), "member_scores"),
            ]
        ),
    )
    name = f"flora-{scenario_type}"
    kwargs = {"run_id": run_id} if run_id else {"run_name": f"export-{scenario_type}"}
    with mlflow.start_run(**kwargs):
        mlflow.set_tag("exported", "true")
        mlflow.log_metrics(
            {
                "onnx_max_abs_diff": report["max_abs_diff"],
                **{f"rules_{k}": float(v) for k, v in rules_summary.items() if v is not None},
            }
        )
        info = mlflow.onnx.log_model(
            onnx.load(str(model_dir / "scorer.onnx")),
            name="scorer",
            signature=signature,
            pip_requirements=[
                f"onnxruntime=={onnxruntime.__version__}",
                f"onnx=={onnx.__version__}",
                f"numpy=={np.__version__}",
            ],
            registered_model_name=name,
            await_registration_for=30,
        )
        mlflow.log_artifact(str(model_dir / "rules.json"))
    client = mlflow.tracking.MlflowClient()
    version = info.registered_model_version
    if version is not None:
        client.set_registered_model_alias(name, ALIAS, str(version))
    return None if version is None else str(version)


def compile_and_check(doc: dict, model_dir: Path, val: np.ndarray | None, seed: int) -> dict:
    """rules.onnx (`export.compiled`) beside rules.json, checked on val windows and fresh
    random ones against `export.rules.robustness` on its own predicates (must be equal) and
    its predicates against predicates.onnx; returns the figures for the export report. A
    capped ensemble CNF has no rule list: no rules.onnx (the crisp scorer then runs the
    network's hard-mode graph)."""
    from export import rules as rules_mod
    from export.compiled import COMPILED_FILE, compile_rules
    from export.graph import PARITY_TOL, random_windows, save, session
    from features.catalogue import SIGNALS

    path = model_dir / COMPILED_FILE
    try:
        proto, checked = compile_rules(doc), compile_rules(doc, predicates=True)
    except ValueError as exc:
        path.unlink(missing_ok=True)
        logger.warning("%s: no %s (%s)", model_dir, COMPILED_FILE, exc)
        return {"compiled_rules": False}
    meta = {p.key: p.value for p in proto.metadata_props}
    names, sets = json.loads(meta["predicate_names"]), json.loads(meta["theta_sets"])
    sess = session(checked.SerializeToString())
    lean = session(proto.SerializeToString())
    full = session(model_dir / "predicates.onnx")
    catalogue = [p["name"] for p in doc["predicates"]]
    caps = np.array([sig.cap if sig.cap is not None else 10.0 for sig in SIGNALS], np.float32)
    inputs = [random_windows(64, int(doc["window_steps"]), caps[:len(doc["signals"])], seed)]
    if val is not None and len(val):
        inputs.append(np.ascontiguousarray(val, dtype=np.float32))
    formula = {"op": "and", "args": [rules_mod.rule_formula(r)
                                     for r in doc["ensemble"]["rules"]]}
    worst_pred = 0.0
    cols = [catalogue.index(n) for n in names]
    for x in inputs:
        score, preds = sess.run(["score", "predicates"], {"signals": x})
        if not np.array_equal(lean.run(["score"], {"signals": x})[0], score):
            raise RuntimeError(f"{path}: the deployed graph differs from the checked one")
        values = {rules_mod.atom_name(n, m): preds[:, k, :, i]
                  for k, m in enumerate(sets) for i, n in enumerate(names)}
        want = np.broadcast_to(np.asarray(rules_mod.robustness(formula, values), np.float32),
                               score.shape)
        if not np.array_equal(score, want):
            raise RuntimeError(f"{path}: the compiled rules differ from their robustness by "
                               f"{float(np.nanmax(np.abs(score - want))):.2e}")
        deployed = full.run(["predicates"], {"signals": x})[0]  # [N, M, T, P]
        for k, m in enumerate(sets):
            diff = np.abs(preds[:, k] - deployed[:, m or 0][..., cols])
            worst_pred = max(worst_pred, float(diff.max()))
    if worst_pred > PARITY_TOL:
        raise RuntimeError(f"{path}: predicates differ from predicates.onnx by "
                           f"{worst_pred:.2e} (> {PARITY_TOL})")
    save(proto, path)
    return {"compiled_rules": True, "compiled_predicates": len(names),
            "compiled_nodes": len(proto.graph.node),
            "compiled_max_abs_diff_predicates": worst_pred}


def run(
    cfg: FloraConfig,
    scenario_type: str,
    *,
    model_dir: Path | None = None,
    data_dir: Path | None = None,
    metrics_dir: Path | None = None,
    track: bool = True,
) -> dict:
    from export import onnx as onnx_export
    from export import rules as rules_mod
    from training.checkpoint import load_checkpoint
    from training.pooling import pooling_reason, read_type_windows

    model_dir = Path(model_dir or cfg.path("models") / scenario_type)
    data_dir = Path(data_dir or cfg.path("predicates"))
    metrics_dir = Path(metrics_dir or cfg.path("metrics")) / "export"
    ckpt_path = model_dir / "ensemble.pt"
    if not ckpt_path.exists():
        raise FileNotFoundError(
            f"{ckpt_path}: no trained ensemble (run `flora train "
            f"--scenario-type {scenario_type}` first)"
        )
    t0 = time.perf_counter()
    model, ckpt = load_checkpoint(ckpt_path)
    pooled = pooling_reason(cfg, data_dir, scenario_type) is not None
    val, _ = (
        read_type_windows(cfg, data_dir, scenario_type, "val", pooled)
        if pooled or (data_dir / f"scenario_type={scenario_type}").exists()
        else (np.zeros((0,)), None)
    )
    meta = {
        "scenario_type": scenario_type,
        "signal_names": ckpt["signals"],
        "window_steps": ckpt["window_steps"],
        "hz": ckpt["hz"],
        "training_run_id": ckpt.get("run_id"),
        "predicate_names": ckpt["predicates"],
    }
    report = onnx_export.export(
        model, model_dir, meta, real=val if len(val) else None, seed=cfg.training.seed
    )
    doc = rules_mod.build_rules(model, ckpt, val_signals=val[:512] if len(val) else None)
    rules_mod.write(model_dir / "rules.json", doc)
    compiled = compile_and_check(doc, model_dir, val[:256] if len(val) else None,
                                 cfg.training.seed)
    summary = doc["ensemble"]["complexity"]
    version = None
    if track:
        version = _log_to_mlflow(
            cfg, scenario_type, ckpt.get("run_id"), model_dir, model.members, report, summary
        )
    metrics = {
        "scenario_type": scenario_type,
        "onnx_max_abs_diff": report["max_abs_diff"],
        "onnx_max_abs_diff_predicates": report["max_abs_diff_predicates"],
        "parity_windows": report["checked_windows"],
        "real_windows": report["real_windows"],
        "rules": summary["rules"],
        # rules with no action literal ("condition → ⊥"): they constrain the world, not the plan
        "rules_without_action": sum(not r["then"] for r in doc["ensemble"]["rules"] or []),
        "ensemble_contradiction": doc["ensemble"]["contradiction"],
        "condition_predicates": summary["conditions"],
        "action_predicates": summary["actions"],
        "ensemble_trivial": doc["ensemble"]["trivial"],
        "trivial_members": sum(bool(m["trivial"]) for m in doc["members"]),
        "capped_members": sum(bool(m["cnf_capped"]) for m in doc["members"]),
        "registered_version": version,
        "mlflow_run_id": ckpt.get("run_id"),
        "export_seconds": time.perf_counter() - t0,
        **compiled,
    }
    fid = doc["ensemble"].get("fidelity") or {}
    if fid:
        metrics["fidelity_sign_agreement"] = fid.get("sign_agreement")
    # the full record beside the model; DVC's metrics keep the figures compared across runs
    write_json(model_dir / "export_report.json", metrics)
    write_json(metrics_dir / f"{scenario_type}.json",
               {k: metrics.get(k) for k in KEY_METRICS})
    return metrics
