"""Benchmark of the inverse memory (default ``kohonen``): its error, its test on reachability
(TR) and its speed, beside the per-object geometric inverse as the baseline, in one run.

On the paper world with the configured sensor (181 beams by default) and encoder, it

* collects the training pairs (``training.pairs``, 3000) and held-out pairs
  (``training.held_out``, 500) exactly as ``viewatlas learn`` does
  (:func:`viewatlas.runs.training.collect_pairs`, seeds ``rng_for(seed, "training")`` and
  ``rng_for(seed, "held-out")``), and times the training;
* measures the memory's RMS turn (degrees) and move (fraction of the largest move) errors on
  the held-out pairs, and the share of pairs without an estimate; the baseline averages the
  first-order per-object inverses of ``docs/memory.md`` (``d = -dr / cos b``,
  ``turn = -db - (tan b / r) dr``) over the same kind of matches;
* measures TR's acceptance on the held-out one-command pairs, on pairs whose second pose is
  moved 1 unit sideways (should pass) or 3 units (should not), and on pairs whose second pose
  is turned 10 degrees beyond the turn limit (should not);
* times ``estimate`` and ``reachable`` per call: warm (both codes seen before, as a
  reference view is) and cold (two new codes).

Usage::

    .venv/bin/python bench/memory.py [--json] [--set KEY=VALUE ...] [--quiet]
    .venv/bin/python bench/memory.py --json --set sensor.noise_rel=0.01
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
from tqdm import tqdm

from viewatlas.core.config import load_config
from viewatlas.core.contracts import (
    Code,
    Command,
    CommandLimits,
    CommandPair,
    ComponentContext,
    InverseMemory,
    ViewEncoder,
)
from viewatlas.core.seeding import rng_for
from viewatlas.host import PluginHost
from viewatlas.runs.session import Session
from viewatlas.runs.training import collect_offset_pairs, collect_pairs, memory_error
from viewatlas.world.world import load_world

TR_PAIRS = 500
"""Pairs of each kind the test on reachability is measured on."""

HEADING_BEYOND_DEG = 10.0
"""How far beyond the turn limit the turned pairs' heading offset lies."""


def baseline_estimate(a: Code, b: Code, limits: CommandLimits) -> Command | None:
    """The average of the first-order per-object inverses (``docs/memory.md``).

    Objects of the same symbol are matched as mutual nearest neighbours within the bearing
    and range shifts one command can cause; each matched object with ``|cos b| > 0.3`` gives
    ``d = -dr / cos b`` and ``turn = -db - (tan b / r) dr``.
    """
    if len(a) == 0 or len(b) == 0:
        return None
    ba, ra = a.bearings.astype(np.float64), a.ranges.astype(np.float64)
    bb, rb = b.bearings.astype(np.float64), b.ranges.astype(np.float64)
    gate_b = limits.max_turn + np.arcsin(np.minimum(1.0, limits.max_move / ra)) + 0.035
    gate_r = limits.max_move + 0.05 * ra
    db = bb[None, :] - ba[:, None]
    dr = rb[None, :] - ra[:, None]
    cost = (db / gate_b[:, None]) ** 2 + (dr / gate_r[:, None]) ** 2
    same = np.frombuffer(a.symbols.encode(), np.uint8)[:, None] == np.frombuffer(
        b.symbols.encode(), np.uint8
    )
    cost[~same | (cost > 1.0)] = np.inf
    j = cost.argmin(axis=1)
    i = np.arange(len(a))
    ok = (cost.argmin(axis=0)[j] == i) & np.isfinite(cost[i, j])
    i, j = i[ok], j[ok]
    cos = np.cos(ba[i])
    use = np.abs(cos) > 0.3
    if not use.any():
        return None
    i, j, cos = i[use], j[use], cos[use]
    d_r = rb[j] - ra[i]
    moves = -d_r / cos
    turns = -(bb[j] - ba[i]) - np.tan(ba[i]) / ra[i] * d_r
    return Command(float(turns.mean()), float(moves.mean()))


