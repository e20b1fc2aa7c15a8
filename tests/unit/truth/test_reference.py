"""Reference trajectories beside a log (`viewatlas replay --reference`), and replay without one.

The data are the dense raw cuts of `tests/data/` (`tests/data/README.md`): 1500 scans of the
Intel log and 300 of Freiburg 079 at full rate, each with its reference file. A log without
any reference pose is a ROS 2 bag read without a reference topic (the `rosbag` sample).
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from psygnal import Signal

from paths import DATA
from viewatlas.cli import main
from viewatlas.core.errors import LogError
from viewatlas.core.geometry import between
from viewatlas.host import PluginHost
from viewatlas.learning.events import Localised, LoopClosed, NeighbourhoodsMerged, ViewAdded
from viewatlas.runs.replay import ReplayTruth
from viewatlas.truth.reference import read_reference
from viewatlas.world.protocols import ReplayContext, Scan
from viewatlas_plugins.carmen import sample_drive
from viewatlas_plugins.rosbag import RosBag

INTEL = DATA / "intel-raw-cut.clf.gz"
INTEL_REFERENCE = DATA / "intel-raw-cut.reference.txt"
FREIBURG = DATA / "freiburg-079-raw-cut.clf.gz"
FREIBURG_REFERENCE = DATA / "freiburg-079-raw-cut.reference.txt"
NOTE = "ground-truth figures are not computed (give --reference FILE)"
TRUTH_KEYS = (
    "loop_closures_unjudged",
    "loop_closures_correct",
    "loop_closure_precision",
    "merges_unjudged",
    "merge_precision",
    "revisits",
    "revisit_recall",
)


def read(path: Path) -> list[Scan]:
    source = PluginHost().build("replay", "carmen", {}, ReplayContext(path, False))
    return list(source.scans())


def flaser(k: int) -> str:
    """Scan ``k`` of a robot driving 0.1 m a scan towards a wall, at time stamp 10 + 0.2 k."""
    readings = " ".join(f"{3.0 + 0.37 * j - 0.1 * k:.3f}" for j in range(8))
    x, stamp = 0.1 * k, 10.0 + 0.2 * k
    return f"FLASER 8 {readings} {x} 0 0 {x} 0 0 {stamp} host {stamp}"


@pytest.fixture(scope="module")
def tiny(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A CARMEN log of three scans at time stamps 10.0, 10.2 and 10.4."""
    path = tmp_path_factory.mktemp("tiny") / "tiny.log"
    path.write_text("\n".join(flaser(k) for k in range(3)) + "\n")
    return path


def reference_file(tmp_path: Path, *lines: str) -> Path:
    path = tmp_path / "ref.txt"
    path.write_text("\n".join(["# index timestamp x y theta kind", *lines]) + "\n")
    return path


# -- reading ----------------------------------------------------------------------------


def test_the_cut_references_fit_their_logs() -> None:
    for log, ref, scans, kinds in (
        (INTEL, INTEL_REFERENCE, 1500, {"interpolated": 1396, "keyframe": 104}),
        (FREIBURG, FREIBURG_REFERENCE, 300, {"interpolated": 2, "keyframe": 298}),
    ):
        reference = read_reference(ref)
        assert reference.kinds == kinds
        poses = reference.for_scans(read(log))
        assert poses.shape == (scans, 3) and np.isfinite(poses).all()
        assert ref.read_text().startswith("# cut by scripts/cut-log.py: the poses of scans ")


def test_a_good_file_with_comments_gaps_and_no_kind(tiny: Path, tmp_path: Path) -> None:
    path = reference_file(
        tmp_path,
        "",
        "0 10.0 1.0 2.0 0.5 keyframe  # a comment after a pose",
        "2 10.4000004 3.0 4.0 -0.5",
    )
    reference = read_reference(path)
    assert reference.kinds == {"keyframe": 1, "pose": 1}
    poses = reference.for_scans(read(tiny))
    assert poses[0] == pytest.approx([1.0, 2.0, 0.5]) and poses[2] == pytest.approx([3, 4, -0.5])
    assert np.isnan(poses[1]).all()  # the file does not name scan 1


