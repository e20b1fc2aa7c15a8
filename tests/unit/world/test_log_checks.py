"""Degenerate input in a replayed log: each warning of ``viewatlas.world.log_checks`` on a small
crafted CARMEN log, the FLASER bearing evidence of the ``carmen`` reader, and the warnings in
``report.json``."""

from __future__ import annotations

import json
import math
import time
from pathlib import Path

import numpy as np
import pytest

from paths import DATA
from viewatlas.cli import main
from viewatlas.core.contracts import View
from viewatlas.core.errors import ConfigError
from viewatlas.host import PluginHost
from viewatlas.world.log_checks import (
    BEAM_MIN_PAIRS,
    BEAM_OVERTURN,
    LogWarning,
    inspect_scans,
)
from viewatlas.world.pose import Pose
from viewatlas.world.protocols import ReplayContext, Scan
from viewatlas_plugins.carmen import CarmenLog, SampleScan, sample_drive, write_drive

INTEL = DATA / "intel-corrected.log.gz"


def clean_drive(
    scans: int = 20, *, beams: int = 180, convention: str = "half-open"
) -> list[SampleScan]:
    """The sample drive with odometry that is the truth: a log without a defect."""
    drive = sample_drive(scans, beams=beams, convention=convention)
    return [(truth, truth, readings, stamp) for truth, _, readings, stamp in drive]


def read(path: Path, **options: object) -> tuple[list[Scan], CarmenLog]:
    source = PluginHost().build("replay", "carmen", dict(options), ReplayContext(path))
    source = source.component  # the host hands it out behind the slot's contract guard
    assert isinstance(source, CarmenLog)
    return list(source.scans()), source


def check(path: Path, **options: object) -> list[LogWarning]:
    scans, source = read(path, **options)
    return inspect_scans(scans, evidence=source.beam_evidence)


def only(warnings: list[LogWarning], code: str) -> LogWarning:
    found = [w for w in warnings if w.code == code]
    assert len(found) == 1, [w.code for w in warnings]
    return found[0]


def test_a_clean_log_gives_no_warning(tmp_path: Path) -> None:
    path = write_drive(tmp_path / "clean.log", clean_drive())
    assert check(path) == []


def test_the_intel_log_gives_no_warning() -> None:
    # Walls at similar distances, 1 cm readings, stamps that go back 4 times: all sound.
    scans, source = read(INTEL)
    assert inspect_scans(scans, evidence=source.beam_evidence) == []
    evidence = source.beam_evidence
    assert evidence is not None and evidence.picked == "half-open"
    assert evidence.decided_by == "evidence" and evidence.pairs == 200
    assert evidence.margin is not None and evidence.margin > 0.05  # 6.8 % measured


def test_mostly_zero_odometry_warns_with_its_share(tmp_path: Path) -> None:
    # The odometry of the first 15 scans echoes one pose: 14 of the 19 increments are zero.
    drive = clean_drive()
    drive = [(t, drive[0][1] if k < 15 else o, r, s) for k, (t, o, r, s) in enumerate(drive)]
    warning = only(check(write_drive(tmp_path / "zero.log", drive)), "odometry-zero")
    assert f"{14 / 19:.1%}" in warning.message and "(14 of 19)" in warning.message


def test_some_zero_odometry_does_not_warn(tmp_path: Path) -> None:
    drive = clean_drive()
    drive = [(t, drive[0][1] if k < 5 else o, r, s) for k, (t, o, r, s) in enumerate(drive)]
    codes = [w.code for w in check(write_drive(tmp_path / "stops.log", drive))]
    assert "odometry-zero" not in codes


def test_equal_timestamps_warn(tmp_path: Path) -> None:
    drive = [(t, o, r, 1000.0) for t, o, r, _ in clean_drive()]
    warning = only(check(write_drive(tmp_path / "equal.log", drive)), "timestamps-equal")
    assert "all 20 time stamps" in warning.message and "1000.000 s" in warning.message


def test_timestamps_going_backwards_warn(tmp_path: Path) -> None:
    drive = clean_drive()
    stamps = [s for *_, s in drive][::-1]
    drive = [(t, o, r, stamp) for (t, o, r, _), stamp in zip(drive, stamps, strict=True)]
    warning = only(check(write_drive(tmp_path / "back.log", drive)), "timestamps-backwards")
    assert "100.0%" in warning.message and "(19 of 19)" in warning.message


def test_a_stamp_that_goes_back_once_is_jitter(tmp_path: Path) -> None:
    # 1 of 19 steps (5.3 %), as the dense Intel log's 631 of 13630 (4.6 %): no warning.
    drive = clean_drive()
    t, o, r, s = drive[10]
    drive[10] = (t, o, r, s - 0.15)
    assert check(write_drive(tmp_path / "jitter.log", drive)) == []


def test_readings_piled_at_one_value_warn_as_saturation(tmp_path: Path) -> None:
    # A scanner that reads 5.6 m for every beam beyond 5.6 m, below max_range 40.
    drive = [
        (t, o, [5.6 if r > 5.6 else r for r in readings], s) for t, o, readings, s in clean_drive()
    ]
    finite = np.array([r for *_, readings, _ in drive for r in readings])
    finite = finite[np.isfinite(finite) & (finite < 40.0)]
    share = float(np.mean(finite == 5.6))
    assert share > 0.1
    warning = only(check(write_drive(tmp_path / "saturated.log", drive)), "saturation")
    assert "exactly 5.6 m" in warning.message and f"{share:.1%}" in warning.message
    assert "replay.max_range to 5.6" in warning.message
    # Made a no return, the pile is gone.
    assert check(tmp_path / "saturated.log", max_range=5.6) == []


