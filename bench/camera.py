"""Benchmark of the sensor ``camera-cv``: its recovered ranges against the true ones.

On the paper world, at 100 random collision-free poses, ``camera-cv`` (built by the plugin
host exactly as a run builds it, default options: a 320 x 240 image over 90 degrees, one beam
per column, no pixel noise) renders its image and recovers a range per column. The true range
at the same bearings comes from one ``WorldScene.cast`` call per pose (what ``range1d`` casts).

Over the beams where both have a return it reports the relative error
``|recovered - true| / true``: its median and 95th percentile (targets: median <= 0.01,
p95 <= 0.05), the share of beams that have a true return but no usable range in the image
(``no_range_fraction``: mostly walls so near that they leave the image at the top and the
bottom), the share with no true return within max range, and the frames per second of
rendering plus conversion. The same figures follow for supersampling 2 and 4 (keys with
suffixes ``_ss2`` and ``_ss4``), measured on the same poses.

Usage::

    .venv/bin/python bench/camera.py [--json] [--quiet] [--poses N]
"""

from __future__ import annotations

import argparse
import json
import math
import time
from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray
from tqdm import tqdm

from viewatlas.core.config import load_config
from viewatlas.host import PluginHost
from viewatlas.runs.session import Session
from viewatlas.world.pose import Pose
from viewatlas.world.world import load_world
from viewatlas_plugins.camera_cv import CameraCV

POSES = 100
SEED = 21
SUPERSAMPLES = (1, 2, 4)


def free_poses(session: Session, n: int, seed: int) -> NDArray[np.float64]:
    """``n`` random poses ``[x, y, heading]`` where the robot's disc touches nothing."""
    rng = np.random.default_rng(seed)
    size = session.world.size
    poses: list[tuple[float, float, float]] = []
    while len(poses) < n:
        x, y = rng.uniform(0.0, size, 2)
        heading = rng.uniform(-math.pi, math.pi)
        if not session.simulator.collides(Pose(x, y, heading)):
            poses.append((x, y, heading))
    return np.array(poses, dtype=np.float64)


def measure_one(supersample: int, poses: NDArray[np.float64], quiet: bool) -> dict[str, Any]:
    """The error figures and frame rate of ``camera-cv`` with ``supersample`` at ``poses``."""
    config = load_config(
        None, ["sensor.use=camera-cv", f"sensor.supersample={supersample}", "observers.use=[]"]
    )
    session = Session(config, PluginHost(), load_world("paper"))
    sensor = session.sensor
    sensor.sense(Pose(*poses[0]))  # warm-up
    errors: list[NDArray[np.float64]] = []
    no_range = 0
    true_misses = 0
    beams = 0
    elapsed = 0.0
    for x, y, heading in tqdm(poses, desc=f"supersample {supersample}", disable=quiet):
        start = time.perf_counter()
        view = sensor.sense(Pose(float(x), float(y), float(heading)))
        elapsed += time.perf_counter() - start
        angles = heading + view.bearings
        origins = np.repeat([[x, y]], angles.shape[0], axis=0)
        directions = np.column_stack([np.cos(angles), np.sin(angles)])
        true = session.scene.cast(origins, directions)
        true[true >= view.max_range] = np.inf
        both = np.isfinite(true) & np.isfinite(view.ranges)
        errors.append(np.abs(view.ranges[both] - true[both]) / true[both])
        no_range += int((np.isfinite(true) & ~np.isfinite(view.ranges)).sum())
        true_misses += int((~np.isfinite(true)).sum())
        beams += both.shape[0]
    error = np.concatenate(errors)
    return {
        "median_rel_error": round(float(np.median(error)), 5),
        "p95_rel_error": round(float(np.percentile(error, 95)), 5),
        "max_rel_error": round(float(error.max()), 4),
        "no_range_fraction": round(no_range / beams, 4),
        "true_no_return_fraction": round(true_misses / beams, 4),
        "frames_per_second": round(poses.shape[0] / elapsed, 2),
    }


def measure(n: int, quiet: bool) -> dict[str, Any]:
    """All the figures: the default (supersample 1) first, then 2 and 4 with suffixes."""
    config = load_config(None, ["sensor.use=camera-cv", "observers.use=[]"])
    session = Session(config, PluginHost(), load_world("paper"))
    poses = free_poses(session, n, SEED)
    sensor = session.sensor
    if not isinstance(sensor, CameraCV):
        raise TypeError(f"sensor.use=camera-cv built a {type(sensor).__name__}")
    info = sensor.info
    result: dict[str, Any] = {
        "world": "paper",
        "poses": n,
        "beams": info.beams,
        "image": [sensor.options.width, sensor.options.height],
        "hfov_deg": round(math.degrees(info.fov), 3),
    }
    for k in SUPERSAMPLES:
        figures = measure_one(k, poses, quiet)
        suffix = "" if k == 1 else f"_ss{k}"
        result.update({f"{key}{suffix}": value for key, value in figures.items()})
    return result


def table(result: dict[str, Any]) -> str:
    """The result as a readable table."""
    lines = [
        f"camera-cv on world {result['world']!r}, {result['poses']} poses, "
        f"{result['image'][0]} x {result['image'][1]} image, {result['beams']} beams",
        f"{'supersample':<12}{'median':>9}{'p95':>9}{'max':>9}{'no range':>10}{'fps':>8}",
    ]
    for k in SUPERSAMPLES:
        s = "" if k == 1 else f"_ss{k}"
        lines.append(
            f"{k:<12}{result['median_rel_error' + s]:>9.4f}{result['p95_rel_error' + s]:>9.4f}"
            f"{result['max_rel_error' + s]:>9.3f}{result['no_range_fraction' + s]:>10.4f}"
            f"{result['frames_per_second' + s]:>8.1f}"
        )
    lines.append("targets: median <= 0.01, p95 <= 0.05 (relative range error)")
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    """Run the benchmark; print one JSON object with ``--json``, else a table."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.add_argument("--quiet", action="store_true", help="no progress bar")
    parser.add_argument("--poses", type=int, default=POSES, help="random poses measured")
    args = parser.parse_args(argv)
    if args.poses < 1:
        parser.error("--poses must be at least 1")
    result = measure(args.poses, args.quiet)
    print(json.dumps(result) if args.json else table(result))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
