"""Checkpoints: a ``learn`` killed at any moment resumes to the run it would have been.

``bench/kill.py`` does this at 20 random moments of a 10-lap run; these tests kill at the
moments that matter (in training, and between two laps) on a short run.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path

import pytest

from viewatlas.cli import main
from viewatlas.core.folders import output_folder
from viewatlas.learning.model import CHECKPOINT_FILE, MODEL_FILE, load_model

LAPS = ["--laps", "3"]
FAST = ["--set", "training.pairs=400", "--set", "training.held_out=100", "--quiet"]
WALL_CLOCK = ("stage_seconds", "steps_per_second")


def outcome(folder: Path) -> dict[str, object]:
    """What a finished run left: its files, model, statistics, and report but for times."""
    report = json.loads((folder / "report.json").read_text())
    for key in WALL_CLOCK:
        report.pop(key)
    return {
        "files": sorted(p.name for p in folder.iterdir()),
        "model": (folder / MODEL_FILE).read_bytes(),
        "stats": (folder / "stats.csv").read_bytes(),
        "report": report,
    }


@pytest.fixture(scope="module")
def uninterrupted(tmp_path_factory: pytest.TempPathFactory) -> dict[str, object]:
    out = tmp_path_factory.mktemp("whole")
    assert main(["learn", "--out", str(out), *LAPS, *FAST]) == 0
    return outcome(out)


# A checkpoint at every lap, however short: these laps take a tenth of a second.
EVERY_LAP = (
    "import sys; import viewatlas.runs.learn as learn; learn.CHECKPOINT_MIN_SECONDS = 0.0; "
    "from viewatlas.cli import main; sys.exit(main(sys.argv[1:]))"
)


def kill_when(out: Path, ready: Callable[[], bool]) -> None:
    """Start ``learn`` into ``out`` (a checkpoint every lap) and SIGKILL it as soon as
    ``ready()`` holds."""
    argv = [sys.executable, "-c", EVERY_LAP, "learn", "--out", str(out), *LAPS, *FAST]
    run = subprocess.Popen(argv, stderr=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + 120
        while not ready():
            assert run.poll() is None, "the run ended before the moment of the kill"
            assert time.monotonic() < deadline
            time.sleep(0.01)
        os.kill(run.pid, signal.SIGKILL)
    finally:
        run.wait()


def laps_checkpointed(out: Path) -> int:
    """The laps the checkpoint in ``out`` holds (0 when there is none, or it is the first)."""
    try:
        model = load_model(out / CHECKPOINT_FILE)
    except Exception:  # not written yet
        return 0
    return len(model.run["statistics"]["laps"])


def test_a_run_killed_between_laps_resumes_to_the_uninterrupted_run(
    tmp_path: Path, uninterrupted: dict[str, object]
) -> None:
    out = tmp_path / "killed"
    kill_when(out, lambda: laps_checkpointed(out) >= 1)
    assert (out / CHECKPOINT_FILE).exists() and not (out / MODEL_FILE).exists()
    assert main(["learn", "--resume", str(out), *LAPS, "--quiet"]) == 0
    assert outcome(out) == uninterrupted  # no checkpoint.json or temporary left either


def test_a_run_killed_in_training_starts_again_with_its_recorded_config(
    tmp_path: Path, uninterrupted: dict[str, object]
) -> None:
    out = tmp_path / "killed"
    kill_when(out, lambda: (out / "config.toml").exists())
    assert not (out / CHECKPOINT_FILE).exists()
    # the training options were given by --set to the killed run only: config.toml keeps them
    assert main(["learn", "--resume", str(out), *LAPS, "--quiet"]) == 0
    assert outcome(out) == uninterrupted


def test_a_resume_that_fails_leaves_the_model_it_was_given(tmp_path: Path) -> None:
    out = tmp_path / "run"
    assert main(["learn", "--out", str(out), "--laps", "1", *FAST]) == 0
    data = json.loads((out / MODEL_FILE).read_text())
    data["run"]["steps"] = -5
    (out / MODEL_FILE).write_text(json.dumps(data))
    before = (out / MODEL_FILE).read_bytes()
    result = subprocess.run(
        [sys.executable, "-m", "viewatlas.cli", "learn", "--resume", str(out), "--quiet"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert result.returncode == 2 and "Traceback" not in result.stderr
    assert "steps" in result.stderr
    assert (out / MODEL_FILE).read_bytes() == before


def test_a_second_writer_into_the_same_folder_is_refused(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    with output_folder(tmp_path):
        assert main(["learn", "--out", str(tmp_path), "--laps", "1", *FAST]) == 2
    message = capsys.readouterr().err.strip()
    assert "another viewatlas run is writing into" in message
    assert len(message.splitlines()) == 1
    assert list(tmp_path.iterdir()) == []  # the refused run wrote nothing


def test_the_next_run_removes_what_a_killed_write_left(tmp_path: Path) -> None:
    stale = [tmp_path / ".model.k3j9x_2a.tmp.json", tmp_path / ".supervisor.0a1b2c3d.tmp.png"]
    kept = tmp_path / ".notes.tmp"  # not a name atomic writes give
    for path in [*stale, kept]:
        path.write_bytes(b"")
    assert main(["learn", "--out", str(tmp_path), "--laps", "1", *FAST]) == 0
    assert not any(path.exists() for path in stale)
    assert kept.exists()


def test_the_folder_module_examples_hold() -> None:
    import doctest

    from viewatlas.core import folders

    result = doctest.testmod(folders)
    assert result.attempted and not result.failed


CUT = Path(__file__).resolve().parents[1] / "data" / "intel-raw-cut.clf.gz"
REPLAY = [
    str(CUT),
    "--reference",
    str(CUT.with_name("intel-raw-cut.reference.txt")),
    "--quiet",
    "--set",
    "recorded.checkpoint_scans=300",
]


def replayed(folder: Path) -> dict[str, object]:
    """What a finished replay left: its files, model, statistics, candidates and report."""
    report = json.loads((folder / "report.json").read_text())
    for key in ("stage_seconds", "scans_per_second"):
        report.pop(key)
    return {
        "files": sorted(p.name for p in folder.iterdir()),
        **{name: (folder / name).read_bytes() for name in (MODEL_FILE, "stats.csv")},
        "closures": (folder / "closures.csv").read_bytes(),
        "report": report,
    }


def test_a_replay_killed_after_a_checkpoint_resumes_to_the_uninterrupted_replay(
    tmp_path: Path,
) -> None:
    whole, killed = tmp_path / "whole", tmp_path / "killed"
    assert main(["replay", *REPLAY, "--out", str(whole)]) == 0

    def scans_checkpointed() -> int:
        try:
            return int(load_model(killed / CHECKPOINT_FILE).run["steps"])
        except Exception:  # not written yet
            return 0

    argv = [sys.executable, "-m", "viewatlas.cli", "replay", *REPLAY, "--out", str(killed)]
    run = subprocess.Popen(argv, stderr=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + 120
        while scans_checkpointed() < 600:
            assert run.poll() is None and time.monotonic() < deadline
            time.sleep(0.01)
        os.kill(run.pid, signal.SIGKILL)
    finally:
        run.wait()
    assert main(["replay", str(CUT), "--resume", str(killed), "--quiet"]) == 0
    assert replayed(killed) == replayed(whole)


def test_resuming_a_replay_of_another_log_is_one_sentence(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["learn", "--out", str(tmp_path), "--laps", "1", *FAST]) == 0
    assert main(["replay", str(CUT), "--resume", str(tmp_path), "--quiet"]) == 2
    assert "not a replay's" in capsys.readouterr().err
