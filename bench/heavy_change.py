"""Benchmark and quality figures of the default heavy-change test ``levenshtein``.

Speed, measured side by side in one run:

* ``us_per_compare``: :meth:`compare` on the neighbouring views of a real flow (the paper world,
  the loop driver, 181 beams, the ``singular-points`` encoder), beside ``us_per_opcodes``,
  rapidfuzz's ``opcodes`` alone on the same pairs;
* ``ms_per_compare_many``: one query against 1e3, 1e4 and 1e5 synthetic codes of 10 to 40
  symbols (the loop-closure search; 0.1 % of them are perturbed copies of the query, so that
  some pairs survive the bound and are analysed in full), with the bound index warm (the
  stored codes were seen before, as in a learner), beside ``ms_per_cdist``, rapidfuzz's
  ``process.cdist`` (Levenshtein distance, ``workers=1``) of the symbol strings alone;
  ``index_build_ms`` is the one-off cost of indexing them, ``survivors`` the pairs analysed.
  Before timing, every decision of ``compare_many`` is checked against ``compare``.

Quality, on the real flows (3 laps, noise-free and with 1 % range noise, ``--set
sensor.noise_rel=0.01``):

* ``hc_per_lap_*``: heavy changes between neighbouring views in each lap;
* ``hc_repeat_*``: the share of the heavy changes of laps 2 and 3 that lie within two largest
  moves (true positions) of a heavy change of the lap before: the same places every lap;
* ``hc_fraction_*``: the share of neighbouring pairs that are heavy;
* ``events_per_lap_*``, ``hc_precision_*``, ``event_recall_*``: the ground truth of
  :func:`visibility_events` (near corners appearing from behind an object or vanishing behind
  one, computed by the simulator), the share of heavy changes within one command of such an
  event, and the share of events within one command of a heavy change;
* ``anchor_steps_*``: after each heavy change at view ``k`` (the anchor), the commands until
  THC(anchor, CV) is heavy: median and 90th percentile, for the default test and for one
  built with ``motion_commands = 4`` (tolerances of 4 commands);
* ``spread_p90_*``: the 90th percentile over the stretches between heavy changes of the largest
  distance between two true positions in a stretch, as a fraction of the world size (a
  neighbourhood is a place);
* ``hc_fraction_raw_ep_*``: the baseline, the share of neighbouring pairs whose EP is not empty
  (the paper's first rule, before any analysis);
* ``anchor_chain_*``: for tests of ``motion_commands`` 2, 3 and 4, the heavy changes per lap and
  the spread when each view is tested against the previous one and against the anchor of its
  stretch (the first view after the last heavy change), as a learner keeping neighbourhoods
  local would.

Usage::

    .venv/bin/python bench/heavy_change.py [--json] [--repeat N] [--quiet]
"""

from __future__ import annotations

import argparse
import itertools
import json
import math
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray
from rapidfuzz import process
from rapidfuzz.distance import Levenshtein as RapidLevenshtein
from tqdm import tqdm

from viewatlas.core.config import load_config
from viewatlas.core.contracts import Code, CommandLimits, ComponentContext
from viewatlas.core.seeding import rng_for
from viewatlas.host import PluginHost
from viewatlas.runs.session import Session
from viewatlas.world.drivers import LoopDriver, make_driver
from viewatlas.world.scene import WorldScene
from viewatlas.world.world import World, load_world
from viewatlas_plugins.levenshtein import Levenshtein, LevenshteinOptions

SIZES = (1000, 10000, 100000)
DUPLICATE_SHARE = 0.001
QUERIES = 5
ANCHOR_COMMANDS = (2.0, 3.0, 4.0)


@dataclass
class Flow:
    """The codes of a loop drive, with the lap of each view and the true positions."""

    codes: list[Code]
    laps: NDArray[np.int64]
    positions: NDArray[np.float64]
    headings: NDArray[np.float64]
    limits: CommandLimits
    size: float
    events: list[set[int]]


def collect_flow(noise_rel: float, laps: int = 3) -> Flow:
    """Drive the loop route of the paper world and encode every view."""
    overrides = ["compass.noise_deg=2", "observers.use=[]", f"driver.laps={laps}"]
    if noise_rel > 0:
        overrides.append(f"sensor.noise_rel={noise_rel}")
    config = load_config(None, overrides)
    host = PluginHost()
    session = Session(config, host, load_world("paper"))
    driver = make_driver(config, session.world, session.simulator, session.limits)
    context = ComponentContext(session.limits, rng_for(config.seed, "view_encoder"))
    encoder = host.build("view_encoder", "singular-points", {}, context)
    codes = [encoder.encode(session.sense())]
    lap_of = [0]
    poses = [(session.pose.x, session.pose.y, session.pose.heading)]
    while (command := driver.next_command(session.pose)) is not None:
        _, view = session.step(command)
        codes.append(encoder.encode(view))
        lap_of.append(driver.laps_done if isinstance(driver, LoopDriver) else 0)
        poses.append((session.pose.x, session.pose.y, session.pose.heading))
    pose_array = np.array(poses, dtype=np.float64)
    fov = float(codes[0].fov)
    near = 8.0 * session.limits.max_move
    return Flow(
        codes,
        np.array(lap_of, dtype=np.int64),
        pose_array[:, :2],
        pose_array[:, 2],
        session.limits,
        float(session.world.size),
        visibility_events(session.world, session.scene, pose_array, fov, near, session.limits),
    )