@pytest.mark.parametrize(
    ("lines", "message"),
    [
        (["0 10.0 1.0 2.0"], "line 2 has 4 fields; expected 'index timestamp x y theta [kind]'."),
        (["0 10.0 1.0 2.0 0.1 keyframe extra"], "line 2 has 7 fields"),
        (["0 10.0 one 2.0 0.1"], "line 2: index must be an integer and the rest numbers."),
        (["0.5 10.0 1.0 2.0 0.1"], "line 2: index must be an integer"),
        (["0 10.0 nan 2.0 0.1"], "line 2: the time stamp and the pose must be finite."),
        (["0 10.0 1.0 2.0 inf"], "line 2: the time stamp and the pose must be finite."),
        (["-1 10.0 1.0 2.0 0.1"], "line 2: scan index -1 is out of range."),
        (["0 10.0 1 2 0", "0 10.0 1 2 0"], "line 3: scan 0 is named twice (first on line 2)."),
        (["0 10.0 1 2 0", "5 11.0 1 2 0"], "line 3: names scan 5, but the log has 3 scans"),
        (["0 10.0 1 2 0", "1 99.5 1 2 0"], "line 3: scan 1 has time stamp 99.500000, but the"),
    ],
    ids=[
        "too-few-fields",
        "too-many-fields",
        "not-a-number",
        "index-not-integer",
        "nan",
        "inf",
        "negative-index",
        "duplicate-index",
        "index-beyond-the-log",
        "time-stamp-of-another-log",
    ],
)
def test_a_malformed_line_names_the_file_and_the_line(
    tiny: Path, tmp_path: Path, lines: list[str], message: str
) -> None:
    path = reference_file(tmp_path, *lines)
    with pytest.raises(LogError) as info:
        read_reference(path).for_scans(read(tiny))
    text = str(info.value)
    assert text.startswith(f"reference {path}: line ")
    assert message in text
    assert text.endswith(".") and "\n" not in text


def test_a_missing_or_empty_file_names_the_file(tmp_path: Path) -> None:
    missing = tmp_path / "missing.txt"
    with pytest.raises(LogError, match=rf"^reference {missing} does not exist\.$"):
        read_reference(missing)
    for name, text in (("empty.txt", ""), ("comments.txt", "# index timestamp x y theta\n\n")):
        path = tmp_path / name
        path.write_text(text)
        with pytest.raises(LogError, match=rf"^reference {path} holds no pose\.$"):
            read_reference(path)


@pytest.mark.parametrize("fault", ["malformed", "another-log", "missing"])
def test_a_bad_reference_exits_2_with_one_sentence(
    tiny: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str], fault: str
) -> None:
    path = {
        "malformed": reference_file(tmp_path, "0 10.0 1.0 2.0 x"),
        "another-log": reference_file(tmp_path, "0 10.0 1 2 0", "2 12.0 1 2 0"),
        "missing": tmp_path / "missing.txt",
    }[fault]
    out = tmp_path / "out"
    argv = ["replay", str(tiny), "--reference", str(path), "--quiet", "--out", str(out)]
    assert main(argv) == 2
    err = capsys.readouterr().err
    errors = [line for line in err.splitlines() if line.startswith("viewatlas: error: ")]
    assert len(errors) == 1 and errors[0].startswith("viewatlas: error: reference ")
    assert str(path) in errors[0] and "Traceback" not in err
    assert errors[0].endswith(".") and errors[0].count(". ") == 0
    assert ("line " in errors[0]) == (fault != "missing")
    assert not (out / "report.json").exists()


# -- replaying with a reference file ---------------------------------------------------


