"""params.yaml overrides are validated with a message that names the file and the field."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml
from pydantic import BaseModel

from common.config import ConfigError, FloraConfig, load_config

PARAMS = Path(__file__).resolve().parents[2] / "params.yaml"


@pytest.mark.parametrize(
    ("override", "message"),
    [
        ("training.crisp_off=1.5", r"training\.crisp_off\n\s+Input should be less than 1"),
        ("training.crisp_off=-0.1", r"training\.crisp_off\n\s+Input should be greater than or"),
        ("training.threads=0", r"training\.threads\n\s+Input should be greater than or equal to 1"),
        ("training.crisp_and=1", r"training\.crisp_and\n\s+Input should be less than 1"),
        ("training.crisp_and=0", r"training\.crisp_and\n\s+Input should be greater than 0"),
        ("training.min_epoch_windows=-1", r"training\.min_epoch_windows\n\s+Input should be"),
    ],
)
def test_an_out_of_range_override_names_the_file_and_the_field(override, message) -> None:
    with pytest.raises(ConfigError, match=rf"params\.yaml: 1 validation error(.|\n)*{message}"):
        load_config(PARAMS, [override])


def _fields(model: type[BaseModel], prefix: str = ""):
    for name, field in model.model_fields.items():
        yield f"{prefix}{name}", field
        sub = field.annotation
        if isinstance(sub, type) and issubclass(sub, BaseModel):
            yield from _fields(sub, f"{prefix}{name}.")


def test_params_yaml_is_the_single_source_of_values() -> None:
    """The typed config declares types, ranges and meanings but no values: every key is
    required (so no second set of defaults can drift from params.yaml) and described."""
    fields = [(k, f) for k, f in _fields(FloraConfig) if k != "root"]
    assert len(fields) > 80
    assert [k for k, f in fields if not f.is_required()] == []
    assert [k for k, f in fields
            if not f.description and not (isinstance(f.annotation, type)
                                          and issubclass(f.annotation, BaseModel))] == []
    cfg = load_config(PARAMS)  # params.yaml gives every one of them
    assert cfg.training.crisp_off == 0.2 and cfg.training.crisp_and == 0.6


def test_a_key_missing_from_params_is_an_error_naming_it(tmp_path: Path) -> None:
    data = yaml.safe_load(PARAMS.read_text())
    del data["training"]["lr"]
    params = tmp_path / "params.yaml"
    params.write_text(yaml.safe_dump(data))
    with pytest.raises(ConfigError, match=r"params\.yaml: 1 validation error(.|\n)*training\.lr\n"
                                          r"\s+Field required"):
        load_config(params)


def test_a_missing_params_file_is_an_error(tmp_path: Path, monkeypatch) -> None:
    monkeypatch.chdir(tmp_path)
    monkeypatch.delenv("FLORA_PARAMS", raising=False)
    with pytest.raises(ConfigError, match=r"params\.yaml: params file not found"):
        load_config()


def test_a_profile_layers_on_params_yaml(tmp_path: Path) -> None:
    """A later params file overrides the keys it sets, section by section; a mapping value
    such as etl.split replaces the base's whole; relative paths stay relative to the first
    file's directory."""
    profile = tmp_path / "profile.yaml"
    profile.write_text(yaml.safe_dump({
        "etl": {"split": {"test": 1.0}, "stride": 8},
        "evaluation": {"proposals": {"horizon_s": 3.0}},
        "paths": {"logs": "data/profile/logs"},
    }))
    base, cfg = load_config(PARAMS), load_config([PARAMS, profile])
    assert cfg.etl.split == {"test": 1.0} and cfg.etl.stride == 8 and cfg.etl.hz == base.etl.hz
    assert cfg.evaluation.proposals.horizon_s == 3.0
    assert cfg.evaluation.proposals.speed_fractions == base.evaluation.proposals.speed_fractions
    assert cfg.path("logs") == PARAMS.parent / "data/profile/logs"
    assert cfg.path("models") == base.path("models")
    profile.write_text(yaml.safe_dump({"training": {"lr": "fast"}}))
    with pytest.raises(ConfigError, match=r"profile\.yaml: 1 validation error(.|\n)*training\.lr"):
        load_config([PARAMS, profile])