def visibility_events(
    world: World,
    scene: WorldScene,
    poses: NDArray[np.float64],
    fov: float,
    near: float,
    limits: CommandLimits,
) -> list[set[int]]:
    """The ground truth of qualitative changes: near corners appearing or vanishing.

    A corner (an obstacle vertex or a wall corner) is *seen* from a pose when it lies in the
    field of view, away from its edges by more than one command's motion, within ``near``, and
    the ray to it is not blocked before it. ``events[k]`` holds the corners seen from view
    ``k - 1`` or ``k`` but not both, among those inside the field of view in both: they appeared
    from behind an object or vanished behind one (an occlusion or inflection ray crossed,
    docs/heavy_change.md), not at the field-of-view edge.
    """
    corners = np.array(
        [[0.0, 0.0], [world.size, 0.0], [world.size, world.size], [0.0, world.size]]
        + [tuple(v) for polygon in world.obstacles for v in polygon],
        dtype=np.float64,
    )
    n, m = poses.shape[0], corners.shape[0]
    delta = corners[None, :, :] - poses[:, None, :2]
    distance = np.linalg.norm(delta, axis=2)
    angle = np.arctan2(delta[..., 1], delta[..., 0]) - poses[:, 2:3]
    bearing = (angle + math.pi) % (2.0 * math.pi) - math.pi
    inner = np.abs(bearing) < 0.5 * fov - (limits.max_turn + np.arctan2(limits.max_move, distance))
    directions = (delta / np.maximum(distance, 1e-9)[..., None]).reshape(-1, 2)
    origins = np.repeat(poses[:, :2], m, axis=0)
    hit = scene.cast(origins, directions).reshape(n, m)
    visible = hit >= distance - 1e-3 * np.maximum(1.0, distance)
    seen = visible & (distance <= near)
    events: list[set[int]] = [set()]
    for k in range(1, n):
        both_inside = inner[k - 1] & inner[k]
        changed = (seen[k - 1] != seen[k]) & both_inside
        events.append(set(np.flatnonzero(changed).tolist()))
    return events


def build(limits: CommandLimits, **options: Any) -> Levenshtein:
    """The test with the given options (defaults otherwise)."""
    return Levenshtein(LevenshteinOptions(**options), ComponentContext(limits, rng_for(1, "hc")))


def heavy_steps(thc: Levenshtein, codes: Sequence[Code]) -> list[int]:
    """The views ``k`` with a heavy change between view ``k - 1`` and view ``k``."""
    return [k for k in range(1, len(codes)) if thc.compare(codes[k - 1], codes[k]).heavy]


def anchor_steps(thc: Levenshtein, codes: Sequence[Code], anchors: Sequence[int]) -> list[int]:
    """For each anchor view, the commands until the current view is heavy against it."""
    result = []
    for k in anchors:
        for s in range(1, len(codes) - k):
            if thc.compare(codes[k], codes[k + s]).heavy:
                result.append(s)
                break
    return result


