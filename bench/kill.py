"""Kill ``viewatlas learn`` at random moments, resume it, and compare with an uninterrupted run.

For each of ``--kills`` moments drawn (with ``--seed``) uniformly over the length of an
uninterrupted run (with ``--after-training``, over its part after training: learning,
writing, the frozen lap and the images), a run of the same command starts in a folder of
its own and gets SIGKILL at that moment; then ``viewatlas learn --resume FOLDER`` finishes it
(with the same ``--laps``).
The resumed run must end as the uninterrupted one did:

- ``model.json`` and ``stats.csv`` byte for byte;
- ``report.json`` equal but for the wall-clock figures (``stage_seconds``,
  ``steps_per_second``);
- the same files in the folder: no ``checkpoint.json``, no temporary file left.

A kill that comes before the run wrote anything (while Python starts) leaves nothing to
resume; the same command is then run again from the start, and counted apart.

It also starts two runs into one folder at once: the second must be refused (exit status 2,
one sentence) while the first ends normally.

Usage::

    .venv/bin/python bench/kill.py [--kills 20] [--laps 10] [--seed 1] [--after-training]
        [--json] [--set KEY=VALUE ...] [--keep DIR]
"""

from __future__ import annotations

import argparse
import json
import random
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

CHECKPOINT = "checkpoint.json"
WALL_CLOCK = ("stage_seconds", "steps_per_second")
"""The report's figures that measure time, and so differ between any two runs."""


def learn(out: Path, laps: int, sets: list[str], *, resume: bool = False) -> list[str]:
    """The command line of ``viewatlas learn`` into ``out`` (resuming it, or from the start)."""
    argv = [sys.executable, "-m", "viewatlas.cli", "learn", "--quiet", "--laps", str(laps)]
    if resume:
        return [*argv, "--resume", str(out)]
    return [*argv, "--out", str(out), *(a for s in sets for a in ("--set", s))]


def outcome(folder: Path) -> dict[str, Any]:
    """What a finished run left in ``folder``: its files, model, statistics and report."""
    report = json.loads((folder / "report.json").read_text())
    for key in WALL_CLOCK:
        report.pop(key, None)
    return {
        "files": sorted(p.name for p in folder.iterdir()),
        "model": (folder / "model.json").read_bytes(),
        "stats": (folder / "stats.csv").read_bytes(),
        "report": report,
    }


def differences(got: dict[str, Any], want: dict[str, Any]) -> list[str]:
    """The parts of ``got`` that differ from ``want``, by name."""
    return [key for key in want if got[key] != want[key]]


def trained(folder: Path, run: subprocess.Popen[str]) -> float:
    """Wait until the run into ``folder`` has ended training (its first checkpoint is there)
    or has ended; return the time that took."""
    started = time.perf_counter()
    while not (folder / CHECKPOINT).exists() and run.poll() is None:
        time.sleep(0.01)
    return time.perf_counter() - started


def killed_and_resumed(
    folder: Path, moment: float, laps: int, sets: list[str], *, after_training: bool
) -> dict[str, Any]:
    """Start a run into ``folder``, SIGKILL it ``moment`` seconds after its start (or after
    its training ended), resume it."""
    run = subprocess.Popen(learn(folder, laps, sets), stderr=subprocess.PIPE, text=True)
    if after_training:
        trained(folder, run)
    try:
        run.wait(timeout=moment)
        killed = False  # it ended before the moment came
    except subprocess.TimeoutExpired:
        run.send_signal(signal.SIGKILL)
        run.wait()
        killed = True
    assert run.stderr is not None
    run.stderr.close()
    left = sorted(p.name for p in folder.iterdir()) if folder.exists() else []
    # Killed before the run wrote anything (while Python started): there is nothing to
    # resume, and the same command starts again.
    again = learn(folder, laps, sets, resume=bool(left))
    resumed = subprocess.run(again, capture_output=True, text=True)
    return {
        "moment": round(moment, 2),
        "killed": killed,
        "left_by_kill": left,
        "resumed": bool(left),
        "resume_status": resumed.returncode,
        "resume_error": resumed.stderr.strip()[-300:] if resumed.returncode else "",
    }