def rms_errors(
    estimates: Sequence[Command | None], pairs: Sequence[CommandPair], limits: CommandLimits
) -> tuple[float, float, float]:
    """RMS turn error (degrees), RMS move error (largest moves) and the no-estimate share."""
    turn = [e.turn - p.command.turn for e, p in zip(estimates, pairs, strict=True) if e]
    move = [e.move - p.command.move for e, p in zip(estimates, pairs, strict=True) if e]
    if not turn:
        return math.nan, math.nan, 1.0
    return (
        math.degrees(math.sqrt(float(np.mean(np.square(turn))))),
        math.sqrt(float(np.mean(np.square(move)))) / limits.max_move,
        1.0 - len(turn) / len(pairs),
    )


def per_call_us(call: Callable[[Code, Code], object], pairs: Sequence[CommandPair]) -> float:
    """Microseconds per call of ``call`` over the pairs (best of three passes)."""
    best = math.inf
    for _ in range(3):
        start = time.perf_counter()
        for p in pairs:
            call(p.before, p.after)
        best = min(best, (time.perf_counter() - start) / len(pairs))
    return best * 1e6


def acceptance(memory: InverseMemory, pairs: Sequence[CommandPair]) -> tuple[float, float]:
    """The share of pairs TR accepts, over all and over those with an estimate."""
    answers = [memory.reachable(p.before, p.after) for p in pairs]
    estimated = [a for a in answers if a.command is not None]
    all_share = sum(a.reachable for a in answers) / len(answers)
    est_share = sum(a.reachable for a in estimated) / len(estimated) if estimated else math.nan
    return all_share, est_share


def measure(overrides: Sequence[str], quiet: bool) -> dict[str, Any]:
    """Build the run's components from the config, collect the pairs, measure."""
    config = load_config(None, ["observers.use=[]", *overrides])
    host = PluginHost()
    session = Session(config, host, load_world(config.data["world"]))
    limits = session.limits
    seed = config.seed
    encoder_name = config.selected("view_encoder")[0]
    encoder: ViewEncoder = host.build(
        "view_encoder",
        encoder_name,
        config.plugin_table("view_encoder", encoder_name),
        ComponentContext(limits, rng_for(seed, "view_encoder", encoder_name)),
    )
    memory_name = config.selected("inverse_memory")[0]

    def build_memory() -> InverseMemory:
        built: InverseMemory = host.build(
            "inverse_memory",
            memory_name,
            config.plugin_table("inverse_memory", memory_name),
            ComponentContext(limits, rng_for(seed, "inverse_memory", memory_name)),
        )
        return built

    training = config.data["training"]
    steps = tqdm(total=7, desc="bench memory", disable=quiet, file=sys.stderr, leave=False)
    start = time.perf_counter()
    train = collect_pairs(session, encoder, training["pairs"], rng_for(seed, "training"))
    held = collect_pairs(session, encoder, training["held_out"], rng_for(seed, "held-out"))
    collect_seconds = time.perf_counter() - start
    steps.update(1)
    memory = build_memory()
    start = time.perf_counter()
    memory.train(train)
    train_seconds = time.perf_counter() - start
    steps.update(1)
    error = memory_error(memory, held, limits)
    base = rms_errors([baseline_estimate(p.before, p.after, limits) for p in held], held, limits)
    steps.update(1)

    offsets = {
        "sideways_1": {"sideways": 1.0},
        "sideways_3": {"sideways": 3.0},
        "heading_beyond_10": {"heading_deg": math.degrees(limits.max_turn) + HEADING_BEYOND_DEG},
    }
    accept: dict[str, float] = {}
    accept["tr_accept_true"], accept["tr_accept_true_estimated"] = acceptance(memory, held)
    for name, offset in offsets.items():
        pairs = collect_offset_pairs(
            session,
            encoder,
            TR_PAIRS,
            rng_for(seed, "bench-memory", name),
            sideways=offset.get("sideways", 0.0),
            heading_deg=offset.get("heading_deg", 0.0),
        )
        accept[f"tr_accept_{name}"], accept[f"tr_accept_{name}_estimated"] = acceptance(
            memory, pairs
        )
        steps.update(1)

    cold_memory = build_memory()
    cold_memory.load_state(json.loads(json.dumps(memory.state())))
    start = time.perf_counter()
    for p in held:
        cold_memory.reachable(p.before, p.after)
    us_cold = (time.perf_counter() - start) / len(held) * 1e6
    us_estimate = per_call_us(memory.estimate, held)
    us_reachable = per_call_us(memory.reachable, held)
    with_estimate = [p for p in held if memory.estimate(p.before, p.after) is not None]
    us_reachable_estimated = per_call_us(memory.reachable, with_estimate)
    steps.update(1)
    steps.close()
    sensor = config.plugin_table("sensor", config.selected("sensor")[0])
    return {
        "world": session.world.name,
        "beams": session.sensor.info.beams,
        "noise_rel": float(sensor.get("noise_rel", 0.0)),
        "encoder": encoder_name,
        "memory": memory_name,
        "training_pairs": len(train),
        "held_out_pairs": error.count,
        "mean_objects_per_code": round(float(np.mean([len(p.before) for p in held])), 2),
        "collect_seconds": round(collect_seconds, 3),
        "train_seconds": round(train_seconds, 3),
        "memory_rmse_turn_deg": round(error.rmse_turn_deg, 4),
        "memory_rmse_move": round(error.rmse_move, 4),
        "no_estimate_fraction": round(error.no_estimate_fraction, 4),
        "baseline_rmse_turn_deg": round(base[0], 4),
        "baseline_rmse_move": round(base[1], 4),
        "baseline_no_estimate_fraction": round(base[2], 4),
        **{k: round(v, 4) for k, v in accept.items()},
        "us_per_estimate": round(us_estimate, 1),
        "us_per_reachable": round(us_reachable, 1),
        "us_per_reachable_with_estimate": round(us_reachable_estimated, 1),
        "us_per_reachable_cold": round(us_cold, 1),
    }


