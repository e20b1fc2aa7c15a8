"""Benchmark of the per-step learning path beside sensing alone, in one run.

On the paper world (181 beams, the default config), it times the learning stage of
``viewatlas learn`` (sense, encode, THC, TR, update of VIEWS and ATLAS per command), after the
memory's training stage, and beside it the same drive with sensing only (the same driver, the
same sensor, no learner). ``ratio`` is learning steps per second over sensing steps per second:
the share of the per-step time that sensing alone would take. Target: ``steps_per_second >=
1000``.

With ``--scaling`` it measures instead how the per-step cost grows with the atlas: one long
drive of the random driver (``--steps``, default 100,000 commands) on the paper world, learnt
as ``viewatlas learn --driver random`` learns it, printing per ``--every`` commands (default
10,000) the steps per second of that stretch, the RVs and neighbourhoods learnt so far and the
resident memory of the process.

Usage::

    .venv/bin/python bench/learn.py [--json] [--laps N] [--quiet]
    .venv/bin/python bench/learn.py --scaling [--steps N] [--every K] [--json] [--quiet]
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import sys
import time
from pathlib import Path
from tempfile import mkdtemp
from typing import Any

from viewatlas.core.config import load_config
from viewatlas.host import PluginHost
from viewatlas.runs.learn import LearnRun
from viewatlas.runs.session import Session
from viewatlas.world.drivers import make_driver
from viewatlas.world.world import load_world


def sensing_only(laps: int) -> tuple[int, float]:
    """Drive ``laps`` laps sensing after every command; return (steps, seconds)."""
    config = load_config(None, ["observers.use=[]", f"driver.laps={laps}"])
    session = Session(config, PluginHost(), load_world(config.data["world"]))
    driver = make_driver(config, session.world, session.simulator, session.limits)
    session.sense()
    steps = 0
    started = time.perf_counter()
    while (command := driver.next_command(session.pose)) is not None:
        session.step(command)
        steps += 1
    return steps, time.perf_counter() - started


def learning(laps: int, progress: bool) -> tuple[int, float, float]:
    """The learning stage of a run of ``laps`` laps; return (steps, seconds, training s)."""
    config = load_config(
        None, ["observers.use=[]", f"driver.laps={laps}", "evaluation.localisation_lap=false"]
    )
    run = LearnRun(config, Path(mkdtemp(prefix="bench-learn-")), progress=progress)
    started = time.perf_counter()
    run.train_memory()
    training = time.perf_counter() - started
    run.learner.start(run.session.sense())
    driver = make_driver(config, run.world, run.session.simulator, run.session.limits)
    steps = 0
    started = time.perf_counter()
    while (command := driver.next_command(run.session.pose)) is not None:
        done, view = run.session.step(command)
        run.learner.process(done.executed, view)
        steps += 1
    return steps, time.perf_counter() - started, training


def resident_mib() -> float:
    """The resident memory of this process now, MiB (``/proc/self/statm``; the peak where
    there is no ``/proc``)."""
    try:
        with open("/proc/self/statm") as f:
            pages = int(f.read().split()[1])
        return pages * os.sysconf("SC_PAGE_SIZE") / 2**20
    except OSError:
        return peak_mib()


def peak_mib() -> float:
    """The peak resident memory of this process so far, MiB (``getrusage``'s ``maxrss``)."""
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return peak / 2**20 if sys.platform == "darwin" else peak / 2**10


def scaling(steps: int, every: int, progress: bool) -> dict[str, Any]:
    """Learn a random drive of ``steps`` commands; measure every ``every`` commands."""
    config = load_config(
        None,
        [
            "observers.use=[]",
            "driver.use=random",
            f"driver.steps={steps}",
            "evaluation.localisation_lap=false",
        ],
    )
    run = LearnRun(config, Path(mkdtemp(prefix="bench-learn-scaling-")), progress=progress)
    started = time.perf_counter()
    run.train_memory()
    training = time.perf_counter() - started
    learner, session = run.learner, run.session
    learner.start(session.sense())
    driver = make_driver(config, run.world, session.simulator, session.limits)
    rows: list[dict[str, Any]] = []
    done = 0
    started, cpu = time.perf_counter(), time.process_time()
    while (command := driver.next_command(session.pose)) is not None:
        executed, view = session.step(command)
        learner.process(executed.executed, view)
        done += 1
        if done % every == 0 or done == steps:
            seconds, cpu_seconds = time.perf_counter() - started, time.process_time() - cpu
            stretch = done - (rows[-1]["steps"] if rows else 0)
            rows.append(
                {
                    "steps": done,
                    "views": len(learner.atlas.views),
                    "neighbourhoods": len(learner.atlas),
                    "steps_per_second": round(stretch / max(seconds, 1e-9), 1),
                    "steps_per_cpu_second": round(stretch / max(cpu_seconds, 1e-9), 1),
                    "rss_mib": round(resident_mib(), 1),
                    "peak_rss_mib": round(peak_mib(), 1),
                }
            )
            if progress:
                print(json.dumps(rows[-1]), file=sys.stderr)
            started, cpu = time.perf_counter(), time.process_time()
    first, last = rows[0], rows[-1]
    return {
        "world": "paper",
        "driver": "random",
        "steps": done,
        "every": every,
        "training_seconds": round(training, 2),
        "rows": rows,
        "last_over_first": round(last["steps_per_cpu_second"] / first["steps_per_cpu_second"], 3),
    }


def main(argv: list[str] | None = None) -> int:
    """Run the benchmark and print its figures."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.add_argument("--laps", type=int, default=5)
    parser.add_argument("--quiet", action="store_true")
    parser.add_argument(
        "--scaling", action="store_true", help="per-step cost and memory over a long random drive"
    )
    parser.add_argument("--steps", type=int, default=100_000, help="--scaling: commands driven")
    parser.add_argument("--every", type=int, default=10_000, help="--scaling: commands a row")
    args = parser.parse_args(argv)
    if args.scaling:
        if args.steps < 1 or args.every < 1:
            parser.error("--steps and --every must be positive")
        table = scaling(args.steps, min(args.every, args.steps), not args.quiet)
        if args.json:
            print(json.dumps(table))
        else:
            columns = list(table["rows"][0])
            print("  ".join(f"{c:>20}" for c in columns))
            for row in table["rows"]:
                print("  ".join(f"{row[c]:>20}" for c in columns))
            print(f"last over first (steps per CPU second): {table['last_over_first']}")
        return 0
    sensing_only(1)  # warm-up: open3d, the plugin host
    s_steps, s_seconds = sensing_only(args.laps)
    l_steps, l_seconds, training = learning(args.laps, not args.quiet)
    result = {
        "world": "paper",
        "laps": args.laps,
        "steps": l_steps,
        "steps_per_second": round(l_steps / l_seconds, 1),
        "sensing_steps_per_second": round(s_steps / s_seconds, 1),
        "ratio": round((l_steps / l_seconds) / (s_steps / s_seconds), 4),
        "training_seconds": round(training, 2),
    }
    if args.json:
        print(json.dumps(result))
    else:
        for key, value in result.items():
            print(f"{key:>26}  {value}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
