"""The worlds, poses and views the kit's samples are made of.

Every sample is cast in a real world with the real ray caster (:class:`~viewatlas.world.scene.
WorldScene`), from a few fixed collision-free poses, so that what a plugin is checked on looks
like what a run gives it. The paper world is the
default (:func:`~viewatlas.testing.kit.paper_world`).
"""

from __future__ import annotations

import math
import weakref
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from viewatlas.core.contracts import Code, View
from viewatlas.core.geometry import polygon_contains
from viewatlas.testing.kit import paper_world

if TYPE_CHECKING:  # the scene loads open3d: only the checks that cast rays build one
    from viewatlas.world.scene import WorldScene
    from viewatlas.world.world import World

BEAMS = 181
"""The beams of the kit's range views, over :data:`FOV_DEG` degrees."""
FOV_DEG = 180.0
"""The field of view of the kit's range views (degrees)."""


_SCENES: weakref.WeakKeyDictionary[World, WorldScene] = weakref.WeakKeyDictionary()


def world_scene(world: World) -> WorldScene:
    """The ray-casting scene of ``world``, built once per world and shared."""
    from viewatlas.world.scene import WorldScene

    scene = _SCENES.get(world)
    if scene is None:
        scene = _SCENES[world] = WorldScene(world)
    return scene


_POSES: weakref.WeakKeyDictionary[World, NDArray[np.float64]] = weakref.WeakKeyDictionary()

_HEADINGS = (0.4, 2.3, -1.9, 4.0, -3.6, 1.1, 5.5, -0.7)
# Some headings lie outside [-pi, pi): a sensor that wraps them in place changes its input.


def sensor_poses(world: World | None = None, count: int = 6) -> NDArray[np.float64]:
    """A few fixed collision-free poses of ``world`` spread over it, rows ``[x, y, heading]``.

    The first is the robot's start pose. The others are chosen deterministically: among the
    points of a grid that lie outside every obstacle with a clearance of at least twice the
    robot's radius, each next one is the farthest from those already chosen. Some headings lie
    outside ``[-pi, pi)`` on purpose. Every call returns a fresh writeable array.

    Args:
        world: the world; the paper world when ``None``.
        count: how many poses (at most 1 + the number of free grid points).
    """
    world = paper_world() if world is None else world
    cached = _POSES.get(world)
    if cached is None or cached.shape[0] < count:
        cached = _POSES[world] = _spread_poses(world, max(count, len(_HEADINGS)))
    return np.array(cached[:count], dtype=np.float64)


def _spread_poses(world: World, count: int) -> NDArray[np.float64]:
    margin = 2.0 * world.robot.radius
    axis = np.linspace(margin, world.size - margin, 25)
    gx, gy = np.meshgrid(axis, axis)
    points = np.column_stack([gx.ravel(), gy.ravel()])
    free = world_scene(world).clearance(points) >= margin
    for polygon in world.obstacles:
        free &= ~polygon_contains(polygon, points)
    points = points[free]
    start = world.robot.start
    chosen = [np.array([start.x, start.y])]
    nearest = np.linalg.norm(points - chosen[0], axis=1)
    while len(chosen) < count and points.shape[0] and nearest.max() > 0.0:
        index = int(np.argmax(nearest))
        chosen.append(points[index])
        nearest = np.minimum(nearest, np.linalg.norm(points - points[index], axis=1))
    headings = [start.heading] + [_HEADINGS[i % len(_HEADINGS)] for i in range(len(chosen) - 1)]
    return np.column_stack([np.array(chosen), np.array(headings)])


def bearings_of(beams: int = BEAMS, fov_deg: float = FOV_DEG) -> NDArray[np.float64]:
    """``beams`` read-only bearings spread evenly over ``fov_deg`` degrees, centred ahead."""
    half = 0.5 * math.radians(fov_deg)
    bearings = np.linspace(-half, half, beams)
    bearings.flags.writeable = False
    return bearings


def range_views(world: World, poses: NDArray[np.float64]) -> list[View]:
    """Noise-free views of :data:`BEAMS` beams over :data:`FOV_DEG` degrees cast in ``world``
    at each row ``[x, y, heading]`` of ``poses``, no-returns as ``inf``, and a compass reading
    of ``0.1 * i`` on the ``i``-th."""
    bearings = bearings_of()
    angles = poses[:, 2:3] + bearings[None, :]
    directions = np.stack([np.cos(angles), np.sin(angles)], axis=-1).reshape(-1, 2)
    origins = np.repeat(poses[:, :2], bearings.size, axis=0)
    true = world_scene(world).cast(origins, directions).reshape(angles.shape)
    max_range = float(world.size * math.sqrt(2.0))
    return [
        View(np.where(row < max_range, row, np.inf), bearings, max_range, "inf", compass=0.1 * i)
        for i, row in enumerate(true)
    ]


def copy_code(code: Code, *, compass: bool = True) -> Code:
    """An equal code that is another object with arrays of its own (the outline's too), so
    that a plugin that changes what it is given cannot change the kit's samples; without
    ``compass``, the copy has no compass reading."""
    outline = None if code.outline is None else code.outline.copy()
    reading = code.compass if compass else None
    return Code(code.symbols, code.descriptors.copy(), code.fov, code.max_range, reading, outline)


__all__ = [
    "BEAMS",
    "FOV_DEG",
    "bearings_of",
    "copy_code",
    "range_views",
    "sensor_poses",
    "world_scene",
]
