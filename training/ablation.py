"""The paper's regularisation ablation (its Table IV), reproduced on our data for one type.

α ∈ {0, 1e−7, 1e−6, 1e−5, 1e−4} at β = 1e−3, and β ∈ {0, 1e−5, 1e−4, 1e−3, 1e−2} at
α = 1e−5, over several seeds: epochs to converge (best val epoch + 1) and the fraction of
trivial members at that epoch (the paper's protocol: the model at the best val loss, whatever
``training.select`` says), plus val score and AUROC. The grid values are the paper's, which it
uses with lr 1e−4; with ``scale_with_lr`` (the default) they are multiplied by lr / 1e−4, so
each step keeps the paper's size relative to Adam's (params.yaml's lr is 1e−2: α, β × 100),
and the table shows both. Everything else comes from params.yaml. The table
is written as Markdown and JSON (``reports/ablation_<type>.{md,json}``) and every run is
logged to MLflow with ``stage=ablation``.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
import torch

from common.atomic import write_json, write_text
from common.config import FloraConfig
from training.train import load_data, select_device, train

ALPHAS = (0.0, 1e-7, 1e-6, 1e-5, 1e-4)
BETAS = (0.0, 1e-5, 1e-4, 1e-3, 1e-2)
ALPHA_AT, BETA_AT = 1e-5, 1e-3
PAPER_LR = 1e-4  # the learning rate the paper's α/β values go with
# the paper's Table IV as printed (following, 10 runs, lr 1e−4): epochs to converge, trivial share
PAPER_TABLE_IV = {
    "α": {0.0: (11, 1.0), 1e-7: (13, 0.9), 1e-6: (24, 0.4), 1e-5: (37, 0.0), 1e-4: (99, 0.0)},
    "β": {0.0: (11, 1.0), 1e-5: (12, 1.0), 1e-4: (27, 0.5), 1e-3: (37, 0.0), 1e-2: (131, 0.0)},
}


def grid() -> list[tuple[str, float, float]]:
    return [("α", a, BETA_AT) for a in ALPHAS] + [("β", ALPHA_AT, b) for b in BETAS]


def run(
    cfg: FloraConfig,
    scenario_type: str,
    *,
    seeds: int = 3,
    out_dir: Path | None = None,
    track: bool = True,
    progress: bool = True,
    scale_with_lr: bool = True,
) -> list[dict]:
    """Train every grid point × seed; returns the rows (also written to out_dir)."""
    from tqdm import tqdm

    from common.tracking import git_commit, mlflow_client

    out_dir = Path(out_dir or cfg.path("reports"))
    torch.set_num_threads(cfg.training.threads)
    dev = select_device(cfg.training.device)
    data = load_data(cfg, scenario_type, cfg.path("predicates"), cfg.path("negatives"), dev)
    mlflow = mlflow_client(cfg) if track else None
    rows = []
    points = grid()
    bar = tqdm(total=len(points) * seeds, desc=f"ablation {scenario_type}", disable=not progress)
    scale = cfg.training.lr / PAPER_LR if scale_with_lr else 1.0
    for which, alpha, beta in points:
        per_seed = []
        for seed in range(seeds):
            c = cfg.model_copy(
                update={
                    "training": cfg.training.model_copy(
                        update={
                            "alpha": alpha * scale,
                            "beta": beta * scale,
                            "seed": cfg.training.seed + seed,
                            "select": "val_loss",  # the paper's early stop: on val loss
                        }
                    )
                }
            )
            t0 = time.perf_counter()
            result = train(c, data, dev)
            best = result["history"][result["loss_epoch"]]
            rec = {
                "epochs_to_converge": result["loss_epoch"] + 1,
                "epochs": len(result["history"]),
                "trivial_fraction": best["trivial_fraction"],
                "val_score": best["val_score"],
                "auroc": best["auroc"],
                "fidelity": best["fidelity"],
                "seconds": time.perf_counter() - t0,
            }
            per_seed.append(rec)
            if mlflow:
                with mlflow.start_run(
                    run_name=f"ablation-{scenario_type}-a{alpha:g}-b{beta:g}-s{seed}",
                    tags={
                        "stage": "ablation",
                        "scenario_type": scenario_type,
                        "git_commit": git_commit(cfg.root),
                    },
                ):
                    mlflow.log_params(
                        {
                            "alpha": c.training.alpha,
                            "beta": c.training.beta,
                            "paper_alpha": alpha,
                            "paper_beta": beta,
                            "seed": c.training.seed,
                            "varied": which,
                        }
                    )
                    mlflow.log_metrics({k: float(v) for k, v in rec.items()})
            bar.update(1)
        agg = {
            k: (float(np.mean([r[k] for r in per_seed])), float(np.std([r[k] for r in per_seed])))
            for k in per_seed[0]
        }
        rows.append(
            {
                "varied": which,
                "alpha": alpha,
                "beta": beta,
                "alpha_used": alpha * scale,
                "beta_used": beta * scale,
                "seeds": seeds,
                "mean": {k: v[0] for k, v in agg.items()},
                "std": {k: v[1] for k, v in agg.items()},
                "runs": per_seed,
            }
        )
    bar.close()
    out_dir.mkdir(parents=True, exist_ok=True)
    write_json(out_dir / f"ablation_{scenario_type}.json", rows)
    write_text(out_dir / f"ablation_{scenario_type}.md", markdown(rows, scenario_type, cfg) + "\n")
    return rows


def markdown(rows: list[dict], scenario_type: str, cfg: FloraConfig) -> str:
    t = cfg.training
    lines = [
        f"# Regularisation ablation — {scenario_type}",
        "",
        f"lr {t.lr:g}, h {t.hardness:g}, {t.members} members, aggregation {t.aggregation}, "
        f"{'all' if t.max_train_windows is None else f'≤ {t.max_train_windows}'} train "
        f"windows, ≤ {t.max_epochs} epochs (patience {t.patience}), pairs {t.pairs}, "
        f"aggregation ops {t.aggregate_ops}, gates {t.gates}; "
        "mean ± std over seeds. Trivial = the member's crisp formula held on every random "
        "predicate input (≈ ⊤). All figures at the best-val-loss epoch (the paper's protocol). "
        "α, β: the paper's values (for its lr 1e−4); used: what this run stepped with. "
        "Paper: its Table IV (following, 10 runs, lr 1e−4) at the same α, β.",
        "",
        "| varied | α | β | α used | β used | epochs to converge | paper | trivial fraction "
        "| paper | val score | AUROC | fidelity |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        m, s = r["mean"], r["std"]
        value = r["alpha"] if r["varied"] == "α" else r["beta"]
        conv, triv = PAPER_TABLE_IV.get(r["varied"], {}).get(value, ("–", "–"))
        lines.append(
            f"| {r['varied']} | {r['alpha']:g} | {r['beta']:g} | "
            f"{r.get('alpha_used', r['alpha']):g} | {r.get('beta_used', r['beta']):g} | "
            f"{m['epochs_to_converge']:.1f} ± {s['epochs_to_converge']:.1f} | {conv} | "
            f"{m['trivial_fraction']:.2f} ± {s['trivial_fraction']:.2f} | {triv} | "
            f"{m['val_score']:.3f} | {m['auroc']:.3f} | {m['fidelity']:.3f} |"
        )
    return "\n".join(lines)
