"""One typed configuration object, loaded from ``params.yaml`` with CLI overrides.

Every stage reads its parameters from here. A value lives only in params.yaml: the classes
below declare each key's type, range and meaning and give no defaults, so a missing key is an
error that names it, never a silent second value. Relative paths in params.yaml are resolved
against the directory that holds params.yaml, so a stage behaves the same whatever the working
directory (and under ``dvc exp run --temp``).
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any, Literal

import yaml
from pydantic import BaseModel, ConfigDict, Field, ValidationError


class ConfigError(ValueError):
    """params.yaml (or an override) is missing, malformed, or has a value of the wrong type."""


class _Section(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


def _f(description: str, **constraints: Any) -> Any:
    """A required field: its value comes from params.yaml, never from a default here."""
    return Field(..., description=description, **constraints)


class PathsConfig(_Section):
    """Where each stage reads and writes. Relative to params.yaml's directory."""

    synth: Path = _f("`flora synth` output: logs/, maps/, synth_manifest.json")
    logs: Path = _f("nuPlan log databases (*.db) the ETL reads")
    maps: Path = _f("nuPlan maps root (nuplan-maps-v1.0.json + <location>/<version>/map.gpkg)")
    predicates: Path = _f("Parquet predicate tensors + manifest.json (`flora etl`)")
    negatives: Path = _f("perturbed windows (`flora negatives`)")
    models: Path = _f("per scenario type: ensemble.pt, scorer.onnx, rules.json, critic.onnx …")
    metrics: Path = _f("DVC metrics files (train/, export/, critic/, eval.json)")
    reports: Path = _f("the evaluation's per-scenario records and the HTML/Markdown report")
    mlflow_db: Path = _f("MLflow's sqlite backend (made absolute at run time)")
    real: Path = _f("`flora import` output: logs/, maps/, import_<source>.json (real driving)")


class SynthConfig(_Section):
    """The synthetic nuPlan-format data set (`flora synth`)."""

    logs: int = _f("number of logs to write (× scale)", ge=1)
    first_log: int = _f("number of the first log: another range gives held-out logs in the "
                        "same towns", ge=0)
    seed: int = _f("seed of the towns, their traffic and the log tokens")
    duration_s: float = _f("recorded seconds per log (20 Hz)", gt=10.0)
    locations: list[str] = _f("towns (nuPlan map names) the logs cycle through", min_length=1)
    scale: float = _f("multiplies the number of logs (benchmark-sized data)", gt=0.0)
    workers: int = _f("spawn-based worker processes", ge=1)


class EtlConfig(_Section):
    """Scenario windows and predicate tensors (`flora etl`, `flora negatives`)."""

    window_steps: int = _f("steps per window (80: 4 s at 20 Hz)", ge=2)
    hz: float = _f("frame rate of the logs and windows", gt=0)
    stride: int = _f("every stride-th frame of a tagged run starts a window", ge=1)
    split: dict[str, float] = _f("fractions of logs (never windows) per split: train, val, test")
    seed: int = _f("seed of the split by log")
    workers: int = _f("spawn-based worker processes", ge=1)


class ScenarioRule(_Section):
    type: str = _f("scenario type the rule maps to")
    contains: list[str] = _f("substrings of nuPlan tags that map to the type")


class ScenariosConfig(_Section):
    """nuPlan scenario tags → the 9 scenario types (versioned table, docs/method.md §1)."""

    mapping_version: int = _f("version of the tag table; bump it when the table changes")
    types: list[str] = _f("the scenario types, one model each", min_length=1)
    rules: list[ScenarioRule] = _f("ordered substring rules: the first match wins")
    explicit: dict[str, list[str]] = _f("tags no rule matches, listed per type")

    def type_of(self, tag: str) -> str | None:
        """Scenario type of a nuPlan tag, or None when the table does not map it."""
        for rule in self.rules:
            if any(sub in tag for sub in rule.contains):
                return rule.type
        for type_, tags in self.explicit.items():
            if tag in tags:
                return type_
        return None


class PredicatesConfig(_Section):
    """Which condition predicates each scenario type's model uses (all 21 actions always are).

    Names are checked against the catalogue by `features.predicates.predicate_names`.
    """

    conditions: dict[str, list[str]] = _f("per scenario type: its condition predicates")
    all_types: Literal["all"] | list[str] = _f("conditions of the all-types model ('all': all 63)")


