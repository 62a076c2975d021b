"""One typed configuration object, loaded from ``params.yaml`` with CLI overrides.

Every stage reads its parameters from here (STYLE: a config value lives only in params.yaml).
Relative paths in params.yaml are resolved against the directory that holds params.yaml, so a
stage behaves the same whatever the working directory (and under ``dvc exp run --temp``).
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any, Literal

import yaml
from pydantic import BaseModel, ConfigDict, Field, ValidationError


class ConfigError(ValueError):
    """params.yaml (or an override) is missing, malformed, or has a value of the wrong type."""


class _Section(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class PathsConfig(_Section):
    """Where each stage reads and writes. Relative to params.yaml's directory."""

    synth: Path = Path("data/synth")
    logs: Path = Path("data/synth/logs")
    maps: Path = Path("data/synth/maps")
    predicates: Path = Path("data/predicates")
    negatives: Path = Path("data/negatives")
    models: Path = Path("models")
    metrics: Path = Path("metrics")
    reports: Path = Path("reports")
    mlflow_db: Path = Path("mlflow.db")


class SynthConfig(_Section):
    """The synthetic nuPlan-format data set (`flora synth`)."""

    logs: int = Field(12, ge=1, description="number of logs to write")
    seed: int = 0
    duration_s: float = Field(120.0, gt=10.0, description="length of each log")
    locations: list[str] = ["us-nv-las-vegas-strip", "us-pa-pittsburgh-hazelwood"]
    scale: float = Field(1.0, gt=0.0, description="multiplies the number of logs (benchmarks)")
    workers: int = Field(2, ge=1)


class EtlConfig(_Section):
    """Scenario windows and predicate tensors (`flora etl`)."""

    window_steps: int = Field(80, ge=2, description="steps per window (4 s at 20 Hz)")
    hz: float = Field(20.0, gt=0)
    stride: int = Field(
        4, ge=1, description="every stride-th frame of a tagged run starts a window"
    )
    split: dict[str, float] = {"train": 0.7, "val": 0.15, "test": 0.15}
    seed: int = 0
    workers: int = Field(2, ge=1)


class ScenarioRule(_Section):
    type: str
    contains: list[str]


class ScenariosConfig(_Section):
    """nuPlan scenario tags → the 9 scenario types (versioned table, DESIGN §3)."""

    mapping_version: int = 1
    types: list[str] = [
        "change_lane",
        "following",
        "near_static",
        "near_vru",
        "turn",
        "stopping",
        "starting",
        "stationary",
        "traversing",
    ]
    rules: list[ScenarioRule] = []
    explicit: dict[str, list[str]] = {}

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
    """Which condition predicates each scenario type's model uses (all 20 actions always are).

    Names are checked against the catalogue by `features.predicates.predicate_names`.
    """

    conditions: dict[str, list[str]] = {}
    all_types: Literal["all"] | list[str] = "all"


class TrainingConfig(_Section):
    """Scoring Logic Network ensembles, Algorithm 1 (DESIGN §5)."""

    members: int = Field(10, ge=1)
    temporal_layers: int = Field(2, ge=1)
    hardness: float = Field(10.0, gt=0, le=40.0, description="h of the soft min/max")
    aggregation: Literal["tree", "chain"] = "tree"
    lr: float = Field(1e-4, gt=0)
    batch_size: int = Field(32, ge=1)
    alpha: float = Field(1e-5, ge=0, description="θ tightening step")
    beta: float = Field(1e-3, ge=0, description="∧-weight step of the aggregation layers")
    w_max: float = Field(2.0, description="cap of the ∧ gate logit")
    max_epochs: int = Field(12, ge=1)
    patience: int = Field(
        10, ge=1, description="early stop: epochs without a better selected epoch (`select`)"
    )
    select: Literal["val_auroc", "val_loss"] = Field(
        "val_auroc",
        description="which epoch's model is kept: best val AUROC (ties: best val score) or best "
        "val loss",
    )
    min_epoch_windows: int = Field(
        0,
        ge=0,
        description="an epoch draws at least this many training windows (whole shuffled passes; "
        "0: one pass), so small types get as many steps as the others",
    )
    max_train_windows: int | None = Field(500, ge=1, description="per type (None = all)")
    max_eval_windows: int | None = Field(
        250, ge=1, description="val windows (and 2× negatives) scored each epoch (None = all)"
    )
    theta_jitter: float = Field(0.05, ge=0, description="per-member θ init spread (× range)")
    sign_init: Literal["data", "random"] = Field(
        "random",
        description="negation-gate signs at the start: each literal true on the training "
        "demonstrations on average (data), or random",
    )
    crisp_off: float = Field(
        0.0,
        ge=0,
        lt=1,
        description="crisp reading of a negation gate with |tanh(w)| below this: switched off, "
        "its ∨ pair a tautology (0: DESIGN's sign(w) everywhere)",
    )
    crisp_and: float = Field(
        0.5,
        gt=0,
        lt=1,
        description="crisp reading of a pair's ∧/∨ gate: ∧ where its ∧ weight is at least this, "
        "else ∨ (0.5: DESIGN's argmax)",
    )
    seed: int = 0
    device: Literal["auto", "cpu", "cuda"] = "auto"
    threads: int = Field(1, ge=1)
    experiment: str = "flora"


