"""Options belong to the implementation they were given for, and move with it."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import pytest

from viewatlas.core.config import build_options, load_config
from viewatlas.core.errors import ConfigError


def test_selecting_another_heavy_change_test_leaves_the_anchor_options_behind() -> None:
    config = load_config(None, ["heavy_change.use=overlap"])
    assert config.selected("heavy_change") == ["overlap"]
    assert config.plugin_table("heavy_change", "overlap") == {}
    assert config.anchor_table() == {}  # the default's [heavy_change.anchor] is levenshtein's
    assert config.data["heavy_change"]["levenshtein"] == {"anchor": {"motion_commands": 3.0}}
    back = load_config(None, ["heavy_change.use=overlap", "heavy_change.use=levenshtein"])
    assert back.anchor_table() == {"motion_commands": 3.0}
    assert back.data["heavy_change"] == load_config().data["heavy_change"]


def test_options_given_beside_use_belong_to_the_implementation_it_selects(
    tmp_path: Path,
) -> None:
    # With --set, in either order: `use` comes first within the layer.
    for overrides in (
        ["heavy_change.threshold=0.3", "heavy_change.use=overlap"],
        ["heavy_change.use=overlap", "heavy_change.threshold=0.3"],
    ):
        config = load_config(None, overrides)
        assert config.plugin_table("heavy_change", "overlap") == {"threshold": 0.3}
    # A file's options go with the file's `use`; a later layer's switch keeps them aside.
    path = tmp_path / "mine.toml"
    path.write_text("[sensor]\nuse = 'range1d'\nbeams = 90\n")
    config = load_config(path, ["sensor.use=camera-cv"])
    assert config.plugin_table("sensor", "camera-cv") == {}
    assert config.plugin_table("sensor", "range1d") == {"beams": 90}
    assert config.source("sensor.range1d.beams") == str(path)


def test_options_can_be_kept_for_an_implementation_by_name(tmp_path: Path) -> None:
    path = tmp_path / "both.toml"
    path.write_text(
        "[heavy_change.overlap]\nthreshold = 0.3\n[heavy_change.overlap.anchor]\n"
        "motion_commands = 6.0\n[heavy_change.levenshtein]\nthreshold = 2.0\n"
    )
    config = load_config(path)
    assert config.plugin_table("heavy_change", "levenshtein") == {"threshold": 2.0}
    assert config.anchor_table() == {"motion_commands": 3.0}
    switched = load_config(path, ["heavy_change.use=overlap"])
    assert switched.plugin_table("heavy_change", "overlap") == {"threshold": 0.3}
    assert switched.anchor_table() == {"motion_commands": 6.0}
    assert switched.anchor_options() == {"threshold": 0.3, "motion_commands": 6.0}


def test_an_empty_table_clears_what_earlier_layers_set(tmp_path: Path) -> None:
    path = tmp_path / "clear.toml"
    path.write_text("[heavy_change.anchor]\n\n[loop_filters.uniformity]\n")
    config = load_config(path)
    assert config.anchor_table() == {}
    assert config.plugin_table("loop_filters", "uniformity") == {}
    assert config.plugin_table("loop_filters", "compass") == {"limit_deg": 12.0}
    assert load_config(None, ["heavy_change.anchor={}"]).anchor_table() == {}


@dataclass(frozen=True)
class _Histogram:
    bins: int = 16


def test_an_unknown_option_names_the_table_and_where_it_was_set(tmp_path: Path) -> None:
    path = tmp_path / "hist.toml"
    path.write_text("[heavy_change]\nuse = 'hist'\n[heavy_change.anchor]\nmotion_commands = 3.0\n")
    config = load_config(path)
    with pytest.raises(ConfigError) as caught:
        build_options(_Histogram, config.anchor_options(), "heavy_change 'hist'")
    assert str(caught.value) == (
        f"unknown option 'motion_commands' for heavy_change 'hist' ([heavy_change.anchor] in "
        f"{path}); its options are: bins."
    )
    config = load_config(None, ["heavy_change.use=hist", "heavy_change.bins=x"])
    with pytest.raises(ConfigError, match=r"\(--set heavy_change.bins\) must be an integer"):
        build_options(_Histogram, config.plugin_table("heavy_change", "hist"), "heavy_change")


def test_a_list_slot_takes_options_only_in_an_implementations_table() -> None:
    with pytest.raises(ConfigError, match=r"'loop_filters.limit_deg' given with --set is not a"):
        load_config(None, ["loop_filters.limit_deg=3"])
    with pytest.raises(ConfigError, match=r"'sensor.beams' given with --set is an option, not"):
        load_config(None, ["sensor.beams=90", "sensor.beams.x=3"])