class TrainingConfig(_Section):
    """Scoring Logic Network ensembles, Algorithm 1 (docs/method.md §3–§4)."""

    members: int = _f("ensemble members per scenario type", ge=1)
    temporal_layers: int = _f("stacked {G, F, identity} layers", ge=1)
    hardness: float = _f("h of the soft min/max", gt=0, le=40.0)
    aggregation: Literal["tree", "chain"] = _f("aggregation layer: balanced tree or left fold")
    lr: float = _f("Adam's learning rate", gt=0)
    batch_size: int = _f("windows per step", ge=1)
    alpha: float = _f("θ tightening step: θ ← θ − α·sign(∂J/∂θ)", ge=0)
    norms: list[str] = _f("action predicates whose literals stay positive (`fix_norm_signs_`)")
    beta: float = _f("∧-weight step of the aggregation layers: w∧ ← min(w∧ + β, w_max)", ge=0)
    w_max: float = _f("cap of the ∧ gate logit")
    beta_temporal: float = _f(
        "temporal-gate step toward the stricter operator (G / F) of each predicate's literals",
        ge=0)
    max_epochs: int = _f("epochs at most", ge=1)
    patience: int = _f("early stop: epochs without a better selected epoch (`select`)", ge=1)
    select: Literal["val_auroc", "val_loss", "accept_auroc"] = _f(
        "which epoch's model is kept: best val AUROC (ties: best val score), best val loss, "
        "or best AUROC among the epochs accepting ≥ select_accept of the val demonstrations"
    )
    select_accept: float = _f("accept_auroc: the share of val demonstrations to accept", gt=0,
                              le=1)
    stop: Literal["selected", "val_loss"] = _f(
        "early stop after `patience` epochs without a better selected epoch, or without a "
        "better val loss (the paper's)"
    )
    min_epoch_windows: int = _f(
        "an epoch draws at least this many training windows (whole shuffled passes; 0: one "
        "pass), so small types get as many steps as the others",
        ge=0,
    )
    max_train_windows: int | None = _f("training windows per type (None: all)", ge=1)
    pool_below_train: int = _f("a type with fewer training windows trains on all types' "
                               "windows (one model over all types; 0: never)", ge=0)
    pool_below_val: int = _f("… or with fewer validation windows (0: never)", ge=0)
    max_eval_windows: int | None = _f(
        "val windows (and 2× negatives) scored each epoch (None: all)", ge=1
    )
    theta_jitter: float = _f("per-member θ init spread (× the θ range)", ge=0)
    sign_init: Literal["data", "actions", "random"] = _f(
        "negation-gate signs at the start: each literal true on the training demonstrations on "
        "average (data), only the action literals so (actions), or random"
    )
    crisp_off: float = _f(
        "crisp reading of a negation gate with |tanh(w)| below this: switched off, its ∨ pair a "
        "tautology (0: sign(w) everywhere)",
        ge=0,
        lt=1,
    )
    crisp_and: float = _f(
        "crisp reading of a pair's ∧/∨ gate: ∧ where its ∧ weight is at least this, else ∨ "
        "(0.5: the argmax)",
        gt=0,
        lt=1,
    )
    pairs: Literal["all", "driving"] = _f(
        "propositional pairs: all C(P, 2), or driving (action–action and action–condition "
        "pairs, the latter fixed to ∨: every rule keeps an action)"
    )
    aggregate_ops: Literal["gated", "and"] = _f(
        "aggregation and ensemble gates: learned ∧/∨ (gated, with the β step) or fixed ∧ (and)"
    )
    gates: Literal["soft", "straight"] = _f(
        "temporal, negation and pair gates: softmax / tanh (soft), or the crisp selection "
        "forward with the soft gradient (straight: the soft network reads as its rules)"
    )
    min_support: float = _f(
        "after training, a rule whose condition holds on fewer than this share of the train "
        "windows is pruned (read as ⊤); 0: none (needs aggregate_ops: and)", ge=0, lt=1
    )
    min_confidence: float = _f(
        "a pair (rule) that holds on fewer than this share of the train windows is pruned (⊤), "
        "re-decided every epoch; 0: none (needs aggregate_ops: and)", ge=0, le=1
    )
    prune_windows: int = _f("train windows sampled for each pruning", ge=1)
    prune_every: int = _f("steps between prunings (within each epoch, from its first)", ge=1)
    calibrate: list[str] = _f(
        "norms whose θ are moved, after training, to the tightest value that keeps the soft "
        "ensemble's acceptance of the train windows within calibrate_tolerance ([]: none)")
    calibrate_tolerance: float = _f("share of train windows calibration may lose", ge=0, lt=1)
    calibrate_windows: int = _f("train windows sampled for calibration", ge=1)
    shared_theta: bool = _f("one θ per predicate shared by all members of a type (else one "
                            "θ set per member)")
    seed: int = _f("seed of the members' init and the shuffling")
    device: Literal["auto", "cpu", "cuda"] = _f("auto: CUDA when present, else the CPU")
    threads: int = _f("torch intra-op threads", ge=1)
    experiment: str = _f("MLflow experiment name")


