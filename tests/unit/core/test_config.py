"""The layered TOML configuration: default, file, --set; every error names the key and file."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import pytest

from viewatlas.core.config import build_options, load_config, parse_override
from viewatlas.core.errors import ConfigError


def test_default_config_has_the_paper_limits_and_one_seed() -> None:
    config = load_config()
    assert config.seed == 1
    assert config.get("robot.max_turn_deg") == 4.0
    assert config.get("robot.max_move_fraction") == 0.03
    assert config.selected("sensor") == ["range1d"]
    assert config.selected("observers") == ["images"]


def test_file_overrides_only_the_keys_it_names(tmp_path: Path) -> None:
    path = tmp_path / "mine.toml"
    path.write_text("seed = 7\n[compass]\nnoise_deg = 0.5\n")
    config = load_config(path)
    assert config.seed == 7
    assert config.get("compass.noise_deg") == 0.5
    assert config.get("compass.enabled") is True
    assert config.source("compass.noise_deg") == str(path)
    assert config.source("robot.max_turn_deg") == "the embedded default config"


def test_set_overrides_win_over_the_file_and_parse_toml_values(tmp_path: Path) -> None:
    path = tmp_path / "mine.toml"
    path.write_text("seed = 7\n")
    config = load_config(
        path, ["seed=9", "sensor.beams=360", "sensor.use=other-name", "compass.enabled=false"]
    )
    assert config.seed == 9
    assert config.get("sensor.beams") == 360
    assert config.selected("sensor") == ["other-name"]
    assert config.get("compass.enabled") is False
    assert config.plugin_table("sensor", "other-name") == {"beams": 360}


def test_unknown_key_in_a_file_names_the_key_and_the_file(tmp_path: Path) -> None:
    path = tmp_path / "bad.toml"
    path.write_text("[robot]\nmax_turn = 3.0\n")
    with pytest.raises(ConfigError, match=r"unknown config key 'robot.max_turn' in .*bad.toml"):
        load_config(path)


def test_unknown_key_given_with_set_says_so() -> None:
    with pytest.raises(ConfigError, match=r"unknown config key 'robots.speed' given with --set"):
        load_config(None, ["robots.speed=3"])


def test_wrong_type_is_rejected_with_the_expected_type(tmp_path: Path) -> None:
    path = tmp_path / "bad.toml"
    path.write_text('seed = "one"\n')
    with pytest.raises(ConfigError, match=r"'seed' in .*bad.toml must be an integer"):
        load_config(path)


def test_malformed_file_and_missing_file_are_one_sentence(tmp_path: Path) -> None:
    path = tmp_path / "broken.toml"
    path.write_text("seed = = 3\n")
    with pytest.raises(ConfigError, match=r"broken.toml is not valid TOML"):
        load_config(path)
    with pytest.raises(ConfigError, match=r"does not exist"):
        load_config(tmp_path / "nope.toml")


def test_override_without_equals_sign_is_rejected() -> None:
    with pytest.raises(ConfigError, match="KEY=VALUE"):
        parse_override("sensor.beams")


def test_driver_name_is_checked() -> None:
    with pytest.raises(ConfigError, match=r"driver\.use"):
        load_config(None, ["driver.use=teleport"])


def test_round_trip_through_toml(tmp_path: Path) -> None:
    config = load_config(None, ["seed=5", "sensor.beams=90"])
    path = tmp_path / "resolved.toml"
    path.write_text(config.to_toml())
    again = load_config(path)
    assert again.data == config.data


@dataclass(frozen=True)
class _Options:
    beams: int = 181
    fov_deg: float = 180.0
    depth: str = "linear"
    pair: tuple[float, float] = (1.0, 2.0)


def test_plugin_options_are_checked_against_the_dataclass() -> None:
    options = build_options(_Options, {"beams": 90, "fov_deg": 120, "pair": [3, 4]}, "sensor 'x'")
    assert options == _Options(beams=90, fov_deg=120.0, pair=(3, 4))
    with pytest.raises(ConfigError, match=r"unknown option 'beam' for sensor 'x'; its options"):
        build_options(_Options, {"beam": 90}, "sensor 'x'")
    with pytest.raises(ConfigError, match=r"'beams' .* must be an integer"):
        build_options(_Options, {"beams": 9.5}, "sensor 'x'")


def test_the_learners_defaults_are_the_embedded_configs() -> None:
    from viewatlas.learning.learner import LearnerOptions

    assert LearnerOptions(**load_config().data["learner"]) == LearnerOptions()


@pytest.mark.parametrize(
    ("override", "message"),
    [
        (
            "driver.use=x",
            "'driver.use' given with --set must be one of loop, coverage, random, script, not 'x'",
        ),
        ("robot.max_turn_deg=0", "'robot.max_turn_deg' given with --set must be > 0, not 0.0"),
        ("compass.noise_deg=-1", "'compass.noise_deg' given with --set must be >= 0, not -1.0"),
        ("driver.laps=-2", "'driver.laps' given with --set must be an integer >= 0, not -2"),
        (
            'loop_filters.use=["a", "a"]',
            "'loop_filters.use' given with --set must be a list of names",
        ),
    ],
)
def test_a_framework_value_breaking_its_rule_names_the_key_and_where(
    override: str, message: str
) -> None:
    with pytest.raises(ConfigError) as caught:
        load_config(None, [override])
    assert str(caught.value).startswith(f"config key {message}")
    assert caught.value.exit_status == 2


def test_a_broken_framework_value_in_a_file_names_the_file(tmp_path: Path) -> None:
    path = tmp_path / "bad.toml"
    path.write_text("[robot]\nmax_move_fraction = -0.5\n")
    with pytest.raises(ConfigError, match=r"'robot.max_move_fraction' in .*bad.toml must be > 0"):
        load_config(path)


def test_the_drivers_the_cli_offers_are_those_the_config_accepts() -> None:
    from viewatlas.cli import DRIVER_CHOICES
    from viewatlas.core.config import DRIVERS

    assert DRIVER_CHOICES == DRIVERS
