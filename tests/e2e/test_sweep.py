"""``viewatlas sweep``: a job over worlds x seeds x configs on Dask, each cell the single
command, with nothing lost on a kill and nothing repeated on a rerun."""

from __future__ import annotations

import csv
import json
import os
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import cv2
import pytest

from viewatlas.cli import main
from viewatlas.runs.sweep import CELL_RECORD, read_results

# 1 lap each, a small training set and no localisation lap: a cell takes a few seconds.
FAST = '{ "training.pairs" = 300, "training.held_out" = 50, "evaluation.localisation_lap" = false }'
SPEC = f"""
job = "learn"
args = {{ laps = 1 }}
worlds = ["paper", "office"]
seeds = [1, 2]
[[grid]]
name = "default"
set = {FAST}
[[grid]]
name = "strict"
set = {FAST[:-2]}, "learner.closure_max_score" = 0.8 }}
"""


def write_spec(folder: Path, text: str, name: str = "spec.toml") -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / name
    path.write_text(text, encoding="utf-8")
    return path


def sweep(spec: Path, out: Path, *extra: str) -> int:
    return main(["sweep", str(spec), "--out", str(out), "--quiet", *extra])


@pytest.fixture(scope="module")
def swept(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The 8-cell sweep, uninterrupted, on a 2-worker LocalCluster."""
    folder = tmp_path_factory.mktemp("sweep")
    spec = write_spec(folder, SPEC)
    out = folder / "out"
    assert sweep(spec, out, "--workers", "2") == 0
    return out


def rows(out: Path) -> list[dict[str, str]]:
    return read_results(out / "results.csv", timing=False)


def test_a_sweep_runs_every_cell_and_writes_the_tables_and_the_figure(swept: Path) -> None:
    results = rows(swept)
    assert [r["cell"] for r in results] == [
        f"{w}-{s}-{g}" for w in ("paper", "office") for s in (1, 2) for g in ("default", "strict")
    ]
    assert {r["status"] for r in results} == {"done"}
    assert {r["world"] for r in results} == {"paper", "office"}
    assert all(int(r["laps"]) == 1 and int(r["views"]) > 10 for r in results)
    timed = read_results(swept / "results.csv")
    assert all(float(r["seconds"]) > 0 and float(r["stage_seconds.learning"]) > 0 for r in timed)
    with (swept / "summary.csv").open() as stream:
        summary = list(csv.DictReader(stream))
    views = [r for r in summary if r["metric"] == "views"]
    # per (world, grid) over the 2 seeds, and per grid over every world ("*")
    assert {(r["world"], r["grid"], r["n"]) for r in views} == {
        *((w, g, "2") for w in ("paper", "office") for g in ("default", "strict")),
        ("*", "default", "4"),
        ("*", "strict", "4"),
    }
    image = cv2.imread(str(swept / "sweep.png"))
    assert image is not None and image.std() > 5
    info = json.loads((swept / "sweep.json").read_text())
    assert info["job"] == "learn" and info["cells"] == 8 and "[[grid]]" in info["spec_text"]


def test_a_cell_gives_what_the_single_command_gives(swept: Path, tmp_path: Path) -> None:
    cell = swept / "cells" / "office-2-strict"
    record = json.loads((cell / CELL_RECORD).read_text())
    argv = record["argv"][1:]
    assert argv[:5] == ["learn", "--world", "office", "--seed", "2"]
    assert "learner.closure_max_score=0.8" in argv
    single = tmp_path / "single"
    assert main([*argv, "--out", str(single), "--quiet"]) == 0
    assert (single / "model.json").read_bytes() == (cell / "model.json").read_bytes()
    for name in ("config.toml", "stats.csv"):
        assert (single / name).read_text() == (cell / name).read_text(), name
    mine, theirs = (json.loads((d / "report.json").read_text()) for d in (single, cell))
    for key in ("stage_seconds", "steps_per_second"):
        mine.pop(key), theirs.pop(key)
    assert mine == theirs
    assert json.loads((cell / "run.json").read_text())["seed"] == 2


def test_running_it_again_repeats_nothing_and_a_changed_spec_reruns_only_its_cells(
    swept: Path, tmp_path: Path
) -> None:
    out = tmp_path / "out"
    subprocess.run(["cp", "-r", str(swept), str(out)], check=True)
    spec = write_spec(tmp_path, SPEC)
    before = {p.parent.name: p.stat().st_mtime_ns for p in out.glob(f"cells/*/{CELL_RECORD}")}
    assert sweep(spec, out) == 0  # no cell to run: no cluster is even started
    after = {p.parent.name: p.stat().st_mtime_ns for p in out.glob(f"cells/*/{CELL_RECORD}")}
    assert after == before
    changed = write_spec(tmp_path, SPEC.replace("= 0.8", "= 0.7"))
    assert sweep(changed, out, "--workers", "2") == 0
    rerun = {
        p.parent.name
        for p in out.glob(f"cells/*/{CELL_RECORD}")
        if p.stat().st_mtime_ns != before[p.parent.name]
    }
    assert rerun == {f"{w}-{s}-strict" for w in ("paper", "office") for s in (1, 2)}


def test_a_failing_cell_records_its_sentence_and_the_sweep_goes_on(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    spec = write_spec(
        tmp_path,
        f"""
job = "learn"
args = {{ laps = 1 }}
worlds = ["paper"]
[[grid]]
name = "fine"
set = {FAST}
[[grid]]
name = "typo"
set = {{ "learner.closure_max_scroe" = 0.8 }}
""",
    )
    out = tmp_path / "out"
    assert main(["sweep", str(spec), "--out", str(out), "--workers", "2", "--quiet"]) == 1
    results = {r["cell"]: r for r in rows(out)}
    assert results["paper-fine"]["status"] == "done"
    typo = results["paper-typo"]
    assert typo["status"] == "failed"
    assert typo["error"] == "unknown config key 'learner.closure_max_scroe' given with --set."
    record = json.loads((out / "cells" / "paper-typo" / CELL_RECORD).read_text())
    assert record["exit"] == 2


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ('job = "learnn"', "job is invalid"),
        (
            'job = "learn"\nworld = ["paper"]',
            "unknown key 'world' in the sweep spec; did you mean 'worlds'?",
        ),
        (
            'job = "learn"\nworlds = ["nowhere.toml"]',
            "world 'nowhere.toml' is neither an embedded world",
        ),
        ('job = "learn"\nargs = { out = "x" }', "args.out is set by the sweep itself"),
        (
            'job = "learn"\n[[grid]]\nname = "a"\n[[grid]]\nname = "a"',
            "grid name 'a' is used twice",
        ),
        ('job = "replay"', "a replay sweep needs logs"),
        (
            'job = "learn"\nworlds = [{ random = { seeds = [3, 1] } }]',
            "worlds entry 0: random.seeds must be [FIRST, LAST] with 0 <= FIRST <= LAST, "
            "not [3, 1].",
        ),
        ("job = ", "is not valid TOML"),
    ],
)
def test_a_bad_spec_is_one_sentence_and_exit_2(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], text: str, message: str
) -> None:
    spec = write_spec(tmp_path, text)
    assert sweep(spec, tmp_path / "out") == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("viewatlas: error: ") and message in err, err
    assert len(err.splitlines()) == 1


def _results_without_timing(out: Path) -> list[dict[str, str]]:
    return rows(out)


def test_a_sweep_killed_midway_goes_on_where_it_stopped(swept: Path, tmp_path: Path) -> None:
    spec = write_spec(tmp_path, SPEC)
    out = tmp_path / "out"
    command = [sys.executable, "-m", "viewatlas", "sweep", str(spec), "--out", str(out)]
    command += ["--workers", "2", "--quiet"]
    proc = subprocess.Popen(command, start_new_session=True, stderr=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + 240
        while len(list(out.glob(f"cells/*/{CELL_RECORD}"))) < 2:
            assert proc.poll() is None, "the sweep ended before it could be killed"
            assert time.monotonic() < deadline
            time.sleep(0.2)
    finally:
        os.killpg(proc.pid, signal.SIGKILL)  # the sweep, its cluster and its cells
        proc.wait()
    finished = len(list(out.glob(f"cells/*/{CELL_RECORD}")))
    assert 2 <= finished < 8
    assert len(rows(out)) >= 2  # the table of the finished cells is whole
    assert sweep(spec, out, "--workers", "2") == 0
    assert rows(out) == rows(swept)


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port: int = s.getsockname()[1]
    return port


@pytest.fixture
def scheduler() -> Iterator[str]:
    """A Dask scheduler and two workers started as subprocesses on the loopback address."""
    address = f"tcp://127.0.0.1:{_free_port()}"
    bin_dir = Path(sys.executable).parent
    procs = [
        subprocess.Popen(
            [
                str(bin_dir / "dask"),
                "scheduler",
                "--host",
                "127.0.0.1",
                "--port",
                address.rsplit(":", 1)[1],
                "--no-dashboard",
            ],
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
            start_new_session=True,
        )
    ]
    for _ in range(2):
        procs.append(
            subprocess.Popen(
                [str(bin_dir / "dask"), "worker", address, "--nthreads", "1", "--no-dashboard"],
                stdout=subprocess.DEVNULL,
                stderr=subprocess.DEVNULL,
                start_new_session=True,
            )
        )
    try:
        from distributed import Client

        with Client(address, timeout="60s") as client:
            client.wait_for_workers(2, timeout=60)
        yield address
    finally:
        for proc in procs:
            os.killpg(proc.pid, signal.SIGTERM)
        for proc in procs:
            proc.wait(timeout=30)


def test_a_sweep_runs_on_a_running_cluster(swept: Path, tmp_path: Path, scheduler: str) -> None:
    spec = write_spec(tmp_path, SPEC.replace('"paper", "office"', '"office"'))
    out = tmp_path / "out"
    assert sweep(spec, out, "--scheduler", scheduler) == 0
    office = [r for r in rows(swept) if r["world"] == "office"]
    assert rows(out) == office
    info = json.loads((out / "sweep.json").read_text())
    assert info["cluster"] == scheduler


def test_an_unreachable_scheduler_is_one_sentence(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    spec = write_spec(tmp_path, SPEC)
    port = _free_port()
    assert sweep(spec, tmp_path / "out", "--scheduler", f"tcp://127.0.0.1:{port}") == 2
    err = capsys.readouterr().err
    assert f"cannot reach the Dask scheduler at tcp://127.0.0.1:{port}" in err
