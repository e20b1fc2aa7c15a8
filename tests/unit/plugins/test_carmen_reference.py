"""Whether a CARMEN log's scan poses are a reference: the ``carmen`` reader tells a raw log,
whose scan poses only echo the ``ODOM`` line before each scan, from a corrected one, and
``viewatlas replay`` judges nothing by the odometry of a raw log.

The logs are small crafted ones written to ``tmp_path`` (with the ``FLASER`` and ``ODOM`` line
helpers of ``test_replay.py``), the dense raw Intel cut and the corrected Intel log of
``tests/data/`` (``tests/data/README.md``).
"""

from __future__ import annotations

import gzip
import json
import math
from collections.abc import Sequence
from pathlib import Path

import pytest

from paths import DATA
from viewatlas.cli import main
from viewatlas.host import PluginHost
from viewatlas.world.protocols import ReplayContext, Scan
from viewatlas_plugins.carmen import CarmenLog

INTEL_RAW = DATA / "intel-raw-cut.clf.gz"
INTEL_CORRECTED = DATA / "intel-corrected.log.gz"
FREIBURG_RAW = DATA / "freiburg-079-raw-cut.clf.gz"

Pose3 = tuple[float, float, float]


def flaser(readings: Sequence[float], pose: Pose3, stamp: float) -> str:
    """A FLASER line whose two pose triples (reference and odometry) are both ``pose``."""
    x, y, t = pose
    values = " ".join(f"{r:g}" for r in readings)
    return f"FLASER {len(readings)} {values} {x} {y} {t} {x} {y} {t} {stamp} host {stamp}"


def odom(pose: Pose3, stamp: float) -> str:
    return f"ODOM {pose[0]} {pose[1]} {pose[2]} 0 0 0 {stamp} host {stamp}"


def pose_at(k: int) -> Pose3:
    """Scan ``k``'s pose: 0.1 m a scan along a slow left arc (never round numbers)."""
    return (1.25 + 0.1 * k, 0.5 + 0.01 * k * k, 0.3 + 0.02 * k)


def readings_at(k: int) -> list[float]:
    return [round(3.0 + 0.37 * j - 0.05 * k, 3) for j in range(8)]


def write_log(path: Path, lines: list[str]) -> Path:
    path.write_text("# a crafted CARMEN log\n" + "\n".join(lines) + "\n", encoding="utf-8")
    return path


def raw_log(path: Path, scans: int = 40, *, astray: Sequence[int] = ()) -> Path:
    """A raw log: before each FLASER, an ODOM line with exactly its pose (the scans in
    ``astray`` follow an ODOM line 2 cm off instead)."""
    lines = []
    for k in range(scans):
        pose, stamp = pose_at(k), 100.0 + 0.2 * k
        x, y, t = pose
        before = (x + 0.02, y, t) if k in astray else pose
        lines += [odom(before, stamp - 0.05), flaser(readings_at(k), pose, stamp)]
    return write_log(path, lines)


def corrected_log(path: Path, scans: int = 40) -> Path:
    """A corrected-like log: the ODOM lines between scans are the raw odometry, the FLASER
    poses the corrected ones, which differ from it by a growing drift."""
    lines = []
    for k in range(scans):
        x, y, t = pose_at(k)
        stamp = 100.0 + 0.2 * k
        raw = (x + 0.003 * k, y - 0.002 * k, t + 0.001 * k)
        lines += [odom(raw, stamp - 0.05), flaser(readings_at(k), (x, y, t), stamp)]
    return write_log(path, lines)


def source(path: Path, **options: object) -> CarmenLog:
    built = PluginHost().build("replay", "carmen", dict(options), ReplayContext(path, False))
    built = built.component  # the host hands it out behind the slot's contract guard
    assert isinstance(built, CarmenLog)
    return built


def read(path: Path, **options: object) -> tuple[CarmenLog, list[Scan]]:
    """The source and every scan of the log; ``has_reference`` is checked to be decided by
    the time the first scan is given."""
    log = source(path, **options)
    scans = log.scans()
    first = next(scans)
    decided = log.has_reference
    rest = list(scans)
    assert log.has_reference is decided  # it does not change while the scans are read
    return log, [first, *rest]


# -- crafted logs --------------------------------------------------------------------------------


def test_a_raw_log_has_no_reference(tmp_path: Path) -> None:
    log, scans = read(raw_log(tmp_path / "raw.log"))
    assert log.has_reference is False
    assert len(scans) == 40
    assert all(s.reference is None for s in scans)
    # the odometry is still the commands: the increments between the echoed poses
    assert scans[0].odometry == (0.0, 0.0, 0.0)
    dx, dy, dt = scans[5].odometry
    assert math.hypot(dx, dy) == pytest.approx(math.dist(pose_at(4)[:2], pose_at(5)[:2]))
    assert dt == pytest.approx(0.02)


