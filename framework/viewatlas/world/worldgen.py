"""Random worlds, and worlds written as TOML.

:func:`random_world` makes a valid world with a closed loop route from a seed: first the loop,
then random obstacles placed where they keep clear of it. :func:`world_to_toml` and
:func:`write_world` write any world in the format :func:`~viewatlas.world.world.load_world`
reads, so that loading the file gives the same world back.

>>> from viewatlas.world.world import describe_world
>>> describe_world(random_world(3))  # doctest: +ELLIPSIS
"random-3: size 100, 7 obstacles, 1 route ('loop', closed, ... points), robot radius 1.5"
"""

from __future__ import annotations

import math
import re
import tomllib
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import tomli_w
from numpy.typing import NDArray

from viewatlas.core.atomic import write_text
from viewatlas.core.errors import WorldError
from viewatlas.core.geometry import angle_between, polygon_contains, signed_area
from viewatlas.world.pose import Pose
from viewatlas.world.world import (
    Robot,
    Route,
    World,
    crossing_edges,
    segment_distances,
    validate_world,
)

RADIUS_FRACTION = 0.015
"""The robot's radius in a random world, as a fraction of the size."""
ROUTE_CLEARANCE = 4.0
"""How many robot radii an obstacle keeps from the route's segments and the start."""
OBSTACLE_GAP = 3.0
"""How many robot radii two obstacles, or an obstacle and a wall, keep between them."""
MAX_CORNER_DEG = 90.0
"""The sharpest turn allowed at a leading point of the loop."""
DIGITS = 2
"""Coordinates of a random world are rounded to this many decimals (readable files)."""


def random_world(seed: int, *, size: float = 100.0, obstacles: int = 7) -> World:
    """A random valid world with a closed route ``"loop"``, the same for the same seed.

    The loop has 6 to 8 leading points on a jittered rounded rectangle (a superellipse) round
    the centre, counter-clockwise, with no turn sharper than 90 degrees; the robot starts at its
    first point heading along the first leg. Then ``obstacles`` random simple polygons (convex
    hulls, star shapes and turned rectangles of varied sizes) are placed by rejection: each
    keeps 4 robot radii from the route's segments and 3 from the walls and from the other
    obstacles. The robot's radius is 1.5 % of ``size``.

    Args:
        seed: the seed of the ``numpy.random.default_rng`` that makes every choice.
        size: the workspace size.
        obstacles: how many obstacles to place.

    Returns:
        The world, named ``random-<seed>``, already validated.

    Raises:
        WorldError: ``size`` or ``obstacles`` is out of range, or the obstacles do not fit.
    """
    where = f"random world (seed {seed})"
    if not (math.isfinite(size) and size > 0.0):
        raise WorldError(f"{where}: size is {size:g}; it must be greater than 0.")
    if obstacles < 0:
        raise WorldError(f"{where}: obstacles is {obstacles}; it must be 0 or more.")
    rng = np.random.default_rng(seed)
    radius = round(RADIUS_FRACTION * size, DIGITS + 1)
    points = _loop_points(rng, size)
    starts = points
    ends = np.roll(points, -1, axis=0)
    placed: list[NDArray[np.float64]] = []
    scale = 1.0
    failures = 0
    while len(placed) < obstacles:
        polygon = _random_polygon(rng, size, scale)
        if _fits(polygon, placed, starts, ends, size, radius):
            placed.append(polygon)
            failures = 0
            continue
        failures += 1
        if failures % 150 == 0:
            scale *= 0.85  # crowded: try smaller obstacles
        if failures > 1200:
            raise WorldError(
                f"{where}: only {len(placed)} of {obstacles} obstacles fit in a workspace of "
                f"size {size:g}; ask for fewer."
            )
    dx, dy = points[1] - points[0]
    heading = round(math.degrees(math.atan2(dy, dx)), DIGITS)
    start = Pose.from_degrees(float(points[0, 0]), float(points[0, 1]), heading)
    route = Route("loop", tuple((float(x), float(y)) for x, y in points), closed=True)
    world = World(
        name=f"random-{seed}",
        size=float(size),
        robot=Robot(start, radius),
        obstacles=tuple(placed),
        routes=(route,),
        wall_height=round(0.1 * size, DIGITS),
    )
    validate_world(world, where)
    return world


def _loop_points(rng: np.random.Generator, size: float) -> NDArray[np.float64]:
    """6 to 8 leading points on a jittered superellipse, no corner sharper than 90 degrees."""
    count = int(rng.integers(6, 9))
    while True:
        a = size * rng.uniform(0.30, 0.37)
        b = size * rng.uniform(0.30, 0.37)
        exponent = rng.uniform(2.0, 4.0)  # 2: an ellipse; larger: a rounded rectangle
        step = 2.0 * math.pi / count
        angles = rng.uniform(0.0, step) + step * np.arange(count)
        angles = angles + rng.uniform(-0.2, 0.2, count) * step
        stretch = 1.0 + rng.uniform(-0.06, 0.06, count)
        c, s = np.cos(angles), np.sin(angles)
        power = 2.0 / exponent
        x = 0.5 * size + a * stretch * np.sign(c) * np.power(np.abs(c), power)
        y = 0.5 * size + b * stretch * np.sign(s) * np.power(np.abs(s), power)
        points = np.asarray(np.round(np.column_stack([x, y]), DIGITS), dtype=np.float64)
        legs = np.roll(points, -1, axis=0) - points
        heading = np.arctan2(legs[:, 1], legs[:, 0])
        turn = np.degrees(angle_between(heading, np.roll(heading, 1)))
        if turn.max() <= MAX_CORNER_DEG and np.linalg.norm(legs, axis=1).min() > 0.1 * size:
            return points