class CriticConfig(_Section):
    """The neural-critic baseline (NC, docs/method.md §6): a small network trained on the same
    windows with perturbed plans as negatives. A re-creation, not the paper's model."""

    hidden: int = _f("width of the per-step encoder and the head", ge=4)
    lr: float = _f("Adam's learning rate", gt=0)
    batch_size: int = _f("windows per step", ge=1)
    max_epochs: int = _f("epochs at most", ge=1)
    patience: int = _f("early stop: epochs without a better val loss", ge=1)
    max_train_windows: int | None = _f("positives per type (None: all)", ge=1)
    seed: int = _f("seed of the init and the shuffling")
    threads: int = _f("torch intra-op threads", ge=1)


class ProposalsConfig(_Section):
    """Candidate trajectories (docs/method.md §6)."""

    speed_fractions: list[float] = _f("target speeds as fractions of the speed limit (PDM)")
    lateral_offsets_m: list[float] = _f("lateral offsets from the route's centre line")
    horizon_s: float = _f("length of a proposal", gt=0)
    at_accels_mps2: list[float] = _f("acceleration-time sampler: constant accelerations")
    at_durations_s: list[float] = _f("acceleration-time sampler: how long each is held")


class EvaluationConfig(_Section):
    """Closed-loop evaluation on the held-out test logs (docs/method.md §6)."""

    proposals: ProposalsConfig = _f("the proposers' grids")
    num_proposals: int = _f("PDM-style proposals per re-plan", ge=3, le=30)
    proposer: Literal["pdm", "at"] = _f("pdm: IDM along the route; at: acceleration-time")
    scenario_s: float = _f("closed-loop length of one scenario", gt=0)
    replan_hz: float = _f("re-planning rate (20, 10 or 5 Hz)", gt=0)
    split: Literal["test", "val", "train"] = _f("the logs evaluated (never tune on test)")
    scenarios_per_type: int = _f("scenarios per type (seeded pick)", ge=1)
    scorers: list[Literal["sln", "crisp", "er", "nc"]] = _f("scorers compared")
    modes: list[Literal["non_reactive", "reactive"]] = _f("CLS-NR (log replay), CLS-R (IDM)")
    ablation_scenarios_per_type: int = _f(
        "scenarios per type of the ablations (SLN, non-reactive)", ge=0
    )
    ablation_num_proposals: list[int] = _f("proposal counts of the #proposals ablation")
    ablation_replan_hz: list[float] = _f("re-planning rates of the re-planning ablation")
    ablation_proposers: list[Literal["pdm", "at"]] = _f("proposers of the proposer ablation")
    tie_break: Literal["random", "progress", "first"] = _f(
        "how the planner picks among candidates whose scores are within tie_tol of the best: "
        "random (seeded), progress (the most distance driven) or first (candidate order)"
    )
    tie_tol: float = _f("scores within this of the best are tied", ge=0)
    ablation_tie_breaks: list[Literal["random", "progress", "first"]] = _f(
        "tie-break rules of the tie-break ablation"
    )
    scenario_list: Path | None = _f(
        "a fixed, committed list of scenarios (JSON) to evaluate instead of a seeded pick of "
        "`scenarios_per_type` (relative to params.yaml's directory)"
    )
    ablation_scorers: list[Literal["sln", "crisp", "er", "nc"]] = _f(
        "scorers the ablations run (non-reactive)"
    )
    bootstrap_resamples: int = _f("bootstrap resamples of every interval", ge=100)
    interval_level: float = _f("coverage of the bootstrap intervals", gt=0.5, lt=1.0)
    seed: int = _f("seed of the scenario pick and the bootstrap")
    workers: int = _f("worker processes or Ray tasks in flight (one scenario each)", ge=1)


class RealConfig(_Section):
    """Recorded driving of other datasets as nuPlan logs (`flora import`, docs/architecture.md
    §9). Bandwidths are half-windows of the local cubic fit that puts tracks on 20 Hz."""

    sources: dict[str, Path] = _f("source (av2, nuscenes, commonroad) → its data folder, "
                                  "relative to params.yaml (never copied into the repository)")
    bandwidth_s: float = _f("half-window for tracks sampled at ~10 Hz", gt=0)
    dense_bandwidth_s: float = _f("half-window for tracks sampled over 50 Hz (AV2 ego poses)",
                                  gt=0)
    keyframe_hz: float = _f("keyframe rate of tracks drawn by straight lines between keyframes "
                            "(nuScenes agents)", gt=0)
    keyframe_bandwidth_s: float = _f("half-window for those keyframes", gt=0)
    max_gap_s: float = _f("a longer gap between valid samples splits a track", gt=0)
    min_track_s: float = _f("seconds of track a demonstration needs (ego or agent-centric)",
                            gt=0)
    agent_centric: bool = _f("also write a log per annotated car, that car as ego")
    ego_length_m: tuple[float, float] = _f("box lengths of the cars that may be an "
                                           "agent-centric ego (the ego box is a car's)")
    speed_ratio: tuple[float, float] = _f("derived / stored speed outside this range: the log "
                                          "is refused (a time-step error)")
    min_map_coverage: float = _f("share of the ego's positions that must lie on the map's "
                                 "drivable area", ge=0, le=1)


