"""Benchmark and quality figures of the default view encoder ``singular-points``.

On the paper world, the loop driver drives ``--laps`` laps (default 3) with the sensor
``range1d`` (181 beams over 180 degrees). The encoder is built by the plugin host exactly as a
run builds it. The flow is measured twice in one run: noise-free, and with 1 % range noise
(``sensor.noise_rel = 0.01``); ``--set KEY=VALUE`` adds config overrides to both (for example
``--set view_encoder.split_tol_rel=0.05``).

For each flow it reports:

* ``encode_us``: microseconds per ``encode(view)`` (each view's best of ``--repeat`` timings,
  averaged over the flow), beside ``sense_us``, the sensor's own microseconds per view timed
  the same way in the same run (the baseline), and their ``ratio``;
* ``symbols_per_view`` and ``bytes_per_code`` (the symbols' bytes plus the float32 descriptors);
* ``deterministic``: every view encoded twice gives equal codes (``Code.equals``);
* ``flicker``: the share of consecutive view pairs whose symbol strings differ, and
  ``mean_edit_distance``, their mean Levenshtein distance;
* ``noise_agreement`` (noisy flow only): at every pose of the flow the sensor reads two views
  with independent noise draws; the share of poses whose two symbol strings are within
  Levenshtein distance 1 (the aim: >= 0.9), and ``noise_exact``, the share that are equal.

Usage::

    .venv/bin/python bench/encoder.py [--json] [--laps N] [--repeat N] [--set KEY=VALUE] [--quiet]
"""

from __future__ import annotations

import argparse
import functools
import itertools
import json
import sys
import time
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
from rapidfuzz.distance import Levenshtein
from tqdm import tqdm

from viewatlas.core.config import load_config
from viewatlas.core.contracts import Code, ComponentContext, View, ViewEncoder
from viewatlas.core.seeding import rng_for
from viewatlas.host import PluginHost
from viewatlas.runs.session import Session
from viewatlas.world.drivers import make_driver
from viewatlas.world.pose import Pose
from viewatlas.world.world import load_world

ENCODER = "singular-points"
NOISE_REL = 0.01


def drive(overrides: Sequence[str], laps: int) -> tuple[Session, list[View], np.ndarray]:
    """Drive the loop: the views after every command and the true poses (rows x, y, heading)."""
    config = load_config(
        None,
        [
            "compass.noise_deg=2",
            "observers.use=[]",
            f"driver.laps={laps}",
            f"view_encoder.use={ENCODER!r}".replace("'", '"'),
            *overrides,
        ],
    )
    session = Session(config, PluginHost(), load_world("paper"))
    driver = make_driver(config, session.world, session.simulator, session.limits)
    views = [session.sense()]
    poses = [session.pose]
    while (command := driver.next_command(session.pose)) is not None:
        _, view = session.step(command)
        views.append(view)
        poses.append(session.pose)
    rows = np.array([[p.x, p.y, p.heading] for p in poses], dtype=np.float64)
    return session, views, rows


def build_encoder(session: Session) -> ViewEncoder:
    """The encoder as a run builds it: by name, with the config's table."""
    config = session.config
    context = ComponentContext(session.limits, rng_for(config.seed, "view_encoder", ENCODER))
    table = config.plugin_table("view_encoder", ENCODER)
    encoder: ViewEncoder = session.host.build("view_encoder", ENCODER, table, context)
    return encoder


def best_us(calls: Sequence[Callable[[], object]], repeat: int) -> float:
    """Microseconds per call: each call's best of ``repeat`` timings, averaged over the calls.

    The best per call, rather than the best pass over all of them, keeps the other processes
    of a shared machine out of the figure.
    """
    best = np.full(len(calls), np.inf)
    for _ in range(repeat):
        for i, call in enumerate(calls):
            start = time.perf_counter()
            call()
            best[i] = min(best[i], time.perf_counter() - start)
    return float(best.mean()) * 1e6