@pytest.mark.parametrize(
    ("beams", "convention"), [(181, "both-ends"), (180, "half-open"), (361, "both-ends")]
)
def test_the_beam_evidence_picks_the_convention_of_the_log(
    tmp_path: Path, beams: int, convention: str
) -> None:
    path = write_drive(tmp_path / "log.log", clean_drive(beams=beams, convention=convention))
    scans, source = read(path)
    evidence = source.beam_evidence
    assert evidence is not None
    assert evidence.picked == convention and evidence.decided_by == "evidence"
    assert evidence.prior == convention  # its spacing is the round 1 or 0.5 degrees
    assert evidence.margin is not None and evidence.margin > 0.5  # 87 % to 93 % measured
    assert evidence.wins == 1.0
    last = math.pi / 2 if convention == "both-ends" else math.pi / 2 - math.pi / beams
    assert scans[0].view.bearings[-1] == pytest.approx(last)
    assert inspect_scans(scans, evidence=evidence) == []


def test_clear_evidence_against_a_round_spacing_reads_it_and_warns(tmp_path: Path) -> None:
    # 180 beams, 180 / 179 degrees apart: the count suggests 1 degree, the scans say otherwise.
    path = write_drive(tmp_path / "odd.log", clean_drive(beams=180, convention="both-ends"))
    scans, source = read(path)
    evidence = source.beam_evidence
    assert evidence is not None and evidence.picked == "both-ends"
    assert evidence.margin is not None and evidence.margin >= BEAM_OVERTURN
    warning = only(inspect_scans(scans, evidence=evidence), "beam-convention")
    assert f"{evidence.margin:.1%} better as both-ends" in warning.message
    assert "read as both-ends" in warning.message
    assert "replay.flaser_convention" in warning.message


def test_too_little_motion_to_decide_warns_and_keeps_the_round_spacing(tmp_path: Path) -> None:
    path = write_drive(tmp_path / "short.log", clean_drive(5, beams=181, convention="both-ends"))
    scans, source = read(path)
    evidence = source.beam_evidence
    assert evidence is not None and evidence.pairs < BEAM_MIN_PAIRS
    assert evidence.picked == "both-ends" and evidence.decided_by == "prior"
    warning = only(inspect_scans(scans, evidence=evidence), "beam-convention")
    assert f"only {evidence.pairs} pairs" in warning.message
    assert "181 beams" in warning.message and "whose spacing is round" in warning.message


def test_a_named_convention_is_used_without_evidence_or_warning(tmp_path: Path) -> None:
    path = write_drive(tmp_path / "log.log", clean_drive(beams=181, convention="both-ends"))
    scans, source = read(path, flaser_convention="half-open")
    evidence = source.beam_evidence
    assert evidence is not None and evidence.decided_by == "option" and evidence.pairs == 0
    assert np.diff(scans[0].view.bearings) == pytest.approx(np.full(180, math.pi / 181))
    assert inspect_scans(scans, evidence=evidence) == []
    with pytest.raises(ConfigError, match="'flaser_convention' must be 'auto'"):
        read(path, flaser_convention="both")


def test_the_checks_cost_little_on_a_dense_log() -> None:
    # The dense Intel log's size: 13631 scans of 180 beams.
    rng = np.random.default_rng(0)
    bearings = np.linspace(-math.pi / 2, math.pi / 2, 180, endpoint=False)
    ranges = np.round(rng.uniform(0.5, 20.0, (13631, 180)), 2)
    scans = [
        Scan(k, f"line {k}", View(r, bearings.copy(), 40.0), (0.05, 0.0, 0.01), Pose(0, 0, 0), k)
        for k, r in enumerate(ranges)
    ]
    started = time.perf_counter()
    assert inspect_scans(scans) == []
    assert time.perf_counter() - started < 1.0  # about 0.1 s measured


def test_replay_prints_the_warnings_and_reports_them(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    drive = [(t, o, r, 1000.0) for t, o, r, _ in clean_drive()]
    log = write_drive(tmp_path / "equal.log", drive)
    out = tmp_path / "out"
    assert main(["replay", str(log), "--out", str(out), "--quiet"]) == 0
    err = capsys.readouterr().err
    warnings = [line for line in err.splitlines() if line.startswith("warning: ")]
    assert len(warnings) == 1 and "all 20 time stamps are equal" in warnings[0]
    report = json.loads((out / "report.json").read_text())
    assert [w["code"] for w in report["warnings"]] == ["timestamps-equal"]
    assert report["warnings"][0]["message"] == warnings[0].removeprefix("warning: ")
    assert report["beam_convention"]["picked"] == "half-open"
    assert report["beam_convention"]["decided_by"] == "evidence"


def test_a_sound_replay_reports_no_warnings(tmp_path: Path) -> None:
    log = write_drive(tmp_path / "clean.log", clean_drive())
    out = tmp_path / "out"
    assert main(["replay", str(log), "--out", str(out), "--quiet"]) == 0
    assert json.loads((out / "report.json").read_text())["warnings"] == []
