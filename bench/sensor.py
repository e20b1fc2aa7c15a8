"""Benchmark of the default sensor ``range1d`` against the shortest direct open3d code.

Measured side by side in one run, on the paper world, with the sensor built by the plugin
host exactly as a run builds it (default options: 181 beams over 180 degrees, no noise):

* single scans: ``sense(pose)`` at each of 2000 random collision-free poses, against one
  ``cast_rays`` call per scan with the rays built in numpy;
* a batch: ``sense_batch`` of 1000 poses, against one ``cast_rays`` call for all of them.

Each figure is the best of ``--repeat`` passes after a warm-up. ``ratio_single`` and
``ratio_batch`` are range1d's scans per second over the direct code's; the targets are
``ratio_single >= 0.5`` and ``ratio_batch >= 0.8``.

Usage::

    .venv/bin/python bench/sensor.py [--json] [--repeat N] [--quiet]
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
import open3d as o3d
from numpy.typing import NDArray
from tqdm import tqdm

from viewatlas.core.contracts import CommandLimits
from viewatlas.core.seeding import rng_for
from viewatlas.host import PluginHost
from viewatlas.world.pose import Pose
from viewatlas.world.protocols import Sensor, SensorContext
from viewatlas.world.scene import WorldScene
from viewatlas.world.simulator import Simulator
from viewatlas.world.world import World, load_world

SINGLE_SCANS = 2000
BATCH_SIZE = 1000
BATCH_CALLS = 3


def free_poses(world: World, n: int, seed: int) -> NDArray[np.float64]:
    """``n`` random poses ``[x, y, heading]`` where the robot's disc touches nothing."""
    simulator = Simulator(world, CommandLimits.for_world(world.size, 4.0, 0.03))
    rng = np.random.default_rng(seed)
    poses: list[tuple[float, float, float]] = []
    while len(poses) < n:
        x, y = rng.uniform(0.0, world.size, 2)
        heading = rng.uniform(-math.pi, math.pi)
        if not simulator.collides(Pose(x, y, heading)):
            poses.append((x, y, heading))
    return np.array(poses, dtype=np.float64)


class Direct:
    """The shortest direct open3d code for the same scans: rays in numpy, one ``cast_rays``."""

    def __init__(self, scene: WorldScene, bearings: NDArray[np.float64]) -> None:
        self.scene = scene.scene
        self.z = scene.z
        self.bearings = bearings

    def scan(self, x: float, y: float, heading: float) -> NDArray[np.float32]:
        """One scan: one ``cast_rays`` call of ``beams`` rays."""
        angles = heading + self.bearings
        rays = np.empty((angles.size, 6), dtype=np.float32)
        rays[:, 0] = x
        rays[:, 1] = y
        rays[:, 2] = self.z
        rays[:, 3] = np.cos(angles)
        rays[:, 4] = np.sin(angles)
        rays[:, 5] = 0.0
        t_hit: NDArray[np.float32] = self.scene.cast_rays(o3d.core.Tensor.from_numpy(rays))[
            "t_hit"
        ].numpy()
        return t_hit

    def batch(self, poses: NDArray[np.float64]) -> NDArray[np.float32]:
        """All scans of ``poses`` in one ``cast_rays`` call."""
        angles = poses[:, 2:3] + self.bearings
        rays = np.empty((*angles.shape, 6), dtype=np.float32)
        rays[..., 0] = poses[:, 0:1]
        rays[..., 1] = poses[:, 1:2]
        rays[..., 2] = self.z
        rays[..., 3] = np.cos(angles)
        rays[..., 4] = np.sin(angles)
        rays[..., 5] = 0.0
        t_hit: NDArray[np.float32] = self.scene.cast_rays(o3d.core.Tensor.from_numpy(rays))[
            "t_hit"
        ].numpy()
        return t_hit


def best_rate(run: Callable[[], None], scans: int, best: float) -> float:
    """Time one call of ``run`` (doing ``scans`` scans); return the best scans per second."""
    start = time.perf_counter()
    run()
    elapsed = time.perf_counter() - start
    return max(best, scans / elapsed)