class ExecutorConfig(_Section):
    """Where the ETL's logs and the evaluation's scenarios run. The results do not depend on
    it (so no DVC stage lists it)."""

    backend: Literal["process", "ray"] = _f(
        "process: a local spawn-based pool; ray: Ray tasks (`pip install '.[ray]'`)"
    )
    ray_address: str | None = _f("an existing Ray cluster (None: a local ray.init())")


class FloraConfig(_Section):
    """The whole pipeline's configuration: every section of params.yaml, each value required."""

    paths: PathsConfig
    synth: SynthConfig
    scenarios: ScenariosConfig
    etl: EtlConfig
    training: TrainingConfig
    predicates: PredicatesConfig
    critic: CriticConfig
    evaluation: EvaluationConfig
    executor: ExecutorConfig
    real: RealConfig
    root: Path = Field(Path("."), exclude=True, description="directory of params.yaml")

    def path(self, name: str) -> Path:
        """Absolute path of ``paths.<name>``."""
        p = getattr(self.paths, name)
        return p if p.is_absolute() else (self.root / p).resolve()

    def resolve(self, p: Path | str) -> Path:
        """A path of params.yaml (other than ``paths.*``) made absolute against its directory."""
        p = Path(p)
        return p if p.is_absolute() else (self.root / p).resolve()


def _set_dotted(data: dict[str, Any], dotted: str, value: Any) -> None:
    keys = dotted.split(".")
    node = data
    for key in keys[:-1]:
        node = node.setdefault(key, {})
        if not isinstance(node, dict):
            raise ConfigError(f"override {dotted!r}: {key!r} is not a section")
    node[keys[-1]] = value


def parse_override(text: str) -> tuple[str, Any]:
    """``"training.alpha=1e-6"`` → ``("training.alpha", 1e-06)`` (value parsed as YAML)."""
    if "=" not in text:
        raise ConfigError(f"override {text!r}: expected KEY=VALUE, e.g. synth.logs=4")
    key, raw = text.split("=", 1)
    return key.strip(), yaml.safe_load(raw)


def _read_params(path: Path) -> dict[str, Any]:
    if not path.exists():
        raise ConfigError(
            f"{path}: params file not found (run from the repository root, pass --params, or "
            "set $FLORA_PARAMS)"
        )
    try:
        data = yaml.safe_load(path.read_text()) or {}
    except yaml.YAMLError as exc:
        raise ConfigError(f"{path}: not valid YAML: {exc}") from exc
    if not isinstance(data, dict):
        raise ConfigError(f"{path}: expected a mapping at the top level")
    return data


def _merge(base: dict[str, Any], over: dict[str, Any], model: type[BaseModel]) -> None:
    """``over`` into ``base``: a section (a typed sub-config) merges key by key; any other
    value, mappings such as ``etl.split`` included, replaces the base's."""
    for key, value in over.items():
        field = model.model_fields.get(key)
        sub = field.annotation if field else None
        if (isinstance(value, dict) and isinstance(base.get(key), dict)
                and isinstance(sub, type) and issubclass(sub, BaseModel)):
            _merge(base[key], value, sub)
        else:
            base[key] = value


def load_config(
    params: Path | str | Sequence[Path | str] | None = None,
    overrides: list[str] | dict[str, Any] | None = None,
) -> FloraConfig:
    """Load params.yaml (default: $FLORA_PARAMS or ./params.yaml) and apply dotted overrides.

    Several files layer in order: each later one (a profile such as
    ``profiles/decisive/params.yaml``) overrides the keys it sets, section by section; relative
    paths in any of them are relative to the first file's directory."""
    if params is None or isinstance(params, (str, Path)):
        params = [params or os.environ.get("FLORA_PARAMS", "params.yaml")]
    paths = [Path(p).resolve() for p in params]
    data = _read_params(paths[0])
    for path in paths[1:]:
        _merge(data, _read_params(path), FloraConfig)
    items = (
        overrides.items() if isinstance(overrides, dict) else map(parse_override, overrides or [])
    )
    for key, value in items:
        _set_dotted(data, key, value)
    try:
        return FloraConfig(**data, root=paths[0].parent)
    except ValidationError as exc:
        raise ConfigError(f"{' + '.join(map(str, paths))}: {exc}") from exc
