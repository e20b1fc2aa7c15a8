"""The simulator: the robot's true pose, and the commands that change it.

A command is the paper's robot control: turn in place by ``turn`` radians, then move ``move``
straight ahead, with ``|turn| < max_turn`` and ``0 <= move < max_move``
(:class:`~viewatlas.core.contracts.CommandLimits`). The robot is a disc of radius
``world.robot.radius``. A move that would make the disc touch a wall or an obstacle edge is
shortened to stop a safety margin (``1e-6`` of the workspace size) before contact, and the step's
:class:`~viewatlas.world.events.StepDone` says so.

The contact distance is computed exactly: the disc's centre moving along a ray touches an edge
when the ray enters the edge's *capsule* (the set of points within the radius of the segment),
which is the union of a rectangle and two end discs. Every edge is tested at once in numpy.

The simulator knows nothing of sensors: it only holds and changes the true pose.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray
from psygnal import Signal

from viewatlas.core.contracts import Command, CommandLimits
from viewatlas.core.errors import WorldError
from viewatlas.core.geometry import polygon_distance, wrap_angle
from viewatlas.world.events import StepDone
from viewatlas.world.pose import Pose
from viewatlas.world.scene import WorldScene
from viewatlas.world.world import World

SAFETY_MARGIN = 1e-6
"""How far before contact a shortened move stops, as a fraction of the workspace size."""


class Simulator:
    """Holds the true pose of the robot in ``world`` and executes limited commands.

    Args:
        world: the world the robot drives in.
        limits: the command limits; :meth:`apply` rejects a command outside them.
        scene: the world extruded for open3d (used by :meth:`clearance`); built on first use
            when not given.
        start: the start pose; the world's robot start when not given.

    Raises:
        WorldError: the start pose collides with a wall or an obstacle.

    Signals:
        step_done: emitted with a :class:`~viewatlas.world.events.StepDone` after each command,
            once the pose has changed.
    """

    step_done = Signal(StepDone)

    def __init__(
        self,
        world: World,
        limits: CommandLimits,
        *,
        scene: WorldScene | None = None,
        start: Pose | None = None,
    ) -> None:
        self.world = world
        self.limits = limits
        self.radius = float(world.robot.radius)
        self.margin = SAFETY_MARGIN * world.size
        self._scene = scene
        seg = world.segments()
        self._a: NDArray[np.float64] = np.ascontiguousarray(seg[:, 0:2], dtype=np.float64)
        self._d: NDArray[np.float64] = np.ascontiguousarray(seg[:, 2:4] - seg[:, 0:2])
        length2 = np.einsum("ij,ij->i", self._d, self._d)
        self._length2: NDArray[np.float64] = np.where(length2 > 0.0, length2, 1.0)
        length = np.sqrt(self._length2)
        # Unit normals of the edges (left of the direction from a to b).
        self._normal: NDArray[np.float64] = (
            np.column_stack([-self._d[:, 1], self._d[:, 0]]) / (length[:, None])
        )
        # The obstacles as OpenCV contours, converted once: the inside test runs every step.
        self._contours = [
            np.asarray(p, dtype=np.float32).reshape(-1, 1, 2) for p in world.obstacles
        ]
        first = world.robot.start if start is None else start
        self._check_free(first, "start pose")
        self._pose = _normalised(first)
        self._steps = 0

    # ----------------------------------------------------------------------------- state

    @property
    def pose(self) -> Pose:
        """The robot's true pose."""
        return self._pose

    @property
    def steps(self) -> int:
        """The number of commands executed since the start or the last :meth:`reset`."""
        return self._steps

    @property
    def scene(self) -> WorldScene:
        """The open3d scene of the world (built on first use when none was given)."""
        if self._scene is None:
            self._scene = WorldScene(self.world)
        return self._scene

    def reset(self, pose: Pose | None = None) -> None:
        """Put the robot at ``pose`` (the world's start when ``None``) and zero the step count.

        Raises:
            WorldError: the robot's disc at ``pose`` collides with a wall or an obstacle.
        """
        target = self.world.robot.start if pose is None else pose
        self._check_free(target, "pose")
        self._pose = _normalised(target)
        self._steps = 0

    def _check_free(self, pose: Pose, what: str) -> None:
        if not (math.isfinite(pose.x) and math.isfinite(pose.y) and math.isfinite(pose.heading)):
            raise WorldError(f"the {what} {pose} of world {self.world.name!r} is not finite.")
        if self.collides(pose):
            raise WorldError(
                f"the {what} ({pose.x:g}, {pose.y:g}, {pose.heading_deg:g} deg) puts the robot "
                f"(radius {self.radius:g}) into a wall or an obstacle of world "
                f"{self.world.name!r}."
            )

    # ----------------------------------------------------------------------------- commands

    def apply(self, command: Command) -> StepDone:
        """Execute ``command``: turn in place, then move ahead until the move is done or the
        robot is about to touch a wall or an obstacle.

        Returns:
            The step's record (also emitted with :attr:`step_done`, after the pose changed).

        Raises:
            CommandError: the command is outside the limits.
        """
        self.limits.check(command)
        before = self._pose
        heading = wrap_angle(before.heading + command.turn)
        turned = Pose(before.x, before.y, heading)
        move = command.move
        shortened = False
        if move > 0.0:
            free = self.free_distance(turned)
            if move > free - self.margin:
                move = free - self.margin
                # A robot already stopped at the margin does not creep by rounding errors.
                move = move if move > 1e-3 * self.margin else 0.0
                shortened = True
        executed = Command(command.turn, move) if shortened else command
        after = Pose(
            before.x + move * math.cos(heading), before.y + move * math.sin(heading), heading
        )
        done = StepDone(
            step=self._steps,
            requested=command,
            executed=executed,
            shortened=shortened,
            before=before,
            pose=after,
        )
        self._pose = after
        self._steps += 1
        self.step_done.emit(done)
        return done

    # ----------------------------------------------------------------------------- geometry

    def free_distance(self, pose: Pose | None = None) -> float:
        """How far the robot can move straight ahead from ``pose`` before its disc touches a
        wall or an obstacle edge (exact, in world units).

        A disc that already touches an edge can still move away from it (or along it): only
        edges it would come closer to block it, with a free distance of 0.

        Args:
            pose: the pose to look ahead from; the true pose when ``None``.
        """
        p = self._pose if pose is None else pose
        px, py = p.x, p.y
        ux, uy = math.cos(p.heading), math.sin(p.heading)
        r = self.radius
        ax = self._a[:, 0]
        ay = self._a[:, 1]
        dx = self._d[:, 0]
        dy = self._d[:, 1]
        nx = self._normal[:, 0]
        ny = self._normal[:, 1]
        wx = px - ax
        wy = py - ay
        # Where the disc is now relative to each edge.
        lam0 = np.clip((wx * dx + wy * dy) / self._length2, 0.0, 1.0)
        cx = wx - lam0 * dx
        cy = wy - lam0 * dy
        dist2 = cx * cx + cy * cy
        inside = dist2 < r * r
        # The two long sides of each capsule: the edge's line shifted by +-r along its normal.
        s0 = wx * nx + wy * ny
        s1 = ux * nx + uy * ny
        side = np.sign(s0)
        approach = -side * s1
        with np.errstate(divide="ignore", invalid="ignore"):
            t_side = np.where(
                (approach > 0.0) & (np.abs(s0) >= r), (np.abs(s0) - r) / approach, np.inf
            )
        hit = np.isfinite(t_side)
        t_hit = np.where(hit, t_side, 0.0)
        lam = ((wx + t_hit * ux) * dx + (wy + t_hit * uy) * dy) / self._length2
        t_side = np.where(hit & (lam >= 0.0) & (lam <= 1.0), t_side, np.inf)
        # The two end discs of each capsule.
        t_ends = np.minimum(
            _ray_circle(wx, wy, ux, uy, r), _ray_circle(wx - dx, wy - dy, ux, uy, r)
        )
        t = np.minimum(t_side, t_ends)
        # A disc already overlapping an edge is blocked only when it moves closer to it.
        if inside.any():
            closer = (cx * ux + cy * uy) < 0.0
            t = np.where(inside, np.where(closer | (dist2 == 0.0), 0.0, np.inf), t)
        return float(max(0.0, float(t.min()))) if t.size else math.inf

    def clearance(self, points: NDArray[np.float64]) -> NDArray[np.float64]:
        """The distance of each ``(n, 2)`` point to the nearest wall or obstacle edge.

        Computed by open3d (:meth:`WorldScene.clearance`) in single precision: good to about
        ``1e-6`` of the workspace size.
        """
        pts = np.asarray(points, dtype=np.float64).reshape(-1, 2)
        return self.scene.clearance(pts)

    def collides(self, pose: Pose) -> bool:
        """Whether the robot's disc at ``pose`` overlaps an edge, lies inside an obstacle or
        lies outside the workspace (exact, in double precision)."""
        x, y = float(pose.x), float(pose.y)
        size = self.world.size
        if not (0.0 < x < size and 0.0 < y < size):
            return True
        wx = x - self._a[:, 0]
        wy = y - self._a[:, 1]
        dx = self._d[:, 0]
        dy = self._d[:, 1]
        lam = np.clip((wx * dx + wy * dy) / self._length2, 0.0, 1.0)
        dist2 = (wx - lam * dx) ** 2 + (wy - lam * dy) ** 2
        if float(dist2.min()) < self.radius * self.radius:
            return True
        return any(polygon_distance(contour, (x, y)) > 0.0 for contour in self._contours)


def _normalised(pose: Pose) -> Pose:
    """``pose`` with float coordinates and its heading in [-pi, pi) (kept as is when it is)."""
    heading = float(pose.heading)
    if not -math.pi <= heading < math.pi:
        heading = wrap_angle(heading)
    return Pose(float(pose.x), float(pose.y), heading)


def _ray_circle(
    wx: NDArray[np.float64], wy: NDArray[np.float64], ux: float, uy: float, r: float
) -> NDArray[np.float64]:
    """The distance along the unit ray ``u`` from offset ``w`` (ray origin minus circle centre)
    to where it enters the circle of radius ``r``; ``inf`` when it misses or starts inside."""
    b = wx * ux + wy * uy
    c = wx * wx + wy * wy - r * r
    disc = b * b - c
    ok = (disc >= 0.0) & (c >= 0.0) & (b < 0.0)
    root = np.sqrt(np.where(ok, disc, 0.0))
    return np.where(ok, -b - root, np.inf)
