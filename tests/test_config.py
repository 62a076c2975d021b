"""params.yaml overrides are validated with a message that names the file and the field."""

from __future__ import annotations

from pathlib import Path

import pytest

from common.config import ConfigError, TrainingConfig, load_config

PARAMS = Path(__file__).resolve().parents[1] / "params.yaml"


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


def test_crisp_off_defaults_to_designs_sign_reading_and_params_sets_it() -> None:
    # without params: sign(w) everywhere (docs/method.md §5)
    assert TrainingConfig().crisp_off == 0.0
    assert load_config(PARAMS, ["training.crisp_off=0"]).training.crisp_off == 0.0
    assert load_config(PARAMS).training.crisp_off == 0.2


def test_crisp_and_defaults_to_designs_argmax_reading() -> None:
    assert TrainingConfig().crisp_and == 0.5  # without params: the argmax of each gate
    assert TrainingConfig().min_epoch_windows == 0  # one pass an epoch
