"""Benchmark of ``viewatlas replay`` on a dense laser log beside reading and encoding alone.

It times the full replay of a recorded log (:class:`~viewatlas.runs.replay.ReplayRun`'s
stages: read the log, train the inverse memory on the log's pairs, learn VIEWS and ATLAS), with
the named config ``laser-logs`` unchanged, and beside it, in the same run, the sensing-free
baseline: the replay source's ``scans()`` and the view encoder's ``encode`` of each view, and
nothing else (every replay does at least that much). ``ratio`` is replay scans per second over
baseline scans per second: the share of the per-scan time that reading and encoding take.

The log is the dense raw Intel log (13631 scans at full rate) with its reference trajectory
when ``../shared/data/intel/`` beside the repository holds it, else the 1500-scan cut in
``tests/data/``; ``data`` in the JSON says which (``"full"``, ``"cut"``, or ``"given"`` for
``--log``). The outputs of the run go to a temporary directory; writing them is timed apart
(``seconds.write``) and is not in the scans per second.

Usage::

    .venv/bin/python bench/replay.py [--json] [--quiet] [--log FILE [--reference FILE]]
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from tempfile import mkdtemp
from typing import Any

from tqdm import tqdm

from viewatlas.core.config import Config, load_config
from viewatlas.core.contracts import CommandLimits
from viewatlas.host import PluginHost
from viewatlas.runs.learn import build_components
from viewatlas.runs.replay import NAMED_CONFIG, ReplayRun
from viewatlas.world.protocols import ReplayContext, ReplaySource

ROOT = Path(__file__).resolve().parent.parent
FULL = ROOT.parent / "shared" / "data" / "intel" / "intel-raw.clf.gz"
FULL_REFERENCE = FULL.with_name("intel-raw.reference.txt")
CUT = ROOT / "tests" / "data" / "intel-raw-cut.clf.gz"
CUT_REFERENCE = CUT.with_name("intel-raw-cut.reference.txt")


def config_for(log: Path) -> Config:
    """The config ``viewatlas replay LOG`` uses: ``laser-logs``, ``rosbag`` for a bag."""
    overrides = ["replay.use=rosbag"] if log.is_dir() or log.suffix == ".bag" else []
    return load_config(None, overrides, named=NAMED_CONFIG)


def baseline(
    config: Config, host: PluginHost, log: Path, limits: CommandLimits, progress: bool
) -> dict[str, Any]:
    """Read the log with the replay source and encode each view; nothing else.

    The source and the encoder are built as the replay builds them (the same plugin host,
    plugins, options and limits). Returns the scans and the seconds of reading and of encoding.
    """
    name = config.selected("replay")[0]
    source: ReplaySource = host.build(
        "replay", name, config.plugin_table("replay", name), ReplayContext(log, False)
    )
    encoder = build_components(config, host, limits, None).encoder
    started = time.perf_counter()
    views = [scan.view for scan in tqdm(source.scans(), desc="baseline read", disable=not progress)]
    read = time.perf_counter() - started
    started = time.perf_counter()
    for view in tqdm(views, desc="baseline encode", disable=not progress):
        encoder.encode(view)
    encode = time.perf_counter() - started
    return {"scans": len(views), "read": read, "encode": encode}


def replay(
    config: Config, log: Path, reference: Path | None, progress: bool
) -> tuple[ReplayRun, float]:
    """The full replay into a temporary directory; returns the run and its total seconds."""
    out = Path(mkdtemp(prefix="bench-replay-"))
    run = ReplayRun(config, log, out, reference=reference, progress=progress)
    started = time.perf_counter()
    run.run()
    return run, time.perf_counter() - started


def main(argv: list[str] | None = None) -> int:
    """Run the benchmark and print its figures."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.add_argument("--quiet", action="store_true", help="no progress bars")
    parser.add_argument("--log", type=Path, help="a log to replay instead of the Intel log")
    parser.add_argument("--reference", type=Path, help="the reference trajectory of --log")
    args = parser.parse_args(argv)
    if args.reference is not None and args.log is None:
        parser.error("--reference needs --log")
    if args.log is not None:
        log, reference, data = args.log, args.reference, "given"
    elif FULL.exists() and FULL_REFERENCE.exists():
        log, reference, data = FULL, FULL_REFERENCE, "full"
    else:
        log, reference, data = CUT, CUT_REFERENCE, "cut"
    progress = not args.quiet
    config = config_for(log)
    run, total = replay(config, log, reference, progress)
    base = baseline(config, run.host, log, run.limits, progress)
    stages = {"read": "reading", "train": "training", "learn": "learning"}
    seconds = {short: run.stage_seconds[stage] for short, stage in stages.items()}
    replay_seconds = sum(seconds.values())
    seconds["write"] = total - replay_seconds
    scans = len(run.scans)
    replay_rate = scans / replay_seconds
    base_rate = base["scans"] / (base["read"] + base["encode"])
    report = run.report()
    result = {
        "log": str(log),
        "reference": None if reference is None else str(reference),
        "data": data,
        "scans": scans,
        "scans_per_second": round(replay_rate, 1),
        "baseline_scans_per_second": round(base_rate, 1),
        "ratio": round(replay_rate / base_rate, 4),
        "learn_scans_per_second": round(report["scans_per_second"], 1),
        "seconds": {stage: round(value, 2) for stage, value in seconds.items()},
        "baseline_seconds": {"read": round(base["read"], 2), "encode": round(base["encode"], 2)},
        "views": report["views"],
        "neighbourhoods": report["neighbourhoods_active"],
        "loop_closures": report["loop_closures"],
        "loop_closure_precision": report["loop_closure_precision"],
        "revisit_recall": report["revisit_recall"],
    }
    if args.json:
        print(json.dumps(result))
    else:
        for key, value in result.items():
            print(f"{key:>26}  {value}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