TARGETS: tuple[tuple[str, str, float], ...] = (
    ("memory_rmse_turn_deg", "<=", 0.5),
    ("memory_rmse_move", "<=", 0.12),
    ("tr_accept_true_estimated", ">=", 0.9),
    ("tr_accept_sideways_1_estimated", ">=", 0.8),
    ("tr_accept_sideways_3", "<=", 0.1),
    ("tr_accept_heading_beyond_10", "<=", 0.1),
    ("us_per_reachable", "<=", 100.0),
)
"""The figures with a target: key, comparison, bound."""


def table(result: dict[str, Any]) -> str:
    """The result as a readable table, with ``ok`` or ``MISS`` against each target."""
    lines = [
        f"inverse memory {result['memory']!r} on world {result['world']!r}, "
        f"{result['beams']} beams, noise_rel {result['noise_rel']:g}, "
        f"{result['training_pairs']} training and {result['held_out_pairs']} held-out pairs"
    ]
    bounds = {key: (op, bound) for key, op, bound in TARGETS}
    for key, value in result.items():
        if key in ("world", "beams", "noise_rel", "encoder", "memory"):
            continue
        mark = ""
        if key in bounds:
            op, bound = bounds[key]
            ok = value <= bound if op == "<=" else value >= bound
            mark = f"{op} {bound:g}  {'ok' if ok else 'MISS'}"
        lines.append(f"{key:<36}{value:>12}  {mark}")
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    """Run the benchmark; print one JSON object with ``--json``, else a table."""
    parser = argparse.ArgumentParser(description=(__doc__ or "").split("\n")[0])
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="a config override, e.g. sensor.noise_rel=0.01 (repeatable)",
    )
    parser.add_argument("--quiet", action="store_true", help="no progress bar")
    args = parser.parse_args(argv)
    result = measure(args.set, args.quiet)
    print(json.dumps(result) if args.json else table(result))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
