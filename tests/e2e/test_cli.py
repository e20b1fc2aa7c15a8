"""The command line as a user meets it: outputs, run records, and one-sentence errors."""

from __future__ import annotations

import json
import re
import subprocess
import sys
import tomllib
from pathlib import Path

import cv2
import pytest

from viewatlas.cli import main


def run(*args: str) -> subprocess.CompletedProcess[str]:
    """Run ``viewatlas ARGS`` in a subprocess, as a user would."""
    return subprocess.run(
        [sys.executable, "-m", "viewatlas.cli", *args],
        capture_output=True,
        text=True,
        timeout=120,
    )


def test_render_writes_both_images_and_the_run_record(tmp_path: Path) -> None:
    out = tmp_path / "render"
    assert main(["render", "--out", str(out), "--pose", "50,12,90", "--quiet"]) == 0
    for name in ("supervisor.png", "range.png"):
        image = cv2.imread(str(out / name))
        assert image is not None and image.shape[0] > 100 and image.std() > 5
    config = tomllib.loads((out / "config.toml").read_text())
    assert config["seed"] == 1
    assert config["sensor"]["use"] == "range1d"
    assert config["sensor"]["beams"] == 181  # the plugin's defaults are recorded too
    info = json.loads((out / "run.json").read_text())
    assert info["seed"] == 1
    assert info["plugins"]["sensor"][0]["name"] == "range1d"
    assert info["plugins"]["sensor"][0]["distribution"] == "viewatlas"
    assert info["plugins"]["sensor"][0]["version"]
    assert info["world"]["name"] == "paper"


def test_resolved_config_repeats_the_run(tmp_path: Path) -> None:
    first = tmp_path / "a"
    assert main(["render", "--out", str(first), "--set", "sensor.beams=90", "--quiet"]) == 0
    second = tmp_path / "b"
    assert (
        main(["render", "--out", str(second), "--config", str(first / "config.toml"), "--quiet"])
        == 0
    )
    a = tomllib.loads((first / "config.toml").read_text())
    b = tomllib.loads((second / "config.toml").read_text())
    assert a == b and b["sensor"]["beams"] == 90


def test_plugins_lists_every_slot_and_marks_the_selected(
    capsys: pytest.CaptureFixture[str],
) -> None:
    assert main(["plugins"]) == 0
    text = capsys.readouterr().out
    for slot in (
        "sensor",
        "view_encoder",
        "heavy_change",
        "inverse_memory",
        "loop_filters",
        "observers",
    ):
        assert text.count(f"\n# {slot}: ") == text.count(f"\n[{slot}]\n") == 1
    assert "* range1d" in text and "viewatlas_plugins.range1d" in text
    assert "* images" in text


def test_plugins_shows_the_values_in_effect_as_toml_in_the_order_they_apply(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    mine = tmp_path / "mine.toml"
    mine.write_text('[loop_filters]\nuse = ["compass", "uniformity"]\n')
    args = ["plugins", "--config", str(mine), "--set", "loop_filters.compass.limit_deg=9"]
    assert main(args) == 0
    text = capsys.readouterr().out
    data = tomllib.loads(text)  # the listing is TOML: what is not a value is a comment
    assert data["loop_filters"] == {
        "use": ["compass", "uniformity"],
        "compass": {"limit_deg": 9.0},
        "uniformity": {"min_symbols": 5, "min_kinds": 2, "min_bearing_span_deg": 20.0},
    }
    assert data["heavy_change"]["anchor"] == {"motion_commands": 3.0}
    assert data["inverse_memory"]["range_bins"][:2] == [0.5, 0.675]  # a list, not a tuple
    lines = text.splitlines()
    assert re.search(r"^use = \[\"compass\", \"uniformity\"\] +# --config .*mine.toml$", text, re.M)
    assert re.search(r"^limit_deg = 9.0 +# --set$", text, re.M)
    assert re.search(r"^min_symbols = 5 +# default config$", text, re.M)
    assert re.search(r"^min_kinds = 2 +# plugin default$", text, re.M)
    assert re.search(r"^compatible_replace = true +# plugin default$", text, re.M)
    compass = lines.index("[loop_filters.compass]  # applied 1st")
    assert compass < lines.index("[loop_filters.uniformity]  # applied 2nd")
    # Read back, the listing gives the same values.
    again = tmp_path / "listed.toml"
    again.write_text(text)
    assert main(["plugins", "--config", str(again)]) == 0
    assert tomllib.loads(capsys.readouterr().out) == data


def test_plugins_marks_a_selection_that_does_not_exist(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["plugins", "--set", "sensor.use=range1", "--set", "observers.use=[]"]) == 0
    text = capsys.readouterr().out
    assert "no sensor named 'range1'" in text and "Did you mean 'range1d'?" in text


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (
            ["render", "--set", "sensor.use=range2d"],
            "no sensor named 'range2d'; available: 'camera-cv', 'range1d'",
        ),
        (["render", "--set", "sensor.beamz=3"], "unknown option 'beamz' for sensor 'range1d'"),
        (["render", "--pose", "1,2"], "--pose '1,2' must be three numbers X,Y,DEG."),
        (["render", "--world", "no/such/world.toml"], "no/such/world.toml"),
        (["render", "--config", "missing.toml"], "config file missing.toml does not exist."),
        (
            ["render", "--set", "robot.max_turn=3"],
            "unknown config key 'robot.max_turn' given with --set.",
        ),
    ],
)
def test_user_mistakes_exit_2_with_one_sentence(
    args: list[str], message: str, tmp_path: Path
) -> None:
    result = run(*args, "--out", str(tmp_path / "out")) if args[0] == "render" else run(*args)
    assert result.returncode == 2, result.stderr
    assert "Traceback" not in result.stderr
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("viewatlas: error: ")
    assert message in lines[0]


