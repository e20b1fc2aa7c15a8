"""Synthetic rooms for the outline-based plugins' tests: walls as segments, ray cast from a pose
into a view's outline (the returns in the robot frame, x ahead, y to the left), as the
``singular-points`` encoder keeps it with ``outline_points``."""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from viewatlas.core.contracts import Code, Command, CommandLimits, CommandPair

Segments = NDArray[np.float64]
"""``(k, 4)`` wall segments ``x0, y0, x1, y1``."""


def polygon(points: list[tuple[float, float]]) -> Segments:
    """The closed polygon through ``points`` as wall segments."""
    p = np.asarray(points, dtype=np.float64)
    return np.column_stack([p, np.roll(p, -1, axis=0)])


ROOM = np.vstack(
    [
        polygon([(-3.0, -4.0), (9.0, -4.0), (9.0, 2.0), (6.0, 2.0), (6.0, 5.0), (-3.0, 5.0)]),
        polygon([(3.0, -2.0), (4.0, -2.0), (4.0, -1.0), (3.0, -1.0)]),  # a box in the room
    ]
)
"""An L-shaped room about 12 x 9 with a 1 x 1 box in it; the robot stands near the origin."""


def cast(
    x: float,
    y: float,
    heading: float,
    walls: Segments = ROOM,
    *,
    fov: float = math.pi,
    beams: int = 181,
    max_range: float = 40.0,
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """The bearings and ranges of ``beams`` beams over ``fov`` from a pose (``inf``: no
    return)."""
    if fov >= 2.0 * math.pi:
        bearings = np.linspace(-math.pi, math.pi, beams, endpoint=False)
    else:
        bearings = np.linspace(-fov / 2.0, fov / 2.0, beams)
    angle = bearings + heading
    dx, dy = np.cos(angle)[:, None], np.sin(angle)[:, None]
    x0, y0, x1, y1 = (walls[:, k][None, :] for k in range(4))
    ex, ey = x1 - x0, y1 - y0
    denom = dx * ey - dy * ex
    with np.errstate(divide="ignore", invalid="ignore"):
        t = ((x0 - x) * ey - (y0 - y) * ex) / denom
        u = ((x0 - x) * dy - (y0 - y) * dx) / denom
    hit = (np.abs(denom) > 1e-12) & (t > 1e-9) & (u >= 0.0) & (u <= 1.0)
    ranges = np.where(hit, t, np.inf).min(axis=1)
    ranges[ranges > max_range] = np.inf
    return bearings, ranges


def outline(
    x: float,
    y: float,
    heading: float,
    walls: Segments = ROOM,
    *,
    fov: float = math.pi,
    beams: int = 181,
    keep: int = 64,
    noise_rel: float = 0.0,
    rng: np.random.Generator | None = None,
) -> NDArray[np.float32]:
    """Up to ``keep`` returns of the view from a pose, evenly by beam, as ``(m, 2)`` points in
    the robot frame; ``noise_rel`` adds Gaussian range noise of that fraction of the range."""
    bearings, ranges = cast(x, y, heading, walls, fov=fov, beams=beams)
    if noise_rel:
        assert rng is not None
        ranges = ranges * (1.0 + rng.normal(0.0, noise_rel, ranges.shape))
    index = np.flatnonzero(np.isfinite(ranges))
    if len(index) > keep:
        index = index[np.linspace(0, len(index) - 1, keep).round().astype(np.intp)]
    b, r = bearings[index], ranges[index]
    return np.column_stack([r * np.cos(b), r * np.sin(b)]).astype(np.float32)


def code(points: NDArray[np.floating] | None, *, fov: float = math.pi) -> Code:
    """A code with no singular points and ``points`` as its outline."""
    outline_points = None if points is None else np.asarray(points, dtype=np.float32)
    return Code("", np.empty((0, 2), dtype=np.float32), fov, 40.0, None, outline_points)


def view_code(
    x: float,
    y: float,
    heading: float,
    walls: Segments = ROOM,
    *,
    fov: float = math.pi,
    keep: int = 64,
    noise_rel: float = 0.0,
    rng: np.random.Generator | None = None,
) -> Code:
    """The code of the view from a pose: no singular points, its outline only."""
    points = outline(x, y, heading, walls, fov=fov, keep=keep, noise_rel=noise_rel, rng=rng)
    return code(points, fov=fov)


def free_pose(rng: np.random.Generator) -> tuple[float, float, float]:
    """A random pose in :data:`ROOM`, at least 1 unit from its walls and its box."""
    while True:
        x, y = float(rng.uniform(-2.0, 5.0)), float(rng.uniform(-3.0, 4.0))
        if not (2.0 <= x <= 5.0 and -3.0 <= y <= 0.0):
            return x, y, float(rng.uniform(-math.pi, math.pi))


def pairs(
    count: int,
    rng: np.random.Generator,
    limits: CommandLimits,
    *,
    noise_rel: float = 0.0,
    keep: int = 64,
    sideways: float = 0.0,
    extra_turn: float = 0.0,
) -> list[CommandPair]:
    """``count`` cause-and-effect pairs in :data:`ROOM`: a random pose, a random command within
    ``limits`` (turn, then move ahead), the codes of the views before and after. ``sideways``
    moves the second pose that far to its left and ``extra_turn`` turns it further (radians):
    pairs no single command explains."""
    out = []
    for _ in range(count):
        x, y, h = free_pose(rng)
        command = Command(
            float(rng.uniform(-limits.max_turn, limits.max_turn)),
            float(rng.uniform(0.0, limits.max_move)),
        )
        h1 = h + command.turn
        x1 = x + command.move * math.cos(h1) - sideways * math.sin(h1)
        y1 = y + command.move * math.sin(h1) + sideways * math.cos(h1)
        before = view_code(x, y, h, keep=keep, noise_rel=noise_rel, rng=rng)
        after = view_code(x1, y1, h1 + extra_turn, keep=keep, noise_rel=noise_rel, rng=rng)
        out.append(CommandPair(before, command, after))
    return out
