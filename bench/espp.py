"""Benchmark of espp: the baseline Dijkstra against the dynamic programme over T, in one run.

On synthetic atlases with the structure of learned ones (:mod:`viewatlas.testing.atlases`:
neighbourhoods of 3 to 10 RVs in directed chains, joined by links laid out like the corridors
and rooms of a building, grouped into regions by Louvain) of 1e3, 1e4 and 1e5 RVs, it builds
:class:`~viewatlas.learning.espp.BorderTables` and times the same random queries with both
solvers, path reconstruction included: a third RV -> RV, a third neighbourhood ->
neighbourhood, a third region -> RV. The two solvers alternate query by query, so a load on
the machine weighs on both alike. Every answer is checked: the same cost (or both no route),
and each path a path of G from a source to a target whose weights sum to the cost; a
disagreement exits with status 1. Targets at 1e5 RVs: ``dp_ms <= 1`` and ``speedup >= 100``.
The tables' build time and memory are reported beside the query times: ``table_mb``, what the
tables hold (their arrays' ``nbytes``, the fingerprints and the RV index), and
``build_peak_mb``, tracemalloc's peak during a second build (numpy's allocations are traced;
the arrays numba allocates are not, and are counted in ``table_mb``). ``compile_s`` is the time
the first tables and query on a tiny graph took, before anything is timed: loading the
compiled searches from numba's cache, or compiling them when the cache is cold.

Usage::

    .venv/bin/python bench/espp.py [--json] [--queries N] [--sizes 1000,10000,100000]
                                   [--seed S] [--layout building|lattice] [--resolution R]
                                   [--quiet]
"""

from __future__ import annotations

import argparse
import itertools
import json
import random
import sys
import time
import tracemalloc
from collections.abc import Collection
from typing import Any

import networkx as nx
from tqdm import tqdm

from viewatlas.learning.espp import BorderTables, Route, espp_baseline
from viewatlas.testing.atlases import DEFAULT_RESOLUTION, LAYOUTS, SyntheticAtlas, synthetic_atlas

TARGET_SPEEDUP = 100.0
"""The speed-up the dynamic programme should reach at 1e5 RVs."""
TARGET_MS = 1.0
"""The time a query of the dynamic programme should take at 1e5 RVs."""

Query = tuple[list[int], list[int]]


def make_queries(atlas: SyntheticAtlas, count: int, rng: random.Random) -> list[Query]:
    """``count`` queries cycling through RV -> RV, neighbourhood -> neighbourhood and
    region -> RV."""
    views = sorted(atlas.graph)
    hoods = [sorted(h) for _, h in sorted(atlas.neighbourhoods().items())]
    regions = [sorted(r) for _, r in sorted(atlas.regions.items())]
    out: list[Query] = []
    for i in range(count):
        if i % 3 == 0:
            out.append(([rng.choice(views)], [rng.choice(views)]))
        elif i % 3 == 1:
            out.append((rng.choice(hoods), rng.choice(hoods)))
        else:
            out.append((rng.choice(regions), [rng.choice(views)]))
    return out


def problem(
    graph: nx.DiGraph,
    route: Route | None,
    sources: Collection[int],
    targets: Collection[int],
) -> str | None:
    """What is wrong with ``route`` as an answer, or ``None``."""
    if route is None:
        return None
    if route.views[0] not in sources or route.views[-1] not in targets:
        return "does not lead from a source to a target"
    steps = list(itertools.pairwise(route.views))
    if any(not graph.has_edge(u, v) for u, v in steps):
        return "is not a path of G"
    total = sum(graph.edges[u, v]["weight"] for u, v in steps)
    if abs(total - route.cost) > 1e-9 * max(1.0, abs(route.cost)):
        return f"weighs {total}, not its cost {route.cost}"
    return None


def disagreement(
    graph: nx.DiGraph, query: Query, expected: Route | None, got: Route | None
) -> str | None:
    """Why the two answers to ``query`` disagree, or ``None``."""
    if (expected is None) != (got is None):
        return f"baseline {expected}, dp {got}"
    if expected is not None and got is not None and expected.cost != got.cost:
        return f"cost: baseline {expected.cost}, dp {got.cost}"
    sources, targets = set(query[0]), set(query[1])
    for name, route in (("baseline", expected), ("dp", got)):
        wrong = problem(graph, route, sources, targets)
        if wrong is not None:
            return f"the {name} route {wrong}"
    return None


def warm_up() -> float:
    """Seconds to load (or compile) the compiled searches: tables and a query on a tiny graph."""
    started = time.perf_counter()
    graph = nx.DiGraph()
    graph.add_weighted_edges_from([(0, 1, 1), (1, 2, 1), (2, 3, 1), (3, 0, 1)])
    BorderTables(graph, {"a": {0, 1}, "b": {2, 3}}).route([0], [3])
    return time.perf_counter() - started


