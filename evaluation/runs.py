"""What one evaluation runs: the simulator's configuration from params.yaml and the ablation
variants (name → overrides of it); shared by the stage that runs them and the tables that
summarise them."""

from __future__ import annotations

from common.config import FloraConfig

DEFAULT_VARIANT = "default"


def variants(cfg: FloraConfig) -> dict[str, dict]:
    """The ablation variants: name → SimConfig overrides (the default one included)."""
    e = cfg.evaluation
    out: dict[str, dict] = {}
    for n in e.ablation_num_proposals:
        out[f"num_proposals={n}"] = {"num_proposals": n}
    for hz in e.ablation_replan_hz:
        out[f"replan_hz={hz:g}"] = {"replan_hz": hz}
    for p in e.ablation_proposers:
        out[f"proposer={p}"] = {"proposer": p}
    for rule in e.ablation_tie_breaks:
        out[f"tie_break={rule}"] = {"tie_break": rule}
    return out


def sim_config(cfg: FloraConfig, overrides: dict | None = None):
    from evaluation.planning.simulator import SimConfig

    e = cfg.evaluation
    o = {"num_proposals": e.num_proposals, "replan_hz": e.replan_hz, "proposer": e.proposer,
         "tie_break": e.tie_break, **(overrides or {})}
    every = max(1, int(round(cfg.etl.hz / o["replan_hz"])))
    return SimConfig(
        steps=int(round(e.scenario_s * cfg.etl.hz)),
        horizon=cfg.etl.window_steps,
        replan_every=every,
        proposer=o["proposer"],
        num_proposals=o["num_proposals"],
        speed_fractions=tuple(e.proposals.speed_fractions),
        lateral_offsets_m=tuple(e.proposals.lateral_offsets_m),
        at_accels_mps2=tuple(e.proposals.at_accels_mps2),
        at_durations_s=tuple(e.proposals.at_durations_s),
        tie_break=o["tie_break"],
        tie_tol=e.tie_tol,
        seed=e.seed,
    )