def test_render_inside_an_obstacle_is_refused(tmp_path: Path) -> None:
    result = run("render", "--pose", "-5,50,0", "--out", str(tmp_path / "o"))
    assert result.returncode == 2 and "Traceback" not in result.stderr


def test_world_random_then_check(tmp_path: Path) -> None:
    path = tmp_path / "w.toml"
    assert main(["world", "random", "--seed", "3", "--out", str(path)]) == 0
    assert path.read_text().startswith("#")
    assert main(["world", "check", str(path)]) == 0
    bad = tmp_path / "bad.toml"
    bad.write_text('name = "x"\n')
    result = run("world", "check", str(bad))
    assert result.returncode == 2 and str(bad) in result.stderr and "Traceback" not in result.stderr


def test_world_check_drives_every_route_and_a_corner_with_an_obstacle_in_it_passes(
    tmp_path: Path,
) -> None:
    # An L-shaped obstacle inside the first corner: the corner's wide arc would cut through
    # it, so the loop driver turns there on a tighter arc (tests/unit/world/test_drivers.py
    # checks the sentence of a route that cannot be driven).
    corner = tmp_path / "corner.toml"
    corner.write_text(
        'name = "corner"\nsize = 100.0\n[robot]\nstart = [50.0, 12.0, 0.0]\nradius = 1.5\n'
        "[[obstacles]]\npolygon = [[76.0, 20.0], [81.0, 20.0], [81.0, 30.0], [78.5, 30.0], "
        "[78.5, 22.5], [76.0, 22.5]]\n"
        '[[routes]]\nname = "loop"\nclosed = true\n'
        "points = [[50.0, 12.0], [85.0, 15.0], [88.0, 80.0], [15.0, 85.0], [12.0, 15.0]]\n"
    )
    result = run("world", "check", str(corner))
    assert result.returncode == 0, result.stdout + result.stderr
    assert "valid, every route drivable" in result.stdout
    learnt = run("drive", "--world", str(corner), "--laps", "1", "--out", str(tmp_path / "d"))
    assert learnt.returncode == 0, learnt.stderr


def test_check_plugin_passes_on_the_default_sensor_and_fails_on_unknown() -> None:
    result = run("check-plugin", "range1d")
    assert result.returncode == 0, result.stdout + result.stderr
    assert "FAIL" not in result.stdout
    assert run("check-plugin", "no-such-plugin").returncode != 0


def test_drive_follows_the_loop_and_draws_the_trajectory(tmp_path: Path) -> None:
    out = tmp_path / "drive"
    result = run("drive", "--laps", "1", "--out", str(out))
    assert result.returncode == 0, result.stderr
    assert "drove" in result.stdout and "(1 laps)" in result.stdout
    commands = int(result.stdout.split("drove ")[1].split()[0])
    assert 100 <= commands <= 125  # the paper world's lap
    assert cv2.imread(str(out / "supervisor.png")) is not None
    info = json.loads((out / "run.json").read_text())
    assert info["command"][:2] == ["viewatlas", "drive"]


def test_drive_rejects_a_non_positive_step_count(tmp_path: Path) -> None:
    result = run("drive", "--steps", "0", "--out", str(tmp_path / "d"))
    assert result.returncode == 2 and "--steps must be a positive number" in result.stderr