@pytest.fixture(scope="module")
def replayed(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("replay") / "intel-raw-cut"
    argv = ["replay", str(INTEL), "--reference", str(INTEL_REFERENCE), "--out", str(out)]
    assert main([*argv, "--quiet"]) == 0
    return out


def test_replay_of_the_intel_cut_with_its_reference(replayed: Path) -> None:
    out = replayed
    report = json.loads((out / "report.json").read_text())
    assert report["reference"] == {
        "source": "file",
        "path": str(INTEL_REFERENCE),
        "poses": 1500,
        "kinds": {"interpolated": 1396, "keyframe": 104},
    }
    assert report["scans"] == 1500
    assert "loop_closure_precision" in report
    assert report["loop_closures_unjudged"] == 0  # every scan has a pose
    assert report["revisits"] == 111  # as scripts/cut-log.py counts them
    assert isinstance(report["revisit_recall"], float)
    assert 0.0 <= report["revisit_recall"] <= 1.0
    if report["loop_closures"]:
        assert 0.0 <= report["loop_closure_precision"] <= 1.0
    for name in ("model.json", "stats.csv", "stats.png", "replay.png", "atlas.png", "range.png"):
        assert (out / name).stat().st_size > 0
    for name in ("config.toml", "run.json"):
        assert (out / name).stat().st_size > 0


# -- replaying without a reference -----------------------------------------------------


@pytest.fixture(scope="module")
def bag(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The rosbag sample: 20 scans, odometry, and the truth on a topic replay reads only
    when told (``--topic reference=/ground_truth``)."""
    return RosBag.write_sample(tmp_path_factory.mktemp("bag"))


@pytest.mark.parametrize("quiet", [True, False])
def test_replay_without_a_reference_says_so_and_writes_everything_else(
    bag: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str], quiet: bool
) -> None:
    out = tmp_path / "out"
    assert main(["replay", str(bag), "--out", str(out), *(["--quiet"] if quiet else [])]) == 0
    captured = capsys.readouterr()
    notes = [line for line in captured.err.splitlines() if line.startswith("note: ")]
    assert notes == [f"note: {bag} has no reference poses; {NOTE}"]
    report = json.loads((out / "report.json").read_text())
    assert report["reference"] is None
    for key in TRUTH_KEYS:
        assert report[key] is None, key
    assert isinstance(report["loop_closures"], int) and isinstance(report["merges"], int)
    assert report["scans"] == 20 and report["views"] >= 1
    for name in ("model.json", "stats.csv", "replay.png", "atlas.png", "range.png", "run.json"):
        assert (out / name).stat().st_size > 0
    assert ("not judged: no reference poses" in captured.out) != quiet


def test_a_reference_topic_is_the_logs_reference(
    bag: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "out"
    argv = ["replay", str(bag), "--topic", "reference=/ground_truth", "--quiet", "--out", str(out)]
    assert main(argv) == 0
    assert "note:" not in capsys.readouterr().err
    report = json.loads((out / "report.json").read_text())
    assert report["reference"] == {
        "source": "log",
        "path": str(bag),
        "poses": 20,
        "kinds": {"pose": 20},
    }
    assert isinstance(report["revisits"], int) and report["loop_closures_unjudged"] == 0


def test_without_a_reference_replay_png_draws_dead_reckoned_odometry(bag: Path) -> None:
    from viewatlas.core.config import load_config
    from viewatlas.runs.replay import NAMED_CONFIG, ReplayRun

    config = load_config(None, ["replay.use=rosbag"], named=NAMED_CONFIG)
    run = ReplayRun(config, bag, Path("unused"), progress=False)
    run.read()
    assert not run.has_reference()
    track = run.odometry_trajectory()
    odometry = [o for _, o, _, _ in sample_drive()]
    expected = np.array([between(odometry[0], o) for o in odometry])
    assert track[:, :2] == pytest.approx(expected[:, :2], abs=1e-5)
    assert np.angle(np.exp(1j * (track[:, 2] - expected[:, 2]))) == pytest.approx(0, abs=1e-5)


# -- a partial reference: unknown is not wrong ------------------------------------------


class FakeLearner:
    """The learner's signals that ReplayTruth listens to."""

    view_added = Signal(ViewAdded)
    loop_closed = Signal(LoopClosed)
    neighbourhoods_merged = Signal(NeighbourhoodsMerged)
    localised = Signal(Localised)


def test_scans_without_a_pose_are_unknown_not_wrong() -> None:
    # 400 scans on a line, then back over the start; scans 150-199 and 350-399 have no pose.
    n = 400
    poses = np.zeros((n, 3))
    poses[:200, 0] = np.arange(200) * 0.1
    poses[200:, 0] = np.arange(200)[::-1] * 0.1 + 0.05  # no pair exactly 1.0 m apart
    poses[150:200] = np.nan
    poses[350:] = np.nan
    truth = ReplayTruth(poses, 1.0, math.radians(30.0), 100)
    # Revisits: scans 200-349 come back over 0-149 (at least 100 scans earlier); unknown
    # scans are neither revisits nor earlier visits.
    assert not truth.revisit[350:].any() and not truth.revisit[150:200].any()
    assert truth.revisit[200:350].sum() > 0
    known = [k < 150 or 200 <= k < 350 for k in range(n)]
    expected = [
        known[k] and any(known[j] and abs(poses[j, 0] - poses[k, 0]) <= 1.0 for j in range(k - 99))
        for k in range(n)
    ]
    assert truth.revisit.tolist() == expected
    learner = FakeLearner()
    truth.connect(learner)  # type: ignore[arg-type]
    for view, step in enumerate((0, 160, 300, 360, 20)):
        learner.view_added.emit(ViewAdded(view, view, step))
    learner.loop_closed.emit(LoopClosed(0, 0, 2, 300))  # 300 is at 9.95 m, 0 at 0 m: wrong
    learner.loop_closed.emit(LoopClosed(4, 4, 2, 380))  # scan 380 has no pose: unknown
    learner.loop_closed.emit(LoopClosed(1, 1, 2, 110))  # RV 1 was read at 160: unknown
    learner.loop_closed.emit(LoopClosed(4, 4, 2, 230))  # 230 is at 16.95 m, 20 at 2 m: wrong
    learner.loop_closed.emit(LoopClosed(4, 4, 2, 210))  # 210 at 18.95 m: wrong
    learner.loop_closed.emit(LoopClosed(2, 2, 0, 301))  # 301 at 9.85 m, RV 2 at 9.95 m: right
    learner.neighbourhoods_merged.emit(NeighbourhoodsMerged(1, 3, 1, 3, 390))  # both unknown
    learner.neighbourhoods_merged.emit(NeighbourhoodsMerged(2, 1, 2, 1, 391))  # 1 is all unknown
    learner.neighbourhoods_merged.emit(NeighbourhoodsMerged(0, 4, 0, 4, 392))  # 0 m and 2 m: no
    report = truth.report()
    assert report["loop_closures"] == 6 and report["loop_closures_unjudged"] == 2
    assert report["loop_closures_correct"] == 1
    assert report["loop_closure_precision"] == pytest.approx(1 / 4)
    assert report["merges"] == 3 and report["merges_unjudged"] == 2
    assert report["merge_precision"] == 0.0
    assert truth.members[2] == [2, 1, 3]  # an unjudged merge still merges the members


def test_without_any_pose_every_ground_truth_figure_is_none() -> None:
    truth = ReplayTruth(np.full((300, 3), np.nan), 1.0, math.radians(30.0), 100)
    learner = FakeLearner()
    truth.connect(learner)  # type: ignore[arg-type]
    learner.view_added.emit(ViewAdded(0, 0, 0))
    learner.loop_closed.emit(LoopClosed(0, 0, 1, 200))
    report = truth.report()
    assert report["loop_closures"] == 1 and report["merges"] == 0
    for key in TRUTH_KEYS:
        assert report[key] is None, key