def measure(size: int, args: argparse.Namespace, bar: tqdm[Any]) -> dict[str, Any]:
    """Build one atlas and its tables, and time both solvers on the same queries."""
    atlas = synthetic_atlas(size, args.seed, layout=args.layout, resolution=args.resolution)
    graph = atlas.graph
    started = time.perf_counter()
    tables = BorderTables(graph, atlas.regions)
    build = time.perf_counter() - started
    tracemalloc.start()
    BorderTables(graph, atlas.regions)
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    queries = make_queries(atlas, args.queries, random.Random(args.seed))
    espp_baseline(graph, *queries[0])  # warm-up: networkx compiles its dispatchers lazily
    tables.route(*queries[0])
    base_s = dp_s = 0.0
    errors: list[str] = []
    unreachable = 0
    for query in queries:
        t0 = time.perf_counter()
        expected = espp_baseline(graph, *query)
        t1 = time.perf_counter()
        got = tables.route(*query)
        t2 = time.perf_counter()
        base_s += t1 - t0
        dp_s += t2 - t1
        unreachable += expected is None
        wrong = disagreement(graph, query, expected, got)
        if wrong is not None:
            errors.append(f"{size} RVs, query {query[0][:3]} -> {query[1][:3]}: {wrong}")
        bar.update()
    stats = tables.stats()
    return {
        "baseline_ms": 1000.0 * base_s / len(queries),
        "dp_ms": 1000.0 * dp_s / len(queries),
        "build_s": build,
        "table_mb": stats["table_bytes"] / 1e6,
        "build_peak_mb": peak / 1e6,
        "borders": tables.borders,
        "regions": int(stats["regions"]),
        "mean_region_size": stats["mean_region_size"],
        "unreachable": unreachable,
        "errors": errors,
    }


def main(argv: list[str] | None = None) -> int:
    """Run the benchmark and print its figures; 1 if the solvers disagreed."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.add_argument("--queries", type=int, default=100, help="queries per size")
    parser.add_argument("--sizes", default="1000,10000,100000", help="RVs, comma-separated")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--layout", choices=LAYOUTS, default="building")
    parser.add_argument("--resolution", type=float, default=DEFAULT_RESOLUTION)
    parser.add_argument("--quiet", action="store_true", help="no progress bar")
    args = parser.parse_args(argv)
    sizes = [int(s) for s in args.sizes.split(",")]
    if args.queries < 1 or any(s < 3 for s in sizes):
        parser.error("--queries must be positive and every size at least 3")
    compile_s = warm_up()
    runs: dict[str, dict[str, Any]] = {}
    with tqdm(
        total=len(sizes) * args.queries, desc="bench espp", disable=args.quiet, file=sys.stderr
    ) as bar:
        for size in sizes:
            runs[str(size)] = measure(size, args, bar)
    errors = [e for run in runs.values() for e in run.pop("errors")]

    def column(key: str, digits: int) -> dict[str, Any]:
        return {s: round(r[key], digits) for s, r in runs.items()}

    result = {
        "baseline_ms": column("baseline_ms", 3),
        "dp_ms": column("dp_ms", 3),
        "speedup": {s: round(r["baseline_ms"] / r["dp_ms"], 2) for s, r in runs.items()},
        "build_s": column("build_s", 3),
        "table_mb": column("table_mb", 1),
        "build_peak_mb": column("build_peak_mb", 1),
        "compile_s": round(compile_s, 2),
        "borders": column("borders", 0),
        "regions": column("regions", 0),
        "mean_region_size": column("mean_region_size", 1),
        "unreachable": column("unreachable", 0),
        "queries": args.queries,
        "layout": args.layout,
        "resolution": args.resolution,
        "agree": not errors,
    }
    if args.json:
        print(json.dumps(result))
    else:
        print(f"layout {args.layout}, Louvain resolution {args.resolution}, {args.queries} queries")
        print(
            "    RVs  regions  RVs/region  borders  build s  table MB  peak MB  baseline ms"
            "    dp ms  speedup"
        )
        for s in runs:
            print(
                f"{s:>7} {result['regions'][s]:>8} {result['mean_region_size'][s]:>11} "
                f"{result['borders'][s]:>8} {result['build_s'][s]:>8.2f} "
                f"{result['table_mb'][s]:>9.1f} {result['build_peak_mb'][s]:>8.1f} "
                f"{result['baseline_ms'][s]:>12.3f} {result['dp_ms'][s]:>8.3f} "
                f"{result['speedup'][s]:>8.1f}"
            )
        print(f"compiled searches loaded (or compiled) in {result['compile_s']} s")
        if "100000" in runs:
            fast = result["dp_ms"]["100000"] <= TARGET_MS
            ok = result["speedup"]["100000"] >= TARGET_SPEEDUP
            print(f"target dp ms <= {TARGET_MS:g} at 1e5: {'ok' if fast else 'SLOW'}")
            print(f"target speedup >= {TARGET_SPEEDUP:g} at 1e5: {'ok' if ok else 'LOW'}")
    for error in errors[:10]:
        print(f"disagreement: {error}", file=sys.stderr)
    return 1 if errors else 0


if __name__ == "__main__":
    sys.exit(main())
