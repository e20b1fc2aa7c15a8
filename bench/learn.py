"""Benchmark of the per-step learning path beside sensing alone, in one run.

On the paper world (181 beams, the default config), it times the learning stage of
``viewatlas learn`` (sense, encode, THC, TR, update of VIEWS and ATLAS per command), after the
memory's training stage, and beside it the same drive with sensing only (the same driver, the
same sensor, no learner). ``ratio`` is learning steps per second over sensing steps per second:
the share of the per-step time that sensing alone would take. Target: ``steps_per_second >=
1000``.

Usage::

    .venv/bin/python bench/learn.py [--json] [--laps N] [--quiet]
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from tempfile import mkdtemp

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


def main(argv: list[str] | None = None) -> int:
    """Run the benchmark and print its figures."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.add_argument("--laps", type=int, default=5)
    parser.add_argument("--quiet", action="store_true")
    args = parser.parse_args(argv)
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