class CriticConfig(_Section):
    """The neural-critic baseline (NC, DESIGN §7): a small network trained on the same windows
    with perturbed plans as negatives. A re-creation, not the paper's model."""

    hidden: int = Field(64, ge=4, description="width of the per-step encoder and the head")
    lr: float = Field(1e-3, gt=0)
    batch_size: int = Field(64, ge=1)
    max_epochs: int = Field(30, ge=1)
    patience: int = Field(5, ge=1, description="early stop: epochs without a better val loss")
    max_train_windows: int | None = Field(2000, ge=1, description="positives per type (None = all)")
    seed: int = 0
    threads: int = Field(1, ge=1)


class ProposalsConfig(_Section):
    """Candidate trajectories (DESIGN §7)."""

    speed_fractions: list[float] = [0.2, 0.4, 0.6, 0.8, 1.0]  # × speed limit (PDM-style)
    lateral_offsets_m: list[float] = [-1.0, 0.0, 1.0]
    horizon_s: float = Field(4.0, gt=0)
    # acceleration-time sampler (proposer ablation): constant a_lon for a duration, then hold
    at_accels_mps2: list[float] = [-4.0, -2.0, -1.0, 0.0, 1.0]
    at_durations_s: list[float] = [1.0, 2.0, 4.0]


class EvaluationConfig(_Section):
    """Closed-loop evaluation on the held-out test logs (DESIGN §7)."""

    proposals: ProposalsConfig = ProposalsConfig()
    num_proposals: int = Field(15, ge=3, le=30, description="PDM-style proposals per re-plan")
    proposer: Literal["pdm", "at"] = "pdm"
    scenario_s: float = Field(15.0, gt=0, description="closed-loop length of one scenario")
    replan_hz: float = Field(10.0, gt=0, description="20, 10 or 5 Hz")
    split: Literal["test", "val", "train"] = "test"  # held-out logs; never tune on test
    scenarios_per_type: int = Field(3, ge=1, description="test scenarios per type (seeded pick)")
    scorers: list[Literal["sln", "crisp", "er", "nc"]] = ["sln", "crisp", "er", "nc"]
    modes: list[Literal["non_reactive", "reactive"]] = ["non_reactive", "reactive"]
    # ablations run the SLN scorer, non-reactive, on this many scenarios per type
    ablation_scenarios_per_type: int = Field(1, ge=0)
    ablation_num_proposals: list[int] = [3, 5, 10, 15, 20, 30]
    ablation_replan_hz: list[float] = [20.0, 10.0, 5.0]
    ablation_proposers: list[Literal["pdm", "at"]] = ["pdm", "at"]
    seed: int = 0
    workers: int = Field(2, ge=1, description="spawn-based worker processes (one per scenario)")


class FloraConfig(_Section):
    """The whole pipeline's configuration (params.yaml)."""

    paths: PathsConfig = PathsConfig()
    synth: SynthConfig = SynthConfig()
    scenarios: ScenariosConfig = ScenariosConfig()
    etl: EtlConfig = EtlConfig()
    training: TrainingConfig = TrainingConfig()
    predicates: PredicatesConfig = PredicatesConfig()
    critic: CriticConfig = CriticConfig()
    evaluation: EvaluationConfig = EvaluationConfig()
    root: Path = Field(Path("."), exclude=True, description="directory of params.yaml")

    def path(self, name: str) -> Path:
        """Absolute path of ``paths.<name>``."""
        p = getattr(self.paths, name)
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


def load_config(
    params: Path | str | None = None, overrides: list[str] | dict[str, Any] | None = None
) -> FloraConfig:
    """Load params.yaml (default: $FLORA_PARAMS or ./params.yaml) and apply dotted overrides."""
    path = Path(params or os.environ.get("FLORA_PARAMS", "params.yaml")).resolve()
    if path.exists():
        try:
            data = yaml.safe_load(path.read_text()) or {}
        except yaml.YAMLError as exc:
            raise ConfigError(f"{path}: not valid YAML: {exc}") from exc
        if not isinstance(data, dict):
            raise ConfigError(f"{path}: expected a mapping at the top level")
    elif params is not None:
        raise ConfigError(f"{path}: params file not found")
    else:
        data = {}
    items = (
        overrides.items() if isinstance(overrides, dict) else map(parse_override, overrides or [])
    )
    for key, value in items:
        _set_dotted(data, key, value)
    try:
        return FloraConfig(**data, root=path.parent)
    except ValidationError as exc:
        raise ConfigError(f"{path}: {exc}") from exc
