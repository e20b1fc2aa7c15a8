"""Replaying recorded laser logs: the `carmen` source and `viewatlas replay`."""

from __future__ import annotations

import csv
import gzip
import json
import math
import tomllib
from pathlib import Path

import numpy as np
import pytest

from paths import DATA
from viewatlas.cli import main
from viewatlas.core.contracts import Command
from viewatlas.core.errors import LogError
from viewatlas.core.geometry import between, compose
from viewatlas.host import PluginHost
from viewatlas.learning.geography import gt_model
from viewatlas.learning.model import load_model
from viewatlas.runs.replay import command_of, log_limits
from viewatlas.world.protocols import ReplayContext, Scan

INTEL = DATA / "intel-corrected.log.gz"


def read(path: Path, skip_bad: bool = False, **options: object) -> tuple[list[Scan], int]:
    source = PluginHost().build("replay", "carmen", dict(options), ReplayContext(path, skip_bad))
    scans = list(source.scans())
    return scans, source.skipped


def flaser(readings: list[float], pose: tuple[float, float, float], stamp: float) -> str:
    x, y, t = pose
    values = " ".join(f"{r:g}" for r in readings)
    return f"FLASER {len(readings)} {values} {x} {y} {t} {x} {y} {t} {stamp} host {stamp}"


def odom(pose: tuple[float, float, float], stamp: float) -> str:
    return f"ODOM {pose[0]} {pose[1]} {pose[2]} 0 0 0 {stamp} host {stamp}"


@pytest.fixture(scope="module")
def intel() -> list[Scan]:
    return read(INTEL)[0]


def test_intel_log_reads_with_its_conventions(intel: list[Scan]) -> None:
    assert len(intel) == 910
    view = intel[0].view
    assert view.beams == 180
    assert view.bearings[0] == pytest.approx(-math.pi / 2)
    assert np.diff(view.bearings) == pytest.approx(np.full(179, math.radians(1.0)))
    assert intel[0].odometry == (0.0, 0.0, 0.0)
    assert view.compass is None
    # 81.83 is the log's no return: every finite range is a real return below 40 m.
    ranges = np.concatenate([s.view.ranges for s in intel])
    assert np.isinf(ranges).any()
    assert ranges[np.isfinite(ranges)].max() < 26.0
    assert [s.index for s in intel] == list(range(910))


def test_rebuilt_odometry_follows_the_reference(intel: list[Scan]) -> None:
    # The raw odometry differs from the SLAM-corrected increments only by odometry error.
    ref = [(s.reference.x, s.reference.y, s.reference.heading) for s in intel if s.reference]
    corrected = np.array([between(ref[k - 1], ref[k]) for k in range(1, len(ref))])
    raw = np.array([s.odometry for s in intel[1:]])
    assert np.median(np.hypot(*(raw[:, :2] - corrected[:, :2]).T)) < 0.1
    assert np.median(np.abs(raw[:, 2] - corrected[:, 2])) < math.radians(5.0)
    assert np.median(np.hypot(raw[:, 0], raw[:, 1])) > 0.3  # the scans are ~0.6 m apart


def test_increments_rebuild_raw_odometry_in_a_corrected_log(tmp_path: Path) -> None:
    # Corrected poses P0, P1; raw increment u between them; the ODOM line before scan 1 is
    # P0 composed with u, as in the corrected logs.
    p0, p1 = (1.0, 2.0, 0.3), (1.5, 2.4, 0.5)
    u = (0.6, 0.05, 0.25)
    lines = [
        odom((0.0, 0.0, 0.0), 0.0),
        flaser([1.0, 2.0, 3.0], p0, 1.0),
        odom(p0, 1.0),
        odom(compose(p0, (0.3, 0.02, 0.1)), 1.5),
        odom(compose(p0, u), 2.0),
        flaser([1.0, 2.0, 3.0], p1, 2.0),
    ]
    path = tmp_path / "tiny.log"
    path.write_text("\n".join(lines) + "\n")
    scans, _ = read(path)
    assert scans[1].odometry == pytest.approx(u)
    assert scans[1].reference is not None and scans[1].reference.x == pytest.approx(1.5)


def test_no_returns_and_gzip(tmp_path: Path) -> None:
    text = flaser([1.0, float("nan"), -0.5, 81.83, 39.9], (0.0, 0.0, 0.0), 0.0) + "\n"
    path = tmp_path / "scan.log.gz"
    with gzip.open(path, "wt") as f:
        f.write(text)
    (scan,), _ = read(path)
    assert np.isinf(scan.view.ranges[1:4]).all()
    assert scan.view.ranges[0] == 1.0 and scan.view.ranges[4] == pytest.approx(39.9)
    (capped,), _ = read(path, max_range=30.0)
    assert np.isinf(capped.view.ranges[4])


def test_robotlaser1_lines_give_their_own_angles(tmp_path: Path) -> None:
    n = 5
    line = (
        f"ROBOTLASER1 0 -1.0 2.0 0.5 20.0 0.01 0 {n} 1 2 3 4 25 0 "
        "0.1 0.2 0.3 1.0 2.0 0.4 0 0 0 0 0 7.5 host 7.5"
    )
    path = tmp_path / "robot.log"
    path.write_text(line + "\n" + line + "\n")
    scans, _ = read(path)
    view = scans[0].view
    assert view.bearings == pytest.approx([-1.0, -0.5, 0.0, 0.5, 1.0])
    assert np.isinf(view.ranges[4])  # 25 is beyond its 20 m max range
    assert scans[0].reference is not None
    assert (scans[0].reference.x, scans[0].reference.heading) == pytest.approx((1.0, 0.4))
    assert scans[0].timestamp == 7.5


