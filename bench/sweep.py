"""Benchmark of ``viewatlas sweep``: cells per minute with 1 and with 2 workers, in one run.

The same 8-cell sweep (the paper and office worlds x seeds 1 and 2 x two heavy-change
thresholds, one lap each, the default training) runs on a ``LocalCluster`` of 1 worker, then
of 2, each into a fresh temporary folder. ``ratio`` is the cells per minute with 2 workers
over those with 1 (target >= 1.7 on this 2-core machine). The **scheduling overhead** is what
the sweep spends beyond its cells' own run time (each cell's command, timed by its worker):
``(wall seconds x workers - sum of cell seconds) / cells``, per cell and as a share of the mean
cell's own time (target under 5 %). It is given twice: with the cluster's start (``overhead_*``)
and without it (``scheduling_*``: submitting each cell, shipping its files back, writing the
tables after each cell, and the workers idle at the end), since starting the workers is paid
once per sweep, not per cell.

Usage::

    .venv/bin/python bench/sweep.py [--json] [--cells-laps N]
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from tempfile import mkdtemp

from viewatlas.runs.sweep import Sweep

SPEC = """
job = "learn"
args = {{ laps = {laps} }}
worlds = ["paper", "office"]
seeds = [1, 2]
[[grid]]
name = "threshold-1.5"
set = {{ "heavy_change.threshold" = 1.5, "evaluation.localisation_lap" = false }}
[[grid]]
name = "threshold-2.5"
set = {{ "heavy_change.threshold" = 2.5, "evaluation.localisation_lap" = false }}
"""


def timed_sweep(spec: Path, workers: int) -> dict[str, float]:
    """Run the sweep on ``workers`` local workers; its wall time and its cells' own time."""
    out = Path(mkdtemp(prefix=f"bench-sweep-{workers}-"))
    sweep = Sweep(spec, out, workers=workers, progress=False)
    started = time.perf_counter()
    sweep.run()
    wall = time.perf_counter() - started
    outcomes = list(sweep.outcomes.values())
    if any(o.status != "done" for o in outcomes):
        failed = next(o for o in outcomes if o.status != "done")
        raise SystemExit(f"bench/sweep.py: cell {failed.cell.name} failed: {failed.error}")
    cell_seconds = sum(o.seconds for o in outcomes)
    cells = len(outcomes)
    overhead = (wall * workers - cell_seconds) / cells
    scheduling = ((wall - sweep.cluster_seconds) * workers - cell_seconds) / cells
    mean = cell_seconds / cells
    return {
        "cells": cells,
        "wall_seconds": round(wall, 2),
        "cells_per_minute": round(60.0 * cells / wall, 2),
        "mean_cell_seconds": round(cell_seconds / cells, 2),
        "cluster_start_seconds": round(sweep.cluster_seconds, 2),
        "overhead_seconds_per_cell": round(overhead, 3),
        "overhead_share": round(overhead / mean, 4),
        "scheduling_seconds_per_cell": round(scheduling, 3),
        "scheduling_share": round(scheduling / mean, 4),
    }


def main(argv: list[str] | None = None) -> int:
    """Run the benchmark and print its figures."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.add_argument("--cells-laps", type=int, default=1, help="laps of each cell (1)")
    args = parser.parse_args(argv)
    folder = Path(mkdtemp(prefix="bench-sweep-spec-"))
    spec = folder / "bench.toml"
    spec.write_text(SPEC.format(laps=args.cells_laps), encoding="utf-8")
    one = timed_sweep(spec, 1)
    two = timed_sweep(spec, 2)
    result = {
        "cells": one["cells"],
        "one_worker": one,
        "two_workers": two,
        "ratio": round(two["cells_per_minute"] / one["cells_per_minute"], 3),
    }
    if args.json:
        print(json.dumps(result))
    else:
        for key, value in result.items():
            print(f"{key:>12}  {value}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