def quality(flow: Flow) -> dict[str, Any]:
    """The heavy-change figures of one flow (see the module docstring)."""
    thc = build(flow.limits)
    heavy = heavy_steps(thc, flow.codes)
    laps = int(flow.laps.max()) + 1
    per_lap = [int(np.sum(flow.laps[heavy] == lap)) for lap in range(laps)]
    first_of_lap = [int(np.flatnonzero(flow.laps == lap)[0]) for lap in range(laps)]
    offsets = [[k - first_of_lap[lap] for k in heavy if flow.laps[k] == lap] for lap in range(laps)]
    near = 2.0 * flow.limits.max_move
    repeated = total = 0
    for k in heavy:
        if flow.laps[k] == 0:
            continue
        before = [j for j in heavy if flow.laps[j] == flow.laps[k] - 1]
        total += 1
        gaps = np.linalg.norm(flow.positions[before] - flow.positions[k], axis=1)
        repeated += bool(before) and bool(gaps.min() <= near)
    eventful = [k for k, e in enumerate(flow.events) if e]
    near_hc = sum(1 for k in heavy if any(flow.events[j] for j in range(k - 1, k + 2) if j > 0))
    found = sum(1 for k in eventful if any(abs(k - j) <= 1 for j in heavy))
    runs = anchor_steps(thc, flow.codes, heavy)
    runs_wide = anchor_steps(build(flow.limits, motion_commands=4.0), flow.codes, heavy)
    raw = sum(
        1
        for a, b in itertools.pairwise(flow.codes)
        if RapidLevenshtein.distance(a.symbols, b.symbols)
    )
    chains = {}
    for commands in ANCHOR_COMMANDS:
        anchored = build(flow.limits, motion_commands=commands)
        cuts = anchored_heavy_steps(thc, anchored, flow.codes)
        chains[f"{commands:g}"] = {
            "hc_per_lap": round(len(cuts) / laps, 1),
            "spread_p90": spread_p90(flow, cuts),
        }
    return {
        "hc_per_lap": per_lap,
        "hc_places": offsets,
        "hc_repeat": round(repeated / total, 3) if total else None,
        "hc_fraction": round(len(heavy) / (len(flow.codes) - 1), 4),
        "hc_fraction_raw_ep": round(raw / (len(flow.codes) - 1), 4),
        "events_per_lap": round(len(eventful) / laps, 1),
        "hc_precision": round(near_hc / len(heavy), 3) if heavy else None,
        "event_recall": round(found / len(eventful), 3) if eventful else None,
        "anchor_steps": _percentiles(runs),
        "anchor_steps_wide": _percentiles(runs_wide),
        "spread_p90": spread_p90(flow, heavy),
        "anchor_chain": chains,
    }


def anchored_heavy_steps(
    thc: Levenshtein, anchored: Levenshtein, codes: Sequence[Code]
) -> list[int]:
    """The views that start a new stretch when each view is tested against the previous one
    (``thc``) and against the first view of its stretch, the anchor (``anchored``)."""
    cuts = []
    anchor = 0
    for k in range(1, len(codes)):
        if (
            thc.compare(codes[k - 1], codes[k]).heavy
            or anchored.compare(codes[anchor], codes[k]).heavy
        ):
            cuts.append(k)
            anchor = k
    return cuts


def spread_p90(flow: Flow, cuts: Sequence[int]) -> float | None:
    """The 90th percentile over the stretches between ``cuts`` of the largest distance between
    two true positions of a stretch, as a fraction of the world size."""
    bounds = [0, *cuts, len(flow.codes)]
    spreads = []
    for lo, hi in itertools.pairwise(bounds):
        points = flow.positions[lo:hi]
        if points.shape[0] > 1:
            d = np.linalg.norm(points[:, None, :] - points[None, :, :], axis=2)
            spreads.append(float(d.max()) / flow.size)
    return round(float(np.percentile(spreads, 90)), 3) if spreads else None


def _percentiles(values: Sequence[int]) -> dict[str, float | None]:
    if not values:
        return {"median": None, "p90": None}
    return {
        "median": round(float(np.median(values)), 1),
        "p90": round(float(np.percentile(values, 90)), 1),
    }


# -- speed ---------------------------------------------------------------------------------------


def synthetic_code(rng: np.random.Generator, fov: float = math.pi) -> Code:
    """A random code of 10 to 40 symbols with the ``singular-points`` descriptor columns."""
    n = int(rng.integers(10, 41))
    symbols = "".join(rng.choice(list("UDTO"), n))
    rows = np.zeros((n, 7), dtype=np.float64)
    rows[:, 0] = np.sort(rng.uniform(-fov / 2, fov / 2, n))
    rows[:, 1] = np.exp(rng.uniform(math.log(3.0), math.log(140.0), n))
    rows[:, 2] = rows[:, 1]
    rows[:, 3] = rows[:, 1] * rng.uniform(1.2, 3.0, n)
    angle = np.array([c in "TO" for c in symbols])
    rows[angle, 3] = rows[angle, 1]
    rows[:, 4] = np.where(angle, np.radians(rng.uniform(40.0, 150.0, n)), 0.0)
    rows[:, 5:7] = rng.uniform(1.0, 20.0, (n, 2))
    return Code(symbols, rows.astype(np.float32), fov, 141.4)


def perturbed(code: Code, rng: np.random.Generator) -> Code:
    """``code`` seen one small command later: bearings and ranges jittered."""
    rows = np.array(code.descriptors, dtype=np.float64)
    rows[:, 0] += np.radians(rng.uniform(-1.0, 1.0, rows.shape[0]))
    rows[:, 1:4] *= rng.uniform(0.98, 1.02, (rows.shape[0], 1))
    return Code(code.symbols, rows.astype(np.float32), code.fov, code.max_range)