@pytest.mark.parametrize(
    ("bad", "message"),
    [
        ("FLASER 3 1 2", "FLASER announces 3 values but the line ends after 2"),
        ("FLASER 3 1 x 2 0 0 0 0 0 0 0 h 0", "FLASER readings hold 'x', not a number"),
        ("FLASER 2 1 2 0 0 0 0 0 0 0 h 0", "FLASER has 2 readings, but the log's first scan had 3"),
        ("ODOM 1 2", "ODOM is missing"),
    ],
)
def test_malformed_lines_name_file_line_and_fault(tmp_path: Path, bad: str, message: str) -> None:
    good = flaser([1.0, 2.0, 3.0], (0.0, 0.0, 0.0), 0.0)
    path = tmp_path / "bad.log"
    path.write_text("\n".join([good, bad, good]) + "\n")
    with pytest.raises(LogError) as info:
        read(path)
    assert str(info.value).startswith(f"{path}: line 2: ")
    assert message in str(info.value)
    scans, skipped = read(path, skip_bad=True)
    assert skipped == 1 and len(scans) == 2


def test_commands_and_limits_come_from_the_log() -> None:
    assert command_of((1.0, 0.0, 0.0)) == Command(0.0, 1.0)
    turned = command_of((0.0, 1.0, math.pi / 2))
    assert turned.turn == pytest.approx(math.pi / 2) and turned.move == pytest.approx(1.0)
    limits = log_limits([Command(0.1 * k, 0.01 * k) for k in range(101)], 0.99, 1.0)
    assert limits.max_turn == pytest.approx(9.9) and limits.max_move == pytest.approx(0.99)


@pytest.fixture(scope="module")
def replayed(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("replay") / "intel"
    assert main(["replay", str(INTEL), "--out", str(out), "--quiet"]) == 0
    return out


def test_replay_of_the_intel_log(replayed: Path) -> None:
    report = json.loads((replayed / "report.json").read_text())
    for key in (
        "scans",
        "views",
        "neighbourhoods_active",
        "loop_closures",
        "loop_closure_precision",
        "revisits",
        "revisit_recall",
        "thresholds",
    ):
        assert key in report
    assert report["scans"] == 910
    assert list(report["stage_seconds"]) == ["reading", "training", "learning", "writing", "images"]
    assert report["scans_per_second"] > 0.0
    assert report["thresholds"]["distance_m"] == 1.0
    assert report["thresholds"]["heading_deg"] == pytest.approx(30.0)
    assert report["loop_closures"] >= 1
    assert report["loop_closure_precision"] >= 0.95  # the target; 1.0 measured
    assert report["revisits"] > 50  # Intel revisits its corridors many times
    assert 0.0 <= report["revisit_recall"] <= 1.0
    assert report["views_per_neighbourhood"] == report["views"] / report["neighbourhoods_active"]
    assert 0.0 <= report["neighbourhood_extent_p90_m"] < 20.0  # a place, not the building
    outputs = ("model.json", "stats.csv", "stats.png", "replay.png", "atlas.png", "range.png")
    for name in (*outputs, "config.toml", "run.json"):
        assert (replayed / name).stat().st_size > 0
    run = json.loads((replayed / "run.json").read_text())
    assert run["plugins"]["replay"][0]["name"] == "carmen"
    config = tomllib.loads((replayed / "config.toml").read_text())
    # the named config laser-logs: outlines, scan matching, no compass
    assert config["loop_filters"]["use"] == ["uniformity", "signature"]
    assert config["inverse_memory"]["use"] == "scan-match"
    assert config["heavy_change"]["use"] == "overlap"
    assert config["compass"]["enabled"] is False
    # every closure candidate tested is in closures.csv, judged by the reference
    with (replayed / "closures.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == report["closures_tested"] > 0
    assert sum(int(r["accepted"]) for r in rows) == report["loop_closures"]
    assert {r["correct"] for r in rows} <= {"0", "1"}
    curve = report["pr_curve"]
    assert curve["operating_point"] == config["learner"]["closure_min_matches"]
    assert all(0.0 <= p["precision"] <= 1.0 for p in curve["points"] if p["precision"] is not None)
    assert (replayed / "pr.png").stat().st_size > 0
    assert report["warnings"] == []


def test_a_replayed_model_answers_routes_but_not_navigate(
    replayed: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    gt = gt_model(load_model(replayed))
    assert len(gt.atlas.views) > 100
    assert main(["route", str(replayed), "--from", "v10", "--to", "v60", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["views"][0] == 10
    assert main(["navigate", str(replayed), "--quiet"]) == 2
    assert "needs the simulator" in capsys.readouterr().err


def test_replay_bad_input_exits_2(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["replay", str(tmp_path / "missing.log"), "--quiet"]) == 2
    assert "does not exist" in capsys.readouterr().err
    bad = tmp_path / "bad.log"
    bad.write_text(flaser([1.0, 2.0], (0, 0, 0), 0) + "\nFLASER 2 1\n")
    assert main(["replay", str(bad), "--quiet", "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert "line 2" in err and "Traceback" not in err
    one = tmp_path / "one.log"
    one.write_text(flaser([1.0, 2.0], (0, 0, 0), 0) + "\n")
    assert main(["replay", str(one), "--quiet", "--out", str(tmp_path / "o")]) == 2
    assert "replay needs two" in capsys.readouterr().err