def measure_flow(overrides: Sequence[str], laps: int, repeat: int, noisy: bool) -> dict[str, Any]:
    """Every figure of one flow (noise-free or noisy)."""
    extra = [f"sensor.noise_rel={NOISE_REL}"] if noisy else []
    session, views, poses = drive([*extra, *overrides], laps)
    encoder = build_encoder(session)
    # The two noise draws come first: timing the sensor below draws noise too.
    agreement = noise_agreement(session, encoder, poses) if noisy else {}
    codes = [encoder.encode(v) for v in views]
    deterministic = all(encoder.encode(v).equals(c) for v, c in zip(views, codes, strict=True))

    pose_objects = [Pose(float(x), float(y), float(h)) for x, y, h in poses]
    encodes = [functools.partial(encoder.encode, v) for v in views]
    senses = [functools.partial(session.sensor.sense, p) for p in pose_objects]
    encode_us = best_us(encodes, repeat)
    sense_us = best_us(senses, repeat)
    symbols = [c.symbols for c in codes]
    pairs = list(itertools.pairwise(symbols))
    distances = [Levenshtein.distance(a, b) for a, b in pairs]
    result: dict[str, Any] = {
        "views": len(views),
        "encode_us": round(encode_us, 1),
        "sense_us": round(sense_us, 1),
        "ratio": round(encode_us / sense_us, 3),
        "symbols_per_view": round(float(np.mean([len(s) for s in symbols])), 3),
        "bytes_per_code": round(float(np.mean([_bytes(c) for c in codes])), 1),
        "deterministic": deterministic,
        "flicker": round(float(np.mean([a != b for a, b in pairs])), 4),
        "mean_edit_distance": round(float(np.mean(distances)), 4),
    }
    if noisy:
        result.update(agreement)
    return result


def noise_agreement(session: Session, encoder: ViewEncoder, poses: np.ndarray) -> dict[str, float]:
    """At every pose, two views with independent noise draws: how often their codes agree."""
    first = session.sensor.sense_batch(poses)
    second = session.sensor.sense_batch(poses)
    near = exact = 0
    for i in range(len(first)):
        a = encoder.encode(first[i]).symbols
        b = encoder.encode(second[i]).symbols
        near += Levenshtein.distance(a, b) <= 1
        exact += a == b
    return {
        "noise_agreement": round(near / len(first), 4),
        "noise_exact": round(exact / len(first), 4),
    }


def _bytes(code: Code) -> int:
    return len(code.symbols.encode("utf-8")) + int(code.descriptors.nbytes)


def measure(overrides: Sequence[str], laps: int, repeat: int, quiet: bool) -> dict[str, Any]:
    """Both flows, side by side."""
    result: dict[str, Any] = {"world": "paper", "encoder": ENCODER, "laps": laps, "beams": 181}
    flows = (("noise_free", False), ("noise_1pct", True))
    for name, noisy in tqdm(flows, desc="bench encoder", disable=quiet, file=sys.stderr):
        result[name] = measure_flow(overrides, laps, repeat, noisy)
    return result


def table(result: dict[str, Any]) -> str:
    """The result as a readable table."""
    keys = [k for k in result["noise_free"]] + ["noise_agreement", "noise_exact"]
    lines = [
        f"{result['encoder']} on world {result['world']!r}, {result['beams']} beams, "
        f"{result['laps']} laps of the loop",
        f"{'figure':<22}{'noise-free':>12}{'1 % noise':>12}",
    ]
    for key in keys:
        a = result["noise_free"].get(key, "")
        b = result["noise_1pct"].get(key, "")
        lines.append(f"{key:<22}{a!s:>12}{b!s:>12}")
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    """Run the benchmark; print one JSON object with ``--json``, else a table."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.add_argument("--laps", type=int, default=3, help="laps of the loop driver")
    parser.add_argument("--repeat", type=int, default=10, help="timings per view; the best counts")
    parser.add_argument(
        "--set", action="append", default=[], metavar="KEY=VALUE", help="config override"
    )
    parser.add_argument("--quiet", action="store_true", help="no progress bar")
    args = parser.parse_args(argv)
    if args.repeat < 1 or args.laps < 1:
        parser.error("--repeat and --laps must be at least 1")
    result = measure(args.set, args.laps, args.repeat, args.quiet)
    print(json.dumps(result) if args.json else table(result))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