def synthetic_store(size: int, queries: Sequence[Code], rng: np.random.Generator) -> list[Code]:
    """``size`` synthetic codes, ``DUPLICATE_SHARE`` of them perturbed copies of ``queries``."""
    store = [synthetic_code(rng) for _ in range(size)]
    copies = max(1, int(size * DUPLICATE_SHARE))
    for k in rng.choice(size, copies, replace=False):
        store[int(k)] = perturbed(queries[int(k) % len(queries)], rng)
    return store


def speed(flow: Flow, repeat: int, quiet: bool) -> dict[str, Any]:
    """The timings (see the module docstring)."""
    thc = build(flow.limits)
    pairs = list(zip(flow.codes[:-1], flow.codes[1:], strict=True))
    best_compare = best_opcodes = math.inf
    for _ in range(repeat):
        fresh = build(flow.limits)  # cold per-code caches, as in a run
        start = time.perf_counter()
        for a, b in pairs:
            fresh.compare(a, b)
        best_compare = min(best_compare, time.perf_counter() - start)
        start = time.perf_counter()
        for a, b in pairs:
            RapidLevenshtein.opcodes(a.symbols, b.symbols)
        best_opcodes = min(best_opcodes, time.perf_counter() - start)
    rng = np.random.default_rng(2024)
    queries = [synthetic_code(rng) for _ in range(QUERIES)]
    many: dict[str, float] = {}
    cdist: dict[str, float] = {}
    build_ms: dict[str, float] = {}
    survivors: dict[str, float] = {}
    for size in tqdm(SIZES, desc="compare_many", disable=quiet, file=sys.stderr):
        store = synthetic_store(size, queries, rng)
        thc = build(flow.limits)
        start = time.perf_counter()
        thc.index.lookup(store)
        build_ms[str(size)] = round(1e3 * (time.perf_counter() - start), 1)
        check(thc, queries[0], store, rng)
        best = best_cdist = math.inf
        analysed = []
        for _ in range(repeat):
            for query in queries:
                start = time.perf_counter()
                results = thc.compare_many(query, store)
                best = min(best, time.perf_counter() - start)
                analysed.append(sum(1 for r in results if r.score != math.inf))
                start = time.perf_counter()
                process.cdist(
                    [query.symbols],
                    [c.symbols for c in store],
                    scorer=RapidLevenshtein.distance,
                    workers=1,
                    dtype=np.int32,
                )
                best_cdist = min(best_cdist, time.perf_counter() - start)
        many[str(size)] = round(1e3 * best, 2)
        cdist[str(size)] = round(1e3 * best_cdist, 2)
        survivors[str(size)] = float(np.mean(analysed))
    return {
        "us_per_compare": round(1e6 * best_compare / len(pairs), 2),
        "us_per_opcodes": round(1e6 * best_opcodes / len(pairs), 3),
        "ms_per_compare_many": many,
        "ms_per_cdist": cdist,
        "index_build_ms": build_ms,
        "index_bytes_per_code": thc.index.bytes_per_code,
        "survivors": survivors,
    }


def check(thc: Levenshtein, query: Code, store: Sequence[Code], rng: np.random.Generator) -> None:
    """Check that ``compare_many`` gives the decisions of ``compare`` (all pairs, or 2000)."""
    results = thc.compare_many(query, store)
    sample = rng.choice(len(store), min(len(store), 2000), replace=False)
    heavy = [r.heavy for r in results]
    for k in sorted(set(sample.tolist()) | {i for i, h in enumerate(heavy) if not h}):
        single = thc.compare(query, store[k])
        if single.heavy != results[k].heavy:
            raise AssertionError(f"compare_many and compare disagree on code {k}")


def main(argv: Sequence[str] | None = None) -> int:
    """Run the benchmark; print a table, or one JSON object with ``--json``."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.add_argument("--repeat", type=int, default=3, help="passes; the best is kept")
    parser.add_argument("--quiet", action="store_true", help="no progress bar")
    args = parser.parse_args(argv)
    flows = {}
    for name, noise in tqdm(
        [("noise_free", 0.0), ("noise_1pct", 0.01)],
        desc="flows",
        disable=args.quiet,
        file=sys.stderr,
    ):
        flows[name] = collect_flow(noise)
    result: dict[str, Any] = {"world": "paper", "beams": 181, "laps": 3}
    for name, flow in flows.items():
        for key, value in quality(flow).items():
            result[f"{key}_{name}"] = value
    result.update(speed(flows["noise_free"], args.repeat, args.quiet))
    if args.json:
        print(json.dumps(result))
    else:
        for key, value in result.items():
            print(f"{key:32s} {value}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
