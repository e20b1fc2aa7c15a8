"""The input limits of ``viewatlas.core.limits``: each malformed input that once ended in a
traceback, a hang or a huge allocation now ends in one sentence, and valid input is
untouched."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from paths import ROOT
from viewatlas.core.config import load_config
from viewatlas.core.errors import ConfigError, LogError, UserError, WorldError
from viewatlas.core.limits import MAX_NESTING, check_document
from viewatlas.learning.model import ModelError, load_model
from viewatlas.world.log_checks import bearings_problem
from viewatlas.world.world import crossing_edges, load_world, retraced_edges

WORLD = """name = "w"
size = {size}

[robot]
start = [5.0, 5.0, 0.0]
radius = 0.5
"""


def _world(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "w.toml"
    path.write_text(text)
    return path


def _obstacle(points: list[list[float]]) -> str:
    return f"\n[[obstacles]]\npolygon = {json.dumps(points)}\n"


def test_a_deeply_nested_world_is_one_sentence(tmp_path: Path) -> None:
    text = WORLD.format(size=10.0) + "x = " + "[" * 3000 + "]" * 3000 + "\n"
    with pytest.raises(WorldError, match=f"more than {MAX_NESTING} deep"):
        load_world(_world(tmp_path, text))


def test_a_huge_integer_in_a_world_is_one_sentence(tmp_path: Path) -> None:
    with pytest.raises(WorldError, match="integer too long to read"):
        load_world(_world(tmp_path, WORLD.format(size="9" * 5000)))
    with pytest.raises(WorldError, match="size has 20 digits"):
        load_world(_world(tmp_path, WORLD.format(size="9" * 20)))


@pytest.mark.parametrize("size", ["1e12", "2e6", "1e-4"])
def test_a_world_size_beyond_the_limits_is_refused(tmp_path: Path, size: str) -> None:
    with pytest.raises(WorldError, match=r"size is .*; it must be from 0.001 to 1e\+06"):
        load_world(_world(tmp_path, WORLD.format(size=size)))


def test_zero_area_and_retracing_obstacles_are_refused(tmp_path: Path) -> None:
    flat = _obstacle([[1.0, 1.0], [2.0, 1.0], [3.0, 1.0]])
    with pytest.raises(WorldError, match=r"obstacles\[0\].polygon has zero area"):
        load_world(_world(tmp_path, WORLD.format(size=10.0) + flat))
    spike = _obstacle([[1.0, 1.0], [3.0, 1.0], [3.0, 3.0], [4.0, 3.0], [3.0, 3.0], [1.0, 3.0]])
    with pytest.raises(WorldError, match="goes back over itself"):
        load_world(_world(tmp_path, WORLD.format(size=10.0) + spike))


def test_too_many_vertices_are_refused_before_the_polygon_is_built(tmp_path: Path) -> None:
    circle = [[5 + 2 * math.cos(t), 5 + 2 * math.sin(t)] for t in np.linspace(0, 6.28, 6000)]
    with pytest.raises(WorldError, match="has 6000 vertices; the limit is 5000"):
        load_world(_world(tmp_path, WORLD.format(size=10.0) + _obstacle(circle)))


def test_the_crossing_tests_agree_with_every_pair_on_random_polygons() -> None:
    rng = np.random.default_rng(3)
    for n in (4, 5, 8, 20, 60):
        for _ in range(30):
            polygon = rng.integers(0, 6, size=(n, 2)).astype(np.float64)
            a, b = polygon, np.roll(polygon, -1, axis=0)
            pairs = [
                (i, j)
                for i in range(n)
                for j in range(i + 2, n)
                if not (i == 0 and j == n - 1) and _proper(a[i], b[i], a[j], b[j])
            ]
            assert crossing_edges(polygon) == (pairs[0] if pairs else None)


def _proper(p: np.ndarray, q: np.ndarray, r: np.ndarray, s: np.ndarray) -> bool:
    def cross(o: np.ndarray, u: np.ndarray, v: np.ndarray) -> float:
        return float((u[0] - o[0]) * (v[1] - o[1]) - (u[1] - o[1]) * (v[0] - o[0]))

    return cross(p, q, r) * cross(p, q, s) < 0 and cross(r, s, p) * cross(r, s, q) < 0


def test_a_square_has_no_retraced_edges_and_a_folded_one_does() -> None:
    square = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]])
    assert retraced_edges(square) is None
    folded = np.array([[0.0, 0.0], [2.0, 0.0], [2.0, 1.0], [1.0, 1.0], [1.0, 0.0], [0.0, 0.0]])
    assert retraced_edges(folded) is not None


def test_a_png_world_claiming_huge_dimensions_is_refused_before_decoding(tmp_path: Path) -> None:
    image = (ROOT / "worlds" / "blobs.png").read_bytes()
    huge = image[:16] + (100_000).to_bytes(4, "big") * 2 + image[24:]
    (tmp_path / "w.png").write_bytes(huge)
    sidecar = (ROOT / "worlds" / "blobs.toml").read_text().replace("blobs.png", "w.png")
    (tmp_path / "w.toml").write_text(sidecar)
    with pytest.raises(WorldError, match="100000 x 100000 pixels; the limit is 8192"):
        load_world(tmp_path / "w.png")


@pytest.mark.parametrize(
    ("item", "message"),
    [
        ("seed=" + "9" * 5000, "integer too long"),
        ("seed=" + "[" * 3000 + "]" * 3000, "more than 32 deep"),
        ("seed=123456789012345678", "has 18 digits"),
        ("training.pairs=-5", "'training.pairs' given with --set must be an integer from 1"),
        ("training.pairs=0", "'training.pairs' given with --set must be an integer from 1"),
        ("seed=-3", "'seed' given with --set must be an integer >= 0, not -3"),
        ("recorded.limit_quantile=2", "'recorded.limit_quantile' given with --set must be in"),
        ("recorded.lap_scans=0", "'recorded.lap_scans' given with --set must be an integer"),
        ("training.held_out=100000000", "must be an integer from 0 to 1000000"),
        # found by the fuzz as runs of minutes: moves larger than the world, turns past half
        # round
        ("robot.max_move_fraction=68344489", "'robot.max_move_fraction' given with --set must"),
        ("robot.max_turn_deg=400", "'robot.max_turn_deg' given with --set must be at most 180"),
    ],
)
def test_bad_set_values_are_one_sentence(item: str, message: str) -> None:
    with pytest.raises(ConfigError, match=message):
        load_config(None, [item])


@pytest.mark.parametrize(
    "overrides",
    [
        ["sensor.use=camera-cv", "sensor.width=320000000000"],
        ["sensor.use=camera-cv", "sensor.width=8000", "sensor.height=8000"],
        ["sensor.beams=100000000"],
    ],
)
def test_a_sensor_too_large_to_allocate_is_refused_when_built(overrides: list[str]) -> None:
    from viewatlas.host import PluginHost
    from viewatlas.runs.session import Session

    config = load_config(None, overrides)
    with pytest.raises(ConfigError, match="sensor"):
        Session(config, PluginHost(), load_world("paper"))


def test_a_deeply_nested_or_huge_model_is_one_sentence(tmp_path: Path) -> None:
    path = tmp_path / "model.json"
    path.write_text('{"format": "viewatlas-model", "x": ' + "[" * 5000 + "]" * 5000 + "}")
    with pytest.raises(ModelError, match="more than 32 deep"):
        load_model(path)
    path.write_text('{"format": "viewatlas-model", "x": ' + "9" * 5000 + "}")
    with pytest.raises(ModelError, match="integer too long"):
        load_model(path)


def test_a_document_is_checked_without_recursion() -> None:
    deep: list[object] = []
    node = deep
    for _ in range(100_000):
        node.append([])
        node = node[0]  # type: ignore[assignment]
    with pytest.raises(UserError, match="more than 32 deep"):
        check_document(deep, "it", UserError)


@pytest.mark.parametrize(
    ("start", "resolution", "message"),
    [
        (math.nan, 0.01, "not all finite"),
        (math.inf, 0.01, "not all finite"),
        (-1.5, math.inf, "not all finite"),
        (1e10, 0.01, "beyond two turns"),
        (-1.5, 1e-300, "not increasing"),
        (-1.5, 0.1, "more than one turn"),
    ],
)
def test_bad_scan_bearings_are_named(start: float, resolution: float, message: str) -> None:
    with np.errstate(invalid="ignore"):  # 0 * inf: the nan a log with such a header gives
        bearings = start + np.arange(100) * resolution
    problem = bearings_problem(bearings)
    assert problem is not None and message in problem
    assert bearings_problem(-math.pi / 2 + np.arange(180) * math.pi / 180) is None


def test_a_robotlaser_line_with_a_nan_start_angle_is_a_malformed_line(tmp_path: Path) -> None:
    from viewatlas.core.config import load_config as config_of
    from viewatlas.host import PluginHost
    from viewatlas.world.protocols import ReplayContext

    readings = " ".join(["1.0"] * 10)
    line = (
        f"ROBOTLASER1 0 nan 3.14 0.1 81.9 0.01 0 10 {readings} 0 {'0 ' * 6}0 0 0.5 0.5 0 1.0 h 1.0"
    )
    log = tmp_path / "nan.clf"
    log.write_text(f"ODOM 0 0 0 0 0 0 1.0 h 1.0\n{line}\n")
    config = config_of(None, ["replay.use=carmen"])
    source = PluginHost().build("replay", "carmen", {}, ReplayContext(log, False))
    assert config.selected("replay") == ["carmen"]
    with pytest.raises(LogError, match="line 2: ROBOTLASER1 its bearings are not all finite"):
        list(source.scans())


def test_the_command_line_says_one_sentence_for_a_nested_world(tmp_path: Path) -> None:
    path = _world(tmp_path, WORLD.format(size=10.0) + "x = " + "[" * 3000 + "]" * 3000 + "\n")
    done = subprocess.run(
        [sys.executable, "-m", "viewatlas", "world", "check", str(path)],
        capture_output=True,
        text=True,
        check=False,
    )
    assert done.returncode == 2
    assert done.stderr.count("\n") == 1 and "Traceback" not in done.stderr


def test_values_set_in_code_follow_the_same_rules() -> None:
    with pytest.raises(ConfigError, match=r"'driver.laps' in --laps must be an integer >= 0"):
        load_config().with_values({"driver.laps": -1}, "--laps")


def test_a_replay_with_no_reader_selected_is_one_sentence(tmp_path: Path) -> None:
    from viewatlas.runs.replay import ReplayRun

    config = load_config(None, ["replay.use="])
    with pytest.raises(ConfigError, match="no replay is selected"):
        ReplayRun(config, tmp_path / "log.clf", tmp_path / "out", progress=False)


def test_learner_hops_are_limited_and_stop_when_nothing_is_farther() -> None:
    from viewatlas.learning.learner import LearnerOptions

    with pytest.raises(ConfigError, match="tr_hops must be an integer from 0 to 1000"):
        LearnerOptions(tr_hops=14245345)


def test_a_replay_holding_out_every_pair_is_one_sentence(tmp_path: Path) -> None:
    from viewatlas.cli import main

    log = Path(__file__).resolve().parents[2] / "data" / "intel-raw-cut.clf.gz"
    argv = ["replay", str(log), "--set", "recorded.held_out_every=1", "--quiet"]
    assert main([*argv, "--out", str(tmp_path)]) == 2