def _random_polygon(rng: np.random.Generator, size: float, scale: float) -> NDArray[np.float64]:
    """A random simple polygon: a convex hull, a star shape or a turned rectangle."""
    r = size * scale * rng.uniform(0.035, 0.11)
    centre = rng.uniform(0.0, size, 2)
    kind = int(rng.integers(3))
    if kind == 0:  # the convex hull of random points in a disc
        t = rng.uniform(0.0, 2.0 * math.pi, 9)
        rho = r * np.sqrt(rng.uniform(0.3, 1.0, 9))
        cloud = np.column_stack([rho * np.cos(t), rho * np.sin(t)]).astype(np.float32)
        shape = cv2.convexHull(cloud).reshape(-1, 2).astype(np.float64)
    elif kind == 1:  # a star shape: sorted angles, random radii
        n = int(rng.integers(5, 10))
        t = np.sort(rng.uniform(0.0, 2.0 * math.pi, n))
        rho = r * rng.uniform(0.45, 1.0, n)
        shape = np.column_stack([rho * np.cos(t), rho * np.sin(t)])
    else:  # a rectangle, from square to thin wall, turned at random
        half = np.array([r, r * rng.uniform(0.15, 1.0)])
        corners = np.array([[-1.0, -1.0], [1.0, -1.0], [1.0, 1.0], [-1.0, 1.0]]) * half
        phi = rng.uniform(0.0, math.pi)
        turn = np.array([[math.cos(phi), -math.sin(phi)], [math.sin(phi), math.cos(phi)]])
        shape = corners @ turn.T
    polygon = np.round(centre + shape, DIGITS)
    polygon.flags.writeable = False
    return polygon


def _fits(
    polygon: NDArray[np.float64],
    placed: list[NDArray[np.float64]],
    starts: NDArray[np.float64],
    ends: NDArray[np.float64],
    size: float,
    radius: float,
) -> bool:
    """Whether ``polygon`` keeps its clearances from the walls, the route and the others."""
    gap = OBSTACLE_GAP * radius
    if polygon.min() < gap or polygon.max() > size - gap:
        return False
    if len(polygon) < 3 or abs(signed_area(polygon)) < (2.0 * radius) ** 2:
        return False
    if crossing_edges(polygon) is not None:  # a star whose angles leave a gap of half a turn
        return False
    if polygon_contains(polygon, starts).any():
        return False
    a, b = polygon, np.roll(polygon, -1, axis=0)
    if segment_distances(starts, ends, a, b).min() < ROUTE_CLEARANCE * radius:
        return False
    for other in placed:
        if segment_distances(a, b, other, np.roll(other, -1, axis=0)).min() < gap:
            return False
        if polygon_contains(other, a[:1]).any() or polygon_contains(polygon, other[:1]).any():
            return False
    return True


# --------------------------------------------------------------------------------- writing

_INNER_ARRAY = re.compile(r"\[\n((?:[ ]*[^\[\]\n]+,\n)+)[ ]*\]")


def _compact_inner_arrays(text: str) -> str:
    """Put every array of plain values on one line (tomli_w writes one value a line)."""

    def inline(match: re.Match[str]) -> str:
        items = [line.strip().removesuffix(",") for line in match.group(1).splitlines()]
        return "[" + ", ".join(items) + "]"

    return _INNER_ARRAY.sub(inline, text)


def world_to_toml(world: World, header: str) -> str:
    """``world`` as the text of a TOML world file, ``header`` as its leading comment.

    Every field is written, the wall height and the route's ``closed`` flag included, so that
    :func:`~viewatlas.world.world.load_world` reads back the same world (the start heading goes
    through degrees and back, to within 1e-12 radians). A PNG world is written with its traced
    polygons, as a plain TOML world.

    Args:
        world: the world to write.
        header: what the world is for; each of its lines becomes a ``#`` comment line.

    Returns:
        The file's text.
    """
    start = world.robot.start
    data: dict[str, Any] = {
        "name": world.name,
        "size": float(world.size),
        "wall_height": float(world.wall_height),
        "robot": {
            "start": [float(start.x), float(start.y), float(start.heading_deg)],
            "radius": float(world.robot.radius),
        },
        "obstacles": [
            {"polygon": [[float(x), float(y)] for x, y in polygon]} for polygon in world.obstacles
        ],
        "routes": [
            {
                "name": route.name,
                "points": [[float(x), float(y)] for x, y in route.points],
                "closed": bool(route.closed),
            }
            for route in world.routes
        ],
    }
    if not data["obstacles"]:
        del data["obstacles"]
    if not data["routes"]:
        del data["routes"]
    body = _compact_inner_arrays(tomli_w.dumps(data))
    if tomllib.loads(body) != data:  # pragma: no cover - guards the compaction above
        raise AssertionError("compacting the TOML arrays changed the data")
    lines = header.strip("\n").splitlines() or [f"The world {world.name!r}."]
    comment = "".join(f"# {line}".rstrip() + "\n" for line in lines)
    return comment + body


def write_world(world: World, path: Path | str, header: str) -> Path:
    """Write ``world`` to ``path`` as TOML (see :func:`world_to_toml`), atomically.

    Args:
        world: the world to write.
        path: the ``.toml`` file to write.
        header: what the world is for, written as the file's leading comment.

    Returns:
        The path written.
    """
    return write_text(path, world_to_toml(world, header))
