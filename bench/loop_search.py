"""Benchmark of the loop-closure search as VIEWS grows: 1e3, 1e4 and 1e5 stored views (and
1e6 with ``--sizes 1000,10000,100000,1000000``: about 1 GB and a few minutes to build).

The learner's search (the loop-closure filters in config order, then THC batched over the
survivors, then TR on the best few) runs against atlases of synthetic codes with the shape of
real ones (10 to 40 singular points, bearings over the field of view, ranges over the
workspace, compass readings all around), ten RVs a neighbourhood. It prints the milliseconds
per search (the mean over the queries, after a warm-up in which every stored RV has been a
candidate once, as in a long run) and the bytes held per stored view.
Targets: <= 5 ms a search at 1e5 views and <= 20 ms at 1e6, <= 4096 bytes a view.

Usage::

    .venv/bin/python bench/loop_search.py [--json] [--queries N] [--sizes N,N,...]
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time

import numpy as np

from viewatlas.core.config import load_config
from viewatlas.core.contracts import ALPHABET, Code
from viewatlas.host import PluginHost
from viewatlas.learning.learner import Learner, LearnerOptions
from viewatlas.runs.learn import build_components
from viewatlas.runs.session import Session
from viewatlas.runs.training import collect_pairs
from viewatlas.world.world import load_world

SIZES = (1000, 10000, 100000)


def synthetic_code(rng: np.random.Generator, columns: int) -> Code:
    """A code shaped like a real one of the paper world."""
    n = int(rng.integers(10, 41))
    symbols = "".join(rng.choice(list(ALPHABET), size=n))
    d = np.zeros((n, columns), dtype=np.float32)
    d[:, 0] = np.sort(rng.uniform(-math.pi / 2, math.pi / 2, n))
    d[:, 1] = rng.uniform(3.0, 100.0, n)
    d[:, 2] = d[:, 1]
    d[:, 3] = d[:, 1] * rng.uniform(1.0, 2.0, n)
    d[:, 4:] = rng.uniform(0.0, 3.0, (n, columns - 4))
    return Code(symbols, d, math.pi, 141.4, float(rng.uniform(-math.pi, math.pi)))


def main(argv: list[str] | None = None) -> int:
    """Run the benchmark and print its figures."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.add_argument("--queries", type=int, default=20)
    parser.add_argument(
        "--sizes",
        type=lambda text: tuple(int(n) for n in text.split(",")),
        default=SIZES,
        help="the numbers of stored views, comma-separated (default: 1000,10000,100000)",
    )
    args = parser.parse_args(argv)
    config = load_config(None, ["observers.use=[]"])
    session = Session(config, PluginHost(), load_world("paper"))
    parts = build_components(config, session.host, session.limits, None)
    rng = np.random.default_rng(0)
    parts.memory.train(collect_pairs(session, parts.encoder, 1000, rng))
    columns = parts.encoder.encode(session.sense()).descriptors.shape[1]
    timings: dict[str, float] = {}
    bytes_per_view = 0.0
    for size in args.sizes:
        learner = Learner(
            parts.encoder, parts.heavy_change, parts.memory, parts.filters, LearnerOptions()
        )
        atlas = learner.atlas
        nid = -1
        for i in range(size):
            code = synthetic_code(rng, columns)
            if i % 10 == 0:
                nid, _ = atlas.new_neighbourhood(code, i)
            else:
                atlas.add_view(nid, code, i)
        queries = [synthetic_code(rng, columns) for _ in range(args.queries)]
        # Warm-up to a long run's steady state: the filters and the heavy-change test keep
        # per-RV work (reliability, the bound's index) from the first time an RV is a
        # candidate; here every stored RV has been one once.
        parts.heavy_change.compare_many(queries[0], atlas.views.codes)
        learner.search_loop_closure(queries[0], exclude=nid)
        started = time.perf_counter()
        for q in queries:
            learner.search_loop_closure(q, exclude=nid)
        timings[str(size)] = round(1000.0 * (time.perf_counter() - started) / len(queries), 3)
        bytes_per_view = atlas.views.nbytes() / size
    result = {"ms_per_search": timings, "bytes_per_view": round(bytes_per_view, 1)}
    if args.json:
        print(json.dumps(result))
    else:
        for views, ms in timings.items():
            print(f"{views:>7} views: {ms:8.3f} ms per search")
        print(f"bytes per view: {bytes_per_view:.0f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