def measure(repeat: int, quiet: bool) -> dict[str, Any]:
    """Build the world, the sensor and the direct code; time them side by side."""
    world = load_world("paper")
    scene = WorldScene(world)
    context = SensorContext(world, scene, rng_for(1, "sensor", "range1d"), None, 1)
    sensor: Sensor = PluginHost().build("sensor", "range1d", {}, context)
    bearings = sensor.sense(world.robot.start).bearings
    direct = Direct(scene, np.array(bearings))
    single = free_poses(world, SINGLE_SCANS, seed=11)
    single_poses = [Pose(float(x), float(y), float(h)) for x, y, h in single]
    single_rows = [(float(x), float(y), float(h)) for x, y, h in single]
    batch = free_poses(world, BATCH_SIZE, seed=12)

    # The two must see the same thing before their speeds mean anything.
    ours = sensor.sense_batch(batch).ranges
    theirs = direct.batch(batch).astype(np.float64)
    if not np.allclose(ours, theirs, rtol=1e-5, atol=1e-4):
        raise SystemExit("bench/sensor.py: range1d and the direct code disagree on the scans.")

    def sensor_single() -> None:
        for pose in single_poses:
            sensor.sense(pose)

    def direct_single() -> None:
        for x, y, h in single_rows:
            direct.scan(x, y, h)

    def sensor_batch() -> None:
        for _ in range(BATCH_CALLS):
            sensor.sense_batch(batch)

    def direct_batch() -> None:
        for _ in range(BATCH_CALLS):
            direct.batch(batch)

    cases: dict[str, tuple[Callable[[], None], int]] = {
        "single": (sensor_single, SINGLE_SCANS),
        "direct_single": (direct_single, SINGLE_SCANS),
        "batch": (sensor_batch, BATCH_CALLS * BATCH_SIZE),
        "direct_batch": (direct_batch, BATCH_CALLS * BATCH_SIZE),
    }
    for run, _ in cases.values():  # warm-up
        run()
    rates = dict.fromkeys(cases, 0.0)
    for _ in tqdm(range(repeat), desc="bench sensor", disable=quiet, file=sys.stderr):
        for name, (run, scans) in cases.items():
            rates[name] = best_rate(run, scans, rates[name])
    return {
        "world": world.name,
        "beams": sensor.info.beams,
        "single_scans_per_second": round(rates["single"], 1),
        "direct_single_scans_per_second": round(rates["direct_single"], 1),
        "ratio_single": round(rates["single"] / rates["direct_single"], 3),
        "batch_scans_per_second": round(rates["batch"], 1),
        "direct_batch_scans_per_second": round(rates["direct_batch"], 1),
        "ratio_batch": round(rates["batch"] / rates["direct_batch"], 3),
        "batch_size": BATCH_SIZE,
    }


def table(result: dict[str, Any]) -> str:
    """The result as a readable table."""
    rows = [
        (
            "single scans",
            result["single_scans_per_second"],
            result["direct_single_scans_per_second"],
            result["ratio_single"],
            0.5,
        ),
        (
            f"batch of {result['batch_size']}",
            result["batch_scans_per_second"],
            result["direct_batch_scans_per_second"],
            result["ratio_batch"],
            0.8,
        ),
    ]
    lines = [
        f"range1d on world {result['world']!r}, {result['beams']} beams (scans per second)",
        f"{'case':<16}{'range1d':>12}{'direct':>12}{'ratio':>8}{'target':>9}",
    ]
    for case, ours, theirs, ratio, target in rows:
        mark = "ok" if ratio >= target else "LOW"
        lines.append(
            f"{case:<16}{ours:>12,.0f}{theirs:>12,.0f}{ratio:>8.3f}{'>= ' + str(target):>9}  {mark}"
        )
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    """Run the benchmark; print one JSON object with ``--json``, else a table."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.add_argument("--repeat", type=int, default=5, help="passes; the best is kept")
    parser.add_argument("--quiet", action="store_true", help="no progress bar")
    args = parser.parse_args(argv)
    if args.repeat < 1:
        parser.error("--repeat must be at least 1")
    result = measure(args.repeat, args.quiet)
    print(json.dumps(result) if args.json else table(result))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
