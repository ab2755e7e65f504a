"""Configuration: TOML, overrides, named errors, the example, device checks."""

from __future__ import annotations

import tomllib
from pathlib import Path

import pytest

from controller.config import (
    EXAMPLE_TOML,
    check_against_device,
    load_config,
    validate_config,
)
from controller.errors import ConfigError
from drivers.interface import AxisInfo, DeviceInfo


def test_example_validates_and_is_commented(tmp_path):
    path = tmp_path / "example.toml"
    path.write_text(EXAMPLE_TOML)
    config = load_config(path)
    assert config.gng.lam == 3
    assert config.gng.a_max == 20
    assert config.roi.strategy == "refine_edges"
    assert EXAMPLE_TOML.count("#") > 20


def test_overrides_beat_the_file(tmp_path):
    path = tmp_path / "s.toml"
    path.write_text("[coarse]\nstep_deg = 2.0\n[fine]\nstep_deg = 0.5\n")
    config = load_config(path, {"coarse.step_deg": 1.5, "fine.step_deg": None, "seed": 7})
    assert config.coarse.step_deg == 1.5
    assert config.fine.step_deg == 0.5
    assert config.seed == 7


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("[coarse]\nstepdeg = 1\n", "unknown key 'coarse.stepdeg'"),
        ("colour = 'red'\n", "unknown key 'colour'"),
        ("[fine]\nstep_deg = 1.0\n", r"fine.step_deg \(1\) must be smaller than coarse.step_deg"),
        ("[coarse]\npan_deg = [10, -10]\n", "coarse.pan_deg: min 10.0 is above max"),
        ("[coarse]\ntilt_deg = [-95, 0]\n", r"coarse.tilt_deg: must lie within \[-90, 90\]"),
        ("[roi]\nstrategy = 'magic'\n", "unknown ROI strategy 'magic'"),
        ("[gng]\nd = 1.5\n", "gng.d"),
        ("[budget]\npoints = 10\n", r"budget.points \(10\) is below the coarse scan"),
        ("levels = 0\n", "levels"),
        ("[coarse]\nstep_deg = -1\n", "coarse.step_deg"),
        (
            "[coarse]\nsecond_pass = 'everywhere'\n",
            "coarse.second_pass: Input should be 'cues' or 'returns'",
        ),
    ],
)
def test_bad_configs_name_the_problem(tmp_path, text, message):
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(ConfigError, match=message):
        load_config(path)


def test_malformed_and_missing_files(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("[coarse\n")
    with pytest.raises(ConfigError, match="not valid TOML"):
        load_config(bad)
    with pytest.raises(ConfigError, match="config file not found"):
        load_config(tmp_path / "nope.toml")


def _device(pan=(-30.0, 30.0), tilt=(-20.0, 20.0), res=0.01):
    return DeviceInfo("TestHead", "1", "1.0", "1", AxisInfo(*pan, res), AxisInfo(*tilt, res))


def test_window_checked_against_device_limits():
    config = validate_config({"coarse": {"pan_deg": [-40, 10]}})
    with pytest.raises(ConfigError, match=r"coarse.pan_deg \[-40, 10\] is outside"):
        check_against_device(config, _device())
    check_against_device(validate_config({}), _device())


def test_finest_step_against_resolution():
    config = validate_config({"levels": 3, "fine": {"step_deg": 0.04}})
    with pytest.raises(ConfigError, match="below the pan resolution"):
        check_against_device(config, _device(res=0.02))


def test_round_trip_through_json():
    config = validate_config(tomllib.loads(EXAMPLE_TOML))
    again = validate_config(config.model_dump(mode="json"))
    assert again == config


@pytest.mark.parametrize(
    ("toml", "message"),
    [
        ("[coarse]\nstep_deg = true\n", "coarse.step_deg must be a number, not true"),
        (
            '[coarse]\nstep_deg = "1.0"\n',
            'coarse.step_deg must be a number, not "1.0"; write it without quotes',
        ),
        ("levels = 2.0\n", "levels must be an integer, not 2.0"),
        ('[coarse]\npan_deg = ["-5", 5]\n', 'coarse.pan_deg must be a number, not "-5"'),
        ('[driver]\nallow_import_path = "yes"\n', "driver.allow_import_path must be true or false"),
        ("[driver]\nname = 3\n", "driver.name must be a quoted string, not 3"),
        (
            "[driver]\noptions = { baudrate = nan }\n",
            "driver.options.baudrate must be a string, an integer, a finite number",
        ),
        (
            '[roi]\noptions = { row_bands = "false" }\n',
            "ROI strategy 'refine_edges': bad options: row_bands must be true or false, "
            "not 'false'",
        ),
        (
            "[roi]\noptions = { max_scale = 2.5 }\n",
            "bad options: max_scale must be a whole number, not 2.5",
        ),
    ],
)
def test_values_of_the_wrong_type_are_refused_not_coerced(
    tmp_path: Path, toml: str, message: str
) -> None:
    path = tmp_path / "typed.toml"
    path.write_text(toml)
    with pytest.raises(ConfigError) as caught:
        load_config(path)
    assert message in str(caught.value)


def test_an_integer_is_still_a_number_and_a_list_still_a_window(tmp_path: Path) -> None:
    path = tmp_path / "ints.toml"
    path.write_text("[coarse]\nstep_deg = 2\npan_deg = [-10, 10]\n")
    config = load_config(path)
    assert config.coarse.step_deg == 2.0
    assert config.coarse.pan_deg == (-10.0, 10.0)


@pytest.mark.parametrize(
    ("data", "margin"),
    [
        ({}, 0.5),  # the default coarse step: the margin of earlier releases, unchanged
        ({"coarse": {"step_deg": 0.514}, "fine": {"step_deg": 0.1}}, 0.257),
        ({"coarse": {"step_deg": 2}}, 1.0),
        ({"coarse": {"step_deg": 0.514}, "fine": {"step_deg": 0.1}, "roi": {"margin_deg": 0}}, 0),
    ],
)
def test_margin_defaults_to_half_the_coarse_step(data: dict, margin: float) -> None:
    assert validate_config(data).roi.margin_deg == pytest.approx(margin)


def test_the_example_states_the_margin_default() -> None:
    roi = tomllib.loads(EXAMPLE_TOML)["roi"]
    assert "margin_deg" not in roi  # left to the default, which its comment names
    assert "default half of\n#                            # coarse.step_deg" in EXAMPLE_TOML