def test_a_corrected_log_keeps_its_reference(tmp_path: Path) -> None:
    log, scans = read(corrected_log(tmp_path / "corrected.log"))
    assert log.has_reference is True
    for k, s in enumerate(scans):
        assert s.reference is not None
        assert (s.reference.x, s.reference.y, s.reference.heading) == pytest.approx(pose_at(k))


def test_a_log_without_odom_lines_keeps_its_scan_poses(tmp_path: Path) -> None:
    # nothing to echo: the scan poses are all the log has, and they are kept
    lines = [flaser(readings_at(k), pose_at(k), 100.0 + 0.2 * k) for k in range(30)]
    log, scans = read(write_log(tmp_path / "flaser-only.log", lines))
    assert log.has_reference is True
    assert all(s.reference is not None for s in scans)


def test_a_stray_odom_line_does_not_make_a_raw_log_corrected(tmp_path: Path) -> None:
    log, scans = read(raw_log(tmp_path / "raw.log", astray=[17]))
    assert log.has_reference is False and all(s.reference is None for s in scans)
    # ... but when many scans' poses differ from their ODOM line, they are a reference
    log, scans = read(raw_log(tmp_path / "half.log", astray=range(0, 40, 2)))
    assert log.has_reference is True and all(s.reference is not None for s in scans)


def test_a_raw_log_is_raw_with_either_flaser_convention(tmp_path: Path) -> None:
    path = raw_log(tmp_path / "raw.log")
    for convention in ("half-open", "both-ends"):
        log, scans = read(path, flaser_convention=convention)
        assert log.has_reference is False and all(s.reference is None for s in scans)
    corrected = corrected_log(tmp_path / "corrected.log")
    log, _ = read(corrected, flaser_convention="half-open")
    assert log.has_reference is True


def test_a_gzipped_raw_log_is_raw(tmp_path: Path) -> None:
    plain = raw_log(tmp_path / "raw.log")
    packed = tmp_path / "raw.log.gz"
    packed.write_bytes(gzip.compress(plain.read_bytes()))
    log, scans = read(packed)
    assert log.has_reference is False and all(s.reference is None for s in scans)


def test_scans_without_an_odom_line_before_them_do_not_count_against_raw(tmp_path: Path) -> None:
    # a raw log whose laser runs twice as fast as its odometry: every other scan follows an
    # ODOM line, and each of those echoes it exactly
    lines = []
    for k in range(40):
        pose, stamp = pose_at(k), 100.0 + 0.2 * k
        if k % 2 == 0:
            lines.append(odom(pose, stamp - 0.05))
        lines.append(flaser(readings_at(k), pose, stamp))
    log, _ = read(write_log(tmp_path / "fast-laser.log", lines))
    assert log.has_reference is False


# -- the logs of tests/data ---------------------------------------------------------------------


def test_the_dense_raw_intel_cut_has_no_reference() -> None:
    log, scans = read(INTEL_RAW)
    assert log.has_reference is False
    assert len(scans) == 1500 and all(s.reference is None for s in scans)


def test_the_corrected_intel_log_has_its_reference() -> None:
    log, scans = read(INTEL_CORRECTED)
    assert log.has_reference is True
    assert len(scans) == 910 and all(s.reference is not None for s in scans)


@pytest.mark.xfail(
    strict=True,
    reason="a known limit: the Freiburg 079 raw cut's FLASER poses are its odometry "
    "interpolated at the scan time, never equal to the ODOM line before, so the echo test "
    "cannot tell it from a corrected log (give --reference FILE)",
)
def test_the_dense_raw_freiburg_cut_has_no_reference() -> None:
    log, _ = read(FREIBURG_RAW)
    assert log.has_reference is False


# -- viewatlas replay of a raw log --------------------------------------------------------------


def cut(log: Path, out: Path, scans: int) -> Path:
    """The first ``scans`` scans of ``log`` (its header comments, and every ODOM line up to
    the last kept scan), as a plain log."""
    kept: list[str] = []
    count = 0
    with gzip.open(log, "rt", encoding="utf-8") as text:
        for line in text:
            kept.append(line)
            count += line.startswith("FLASER ")
            if count == scans:
                break
    out.write_text("".join(kept), encoding="utf-8")
    return out


def test_replay_of_a_raw_log_without_reference_judges_nothing(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    log = cut(INTEL_RAW, tmp_path / "intel-raw-300.clf", 300)
    out = tmp_path / "out"
    assert main(["replay", str(log), "--out", str(out), "--quiet"]) == 0
    captured = capsys.readouterr()
    notes = [line for line in captured.err.splitlines() if line.startswith("note: ")]
    assert len(notes) == 1 and "has no reference poses" in notes[0]
    assert str(log) in notes[0] and "--reference FILE" in notes[0]
    assert "note:" not in captured.out
    report = json.loads((out / "report.json").read_text())
    assert report["scans"] == 300
    assert report["reference"] is None
    assert report["loop_closure_precision"] is None
    assert report["merge_precision"] is None and report["revisit_recall"] is None