def concurrent_writer(folder: Path, laps: int, sets: list[str]) -> dict[str, Any]:
    """Two runs into one folder: the second one must be refused while the first runs."""
    first = subprocess.Popen(learn(folder, laps, sets), stderr=subprocess.PIPE, text=True)
    # the first holds the folder from its start; wait until it has written something
    deadline = time.monotonic() + 60
    while not (folder / "config.toml").exists() and time.monotonic() < deadline:
        time.sleep(0.05)
    second = subprocess.run(learn(folder, laps, sets), capture_output=True, text=True)
    first.communicate()
    message = second.stderr.strip()
    return {
        "refused": second.returncode == 2 and "another viewatlas run" in message,
        "second_status": second.returncode,
        "second_message": message,
        "first_status": first.returncode,
    }


def main(argv: list[str] | None = None) -> int:
    """Run the kills; print a table, or one JSON object with ``--json``."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--kills", type=int, default=20)
    parser.add_argument("--laps", type=int, default=10)
    parser.add_argument("--seed", type=int, default=1, help="draws the kill moments")
    parser.add_argument("--set", dest="sets", action="append", default=[], metavar="KEY=VALUE")
    parser.add_argument("--keep", type=Path, help="work in DIR and keep it (default: a tmp dir)")
    parser.add_argument(
        "--after-training",
        action="store_true",
        help="draw the moments over the run after its training (learning, writing, images)",
    )
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args(argv)
    work = args.keep or Path(tempfile.mkdtemp(prefix="viewatlas-kill-"))
    work.mkdir(parents=True, exist_ok=True)
    try:
        reference = work / "uninterrupted"
        shutil.rmtree(reference, ignore_errors=True)
        started = time.perf_counter()
        run = subprocess.Popen(learn(reference, args.laps, args.sets), text=True)
        training = trained(reference, run)
        if run.wait():
            raise SystemExit(f"the uninterrupted run failed with status {run.returncode}")
        length = time.perf_counter() - started
        want = outcome(reference)
        rng = random.Random(args.seed)
        low, high = (0.0, length - training) if args.after_training else (0.3, length)
        moments = sorted(rng.uniform(low, high) for _ in range(args.kills))
        kills = []
        for number, moment in enumerate(moments):
            folder = work / f"kill-{number:02d}"
            shutil.rmtree(folder, ignore_errors=True)
            kill = killed_and_resumed(
                folder, moment, args.laps, args.sets, after_training=args.after_training
            )
            kill["differs"] = (
                differences(outcome(folder), want) if kill["resume_status"] == 0 else ["run"]
            )
            kills.append(kill)
            if not args.json:
                print(
                    f"kill {number + 1:2d} at {moment:5.1f} s: left {len(kill['left_by_kill'])} "
                    f"files, resumed with status {kill['resume_status']}, "
                    f"differs: {', '.join(kill['differs']) or 'nothing'}",
                    file=sys.stderr,
                )
        shutil.rmtree(work / "concurrent", ignore_errors=True)
        concurrent = concurrent_writer(work / "concurrent", args.laps, args.sets)
    finally:
        if args.keep is None:
            shutil.rmtree(work, ignore_errors=True)
    result = {
        "laps": args.laps,
        "sets": args.sets,
        "uninterrupted_seconds": round(length, 2),
        "training_seconds": round(training, 2),
        "moments_after_training": args.after_training,
        "kills": len(kills),
        "killed_before_the_end": sum(k["killed"] for k in kills),
        "killed_before_any_file": sum(not k["resumed"] for k in kills),
        "identical": sum(not k["differs"] for k in kills),
        "stray_files": sum("files" in k["differs"] for k in kills),
        "concurrent_writer_refused": concurrent["refused"],
        "details": kills,
        "concurrent": concurrent,
    }
    if args.json:
        print(json.dumps(result))
    else:
        print(
            f"{result['identical']} of {result['kills']} killed runs ended identical after "
            f"--resume ({result['killed_before_the_end']} killed before the end, "
            f"{result['stray_files']} with stray files); a second writer "
            f"{'was' if result['concurrent_writer_refused'] else 'was NOT'} refused"
        )
    return 0 if result["identical"] == result["kills"] and concurrent["refused"] else 1


if __name__ == "__main__":
    sys.exit(main())
