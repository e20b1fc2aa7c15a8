"""Drivers: where the robot's commands come from.

A driver turns the true pose into the next command, so it lives on the simulator side of the
coordinate firewall. Four drivers ship:

- :class:`LoopDriver` (``loop``) follows a route's leading points in order, lap after lap;
- ``coverage`` is the loop driver on a tour that :func:`coverage_route` plans over the whole
  free space (boustrophedon lanes), for learning without a route;
- :class:`RandomDriver` (``random``) drives a random continuous collision-free trajectory;
- :class:`ScriptDriver` (``script``) reads the commands from a text file.

:func:`make_driver` builds the one the configuration's ``[driver]`` table names. See
``docs/simulator.md`` for the command model and the script file format.
"""

from __future__ import annotations

import math
import re
from collections.abc import Iterable
from pathlib import Path
from typing import Protocol, runtime_checkable

import networkx as nx
import numpy as np

from viewatlas.core.config import DEFAULT_SOURCE, DIRECTIONS, DRIVERS, SET_SOURCE, Config
from viewatlas.core.contracts import Command, CommandLimits
from viewatlas.core.errors import CommandError, ConfigError, WorldError
from viewatlas.core.files import read_text
from viewatlas.core.geometry import wrap_angle
from viewatlas.core.seeding import rng_for
from viewatlas.world.pose import Pose
from viewatlas.world.simulator import Simulator
from viewatlas.world.world import Route, World

ROUTE_DRIVERS = ("loop", "coverage")
"""The drivers that follow a route (:func:`driven_route`), with the loop driver."""

DEFAULT_RANDOM_STEPS = 5000
"""Commands the random driver runs when the configuration's ``driver.steps`` is 0."""


@runtime_checkable
class Driver(Protocol):
    """Where the commands of a run come from.

    Attributes:
        laps_done: the laps of a route completed so far (always 0 for drivers without laps).
    """

    laps_done: int

    def next_command(self, pose: Pose) -> Command | None:
        """The next command, given the robot's true ``pose``; ``None`` when the drive is over."""
        ...


# --------------------------------------------------------------------------------------------
# loop


class LoopDriver:
    """Follows the leading points of ``route`` in order, for ``laps`` laps.

    Each leading point becomes as many limited commands as it needs. The controller pursues
    the current leading point: it turns toward it (clipped to the turn limit) and moves ahead,
    slowing down while it turns so that each corner is driven as an arc, a fillet of radius up
    to ``corner_speed * max_move / max_turn`` tangent to both legs (about 28 units with the
    paper's limits on a 100-unit world). It switches to the next leading point when it comes
    within the point's *reach radius*, the distance from the corner at which that fillet
    starts (at least ``max_move``, at most half of either leg, small at sharp corners).

    A closed route returns from its last point to its first. An open route is driven there and
    back: first to last, then back through the points to the first. A lap is completed each
    time the robot gets back to the first point after visiting all the others; the robot
    normally starts at or near the first point. ``direction`` says which way round: the
    route's order (``"forward"``), the other way (``"reverse"``: first point, then the last,
    back to the second), or ``"both"``: forward and reverse lap by lap, turning round at the
    first point, so that every leg is driven both ways.

    Args:
        route: the route to follow.
        limits: the command limits.
        laps: the laps to drive (ignored when ``steps > 0``).
        steps: when > 0, drive exactly this many commands instead.
        simulator: the simulator, to tell a blocked route from a slow one.
        corner_speed: the fraction of the largest move driven while turning at the turn limit;
            it sets the corner radius (smaller: tighter corners and more commands a lap).
        direction: ``"forward"``, ``"reverse"`` or ``"both"`` (alternate lap by lap).

    Attributes:
        laps_done: the laps completed so far.
        commands_issued: the commands given so far.
        corner_radius: the radius of the arcs corners are driven on, in world units.
        patience: the commands without progress toward a leading point after which the route
            is declared impossible to drive.

    Raises:
        CommandError: while driving, the robot makes no progress toward a leading point for
            many commands (the route cannot be driven).
    """

    def __init__(
        self,
        route: Route,
        limits: CommandLimits,
        *,
        laps: int,
        steps: int = 0,
        simulator: Simulator,
        corner_speed: float = 0.65,
        direction: str = "forward",
    ) -> None:
        if direction not in DIRECTIONS:
            raise ValueError(f"direction must be one of {', '.join(DIRECTIONS)}, not {direction!r}")
        if laps < 0 or steps < 0:
            raise ValueError(f"laps and steps must be >= 0, not {laps} and {steps}")
        if not 0.0 < corner_speed <= 1.0:
            raise ValueError(f"corner_speed must be in (0, 1], not {corner_speed}")
        points = np.asarray(route.points, dtype=np.float64).reshape(-1, 2)
        if points.shape[0] < 2:
            raise CommandError(
                f"route {route.name!r} has {points.shape[0]} leading point(s); "
                "the loop driver needs at least 2."
            )
        self.route = route
        self.limits = limits
        self.laps = laps
        self.steps = steps
        self.simulator = simulator
        self.laps_done = 0
        self.commands_issued = 0
        # The driving orders as indices into the route's points: an open route there and
        # back; the reverse order starts at the same first point and goes the other way.
        n = points.shape[0]
        forward = list(range(n)) if route.closed else [*range(n), *range(n - 2, 0, -1)]
        backward = [forward[0], *reversed(forward[1:])]
        self.direction = direction
        self._orders = [backward, forward] if direction == "reverse" else [forward, backward]
        self.corner_speed = corner_speed
        self.corner_radius = corner_speed * limits.max_move / limits.max_turn
        self._ways = [
            (order, [(float(points[i, 0]), float(points[i, 1])) for i in order])
            for order in self._orders
        ]
        self._reaches = [
            self._clear_reaches(
                way_points, self._reach_radii(way_points, self.corner_radius, limits.max_move)
            )
            for _, way_points in self._ways
        ]
        self._way = 0
        self._order, self._points = self._ways[0]
        self._reach = self._reaches[0]
        self._target = 0
        self._visited: set[int] = set()
        self._started = False
        self._commands_since_lap = 0
        self._best = math.inf
        self._no_progress = 0
        # Turning half round in place takes pi / max_turn commands: allow that several times.
        self.patience = 3 * math.ceil(math.pi / limits.max_turn) + 20

    @staticmethod
    def _reach_radii(
        points: list[tuple[float, float]], radius: float, min_reach: float
    ) -> list[float]:
        """The reach radius of each leading point of the (closed) driving order."""
        n = len(points)
        reach: list[float] = []
        for k in range(n):
            a, b, c = points[k - 1], points[k], points[(k + 1) % n]
            leg_in = math.hypot(b[0] - a[0], b[1] - a[1])
            leg_out = math.hypot(c[0] - b[0], c[1] - b[1])
            if leg_in == 0.0 or leg_out == 0.0:
                reach.append(min_reach)
                continue
            phi = abs(
                wrap_angle(
                    math.atan2(c[1] - b[1], c[0] - b[0]) - math.atan2(b[1] - a[1], b[0] - a[0])
                )
            )
            # The fillet of the corner radius starts radius * tan(phi / 2) before the corner;
            # for corners sharper than a right angle, sqrt(2) radius cos(phi / 2) keeps it
            # near the corner (a reversal is driven by turning in place at the point).
            fillet = min(radius * math.tan(phi / 2.0), math.sqrt(2.0) * radius * math.cos(phi / 2))
            reach.append(max(min_reach, min(fillet, 0.5 * leg_in, 0.5 * leg_out)))
        return reach

    def _clear_reaches(self, points: list[tuple[float, float]], reach: list[float]) -> list[float]:
        """Shrink the reach of each corner whose arc would pass near an obstacle.

        The robot leaves a leg at the reach radius and drives a fillet tangent to both legs;
        a larger reach is a wider arc that cuts further into the corner. Where the arc comes
        within two robot radii of a wall or an obstacle (an obstacle standing in the corner,
        a non-convex one reaching into it), the reach shrinks (down to one largest move), so
        that the robot drives nearer the corner and turns there on a tighter arc: moving
        less per command while turning, as the command limits allow.
        """
        margin = 2.0 * self.simulator.radius
        clear: list[float] = []
        for k, r in enumerate(reach):
            while r > self.limits.max_move and not self._arc_is_clear(points, k, r, margin):
                r = max(self.limits.max_move, 0.6 * r)
            clear.append(r)
        return clear

    def _arc_is_clear(
        self, points: list[tuple[float, float]], k: int, reach: float, margin: float
    ) -> bool:
        """Whether the fillet of corner ``k`` with tangent length ``reach`` keeps ``margin``
        from every wall and obstacle."""
        n = len(points)
        a, b, c = (np.array(points[i % n], dtype=np.float64) for i in (k - 1, k, k + 1))
        u_in, u_out = b - a, c - b
        if not (np.hypot(*u_in) and np.hypot(*u_out)):
            return True
        u_in, u_out = u_in / np.hypot(*u_in), u_out / np.hypot(*u_out)
        turn = wrap_angle(math.atan2(u_out[1], u_out[0]) - math.atan2(u_in[1], u_in[0]))
        start, end = b - reach * u_in, b + reach * u_out
        if abs(turn) < 1e-6 or abs(abs(turn) - math.pi) < 1e-6:
            samples = np.linspace(start, end, 12)
        else:
            rho = reach / math.tan(0.5 * abs(turn))
            side = math.copysign(1.0, turn)
            centre = start + rho * side * np.array([-u_in[1], u_in[0]])
            a0 = math.atan2(*(start - centre)[::-1])
            angles = a0 + side * np.linspace(0.0, abs(turn), 12)
            samples = centre + rho * np.column_stack([np.cos(angles), np.sin(angles)])
        return bool((self.simulator.clearance(samples) >= margin).all())

    @property
    def target(self) -> tuple[float, float]:
        """The leading point the robot drives to now."""
        return self._points[self._target]

    def _within_reach(self, pose: Pose, k: int) -> bool:
        x, y = self._points[k]
        return math.hypot(x - pose.x, y - pose.y) <= self._reach[k] * (1.0 + 1e-9)

    def _land_on_reach(self, pose: Pose, command: Command) -> Command:
        """Shorten a move that would enter the current point's reach circle so that it ends
        exactly on the circle: the switch to the next point then happens at the same place
        every lap, and laps repeat."""
        tx, ty = self._points[self._target]
        heading = pose.heading + command.turn
        ux, uy = math.cos(heading), math.sin(heading)
        wx, wy = pose.x - tx, pose.y - ty
        reach = self._reach[self._target]
        # |w + m u| = reach: m^2 + 2 b m + c = 0 with b = w.u, c = |w|^2 - reach^2 > 0.
        b = wx * ux + wy * uy
        c = wx * wx + wy * wy - reach * reach
        disc = b * b - c
        if c <= 0.0 or b >= 0.0 or disc < 0.0:
            return command
        entry = -b - math.sqrt(disc)
        if entry >= command.move:
            return command
        return Command(command.turn, max(0.0, entry))

    def _advance(self, pose: Pose) -> None:
        """Switch to the next leading point while the current one is within reach."""
        m = len(self._order)
        if not self._started:
            self._started = True
            if self._within_reach(pose, 0):
                self._visited.add(0)
                self._target = 1 % m
        for _ in range(m):
            if not self._within_reach(pose, self._target):
                break
            if self._target == 0:
                if set(range(1, m)) <= self._visited and self._commands_since_lap > 0:
                    self.laps_done += 1
                    self._commands_since_lap = 0
                    if self.direction == "both":
                        self._turn_round()
                self._visited = {0}
            else:
                self._visited.add(self._target)
            self._target = (self._target + 1) % m
            self._best = math.inf
            self._no_progress = 0

    @property
    def at_lap_start(self) -> bool:
        """Whether the robot stands where a lap starts: before the first command, or right
        after completing a lap."""
        return self._commands_since_lap == 0

    def continuing(self, laps: int) -> LoopDriver:
        """A driver of ``laps`` laps on from where this one stopped mid-lap: the same route,
        the same way round, toward the same leading point. The lap in progress is finished
        first and not counted, so the laps counted are whole ones (a driver built anew would
        head back to the route's first point, which may lie behind the robot)."""
        driver = LoopDriver(
            self.route,
            self.limits,
            laps=laps,
            simulator=self.simulator,
            corner_speed=self.corner_speed,
            direction=self.direction,
        )
        driver._way = self._way
        driver._order, driver._points = driver._ways[driver._way]
        driver._reach = driver._reaches[driver._way]
        driver._target = self._target
        driver._started = self._started
        return driver

    def _turn_round(self) -> None:
        """Drive the next lap the other way round (``direction = "both"``)."""
        self._way = 1 - self._way
        self._order, self._points = self._ways[self._way]
        self._reach = self._reaches[self._way]

    def _finished(self) -> bool:
        if self.steps > 0:
            return self.commands_issued >= self.steps
        return self.laps_done >= self.laps

    def next_command(self, pose: Pose) -> Command | None:
        """The next pursuit command toward the current leading point, or ``None`` after the
        last lap (or the last of ``steps`` commands).

        Raises:
            CommandError: the robot has made no progress toward the leading point for
                :attr:`patience` commands.
        """
        self._advance(pose)
        if self._finished():
            return None
        tx, ty = self._points[self._target]
        dx, dy = tx - pose.x, ty - pose.y
        distance = math.hypot(dx, dy)
        self._check_progress(pose, distance)
        error = wrap_angle(math.atan2(dy, dx) - pose.heading)
        lim = self.limits
        move = lim.max_move
        if abs(error) > lim.max_turn:
            move = min(move, self._corner_radius(pose, error) * lim.max_turn)
            # Pure pursuit: the arc through the point must be within the turning limit.
            move = min(move, lim.max_turn * distance / (2.0 * abs(math.sin(error))))
            if abs(error) > 0.5 * math.pi:
                move = min(move, lim.max_move * max(0.0, 1.0 + math.cos(error)))
        command = lim.clip(error, min(move, distance))
        command = self._land_on_reach(pose, command)
        self.commands_issued += 1
        self._commands_since_lap += 1
        return command

    def _corner_radius(self, pose: Pose, error: float) -> float:
        """The radius of the arc that starts at ``pose`` tangent to the heading and ends
        tangent to the leg leading to the current point (0 when the robot is on that leg)."""
        k = self._target
        ax, ay = self._points[k - 1]
        bx, by = self._points[k]
        leg = math.hypot(bx - ax, by - ay)
        if leg == 0.0:
            return 0.0
        # Left normal of the leg, the robot's offset from it and the heading's left normal.
        nx, ny = -(by - ay) / leg, (bx - ax) / leg
        offset = (pose.x - ax) * nx + (pose.y - ay) * ny
        hx, hy = -math.sin(pose.heading), math.cos(pose.heading)
        side = math.copysign(1.0, offset)
        denominator = 1.0 - math.copysign(1.0, error) * side * (hx * nx + hy * ny)
        if denominator <= 1e-12:
            return math.inf
        return abs(offset) / denominator

    def _check_progress(self, pose: Pose, distance: float) -> None:
        if distance < self._best - 1e-3 * self.limits.max_move:
            self._best = distance
            self._no_progress = 0
            return
        self._no_progress += 1
        if self._no_progress < self.patience:
            return
        k = self._order[self._target]
        x, y = self._points[self._target]
        ahead = self.simulator.free_distance(pose)
        why = (
            "it is blocked by a wall or an obstacle"
            if ahead < self.limits.max_move
            else "it cannot get closer"
        )
        raise CommandError(
            f"route {self.route.name!r} cannot be driven: the robot made no progress toward "
            f"leading point {k + 1} ({x:g}, {y:g}) in {self.patience} commands, {why} at "
            f"({pose.x:.2f}, {pose.y:.2f})."
        )


# --------------------------------------------------------------------------------------------
# coverage

COVERAGE_ROUTE = "coverage"
"""The name of the route :func:`coverage_route` plans (in messages and ``run.json``)."""


def coverage_route(simulator: Simulator, spacing: float) -> Route:
    """A closed tour over the free space of the simulator's world, for the ``coverage`` driver.

    The tour is a boustrophedon over a square grid of places ``spacing`` world units apart:
    row by row from the bottom, left to right and back, it goes to the next place not yet
    passed, on the shortest way (networkx A*) through the grid's free places. A place is free
    when the robot's disc there keeps two robot radii from every wall and obstacle; two
    neighbouring places (8-neighbours) are linked when the whole segment between them keeps that
    margin too. The tour starts at the robot's start position, covers every place of the grid
    reachable from there, and returns. Straight runs are joined into one leg, so the loop driver
    drives each lane as one leg and each lane change as two corners.

    Args:
        simulator: the simulator of the world (the tour starts at its robot's start).
        spacing: the distance between lanes (and between places along a lane), world units.

    Raises:
        WorldError: no free place of the grid can be reached from the robot's start in a
            straight line (the grid is too coarse for this world's free space).
    """
    world = simulator.world
    if not (math.isfinite(spacing) and 0.0 < spacing < world.size):
        raise ValueError(f"spacing must be in (0, {world.size:g}), not {spacing}")
    margin = 2.0 * simulator.radius
    n = max(1, int(world.size // spacing))
    offset = 0.5 * (world.size - (n - 1) * spacing)
    axis = offset + spacing * np.arange(n)
    gx, gy = np.meshgrid(axis, axis, indexing="xy")
    places = np.column_stack([gx.ravel(), gy.ravel()])
    clear = simulator.clearance(places) >= margin
    free = [
        (i, j)
        for i in range(n)
        for j in range(n)
        if clear[j * n + i] and not simulator.collides(Pose(float(axis[i]), float(axis[j]), 0.0))
    ]
    start = world.robot.start
    here = np.array([start.x, start.y])

    def point(cell: tuple[int, int]) -> np.ndarray:
        return np.array([axis[cell[0]], axis[cell[1]]])

    def segment_clear(a: np.ndarray, b: np.ndarray) -> bool:
        samples = max(2, math.ceil(float(np.hypot(*(b - a))) / (0.25 * margin)) + 1)
        line = a + np.linspace(0.0, 1.0, samples)[:, None] * (b - a)
        return bool((simulator.clearance(line) >= margin).all())

    grid = nx.Graph()
    grid.add_nodes_from(free)
    free_set = set(free)
    for i, j in free:
        for di, dj in ((1, 0), (0, 1), (1, 1), (1, -1)):
            other = (i + di, j + dj)
            if other in free_set and segment_clear(point((i, j)), point(other)):
                grid.add_edge((i, j), other, weight=spacing * math.hypot(di, dj))
    entries = sorted(free, key=lambda c: float(np.hypot(*(point(c) - here))))
    entry = next((c for c in entries if segment_clear(here, point(c))), None)
    if entry is None:
        raise WorldError(
            f"world {world.name!r}: no place of the coverage grid ({spacing:g} units apart) can "
            f"be reached from the robot's start ({start.x:g}, {start.y:g}); try a smaller "
            "driver.spacing."
        )
    reachable = nx.node_connected_component(grid, entry)
    # Boustrophedon: rows from the bottom, alternately left to right and right to left.
    order = sorted(reachable, key=lambda c: (c[1], c[0] if c[1] % 2 == 0 else -c[0]))

    def distance(a: tuple[int, int], b: tuple[int, int]) -> float:
        return spacing * math.hypot(a[0] - b[0], a[1] - b[1])

    cells = [entry]
    passed = {entry}
    for cell in order:
        if cell in passed:
            continue
        way = nx.astar_path(grid, cells[-1], cell, heuristic=distance, weight="weight")
        cells.extend(way[1:])
        passed.update(way)
    if cells[-1] != entry:
        way = nx.astar_path(grid, cells[-1], entry, heuristic=distance, weight="weight")
        cells.extend(way[1:-1])
    tour = [here, *(point(c) for c in cells)]
    return Route(COVERAGE_ROUTE, _joined_legs(tour), closed=True)


def _joined_legs(points: list[np.ndarray]) -> tuple[tuple[float, float], ...]:
    """The points of a closed polyline without those inside a straight run (same direction
    in and out), so that a straight run is one leg."""
    kept: list[np.ndarray] = []
    for p in points:
        if kept and np.allclose(p, kept[-1]):
            continue
        if len(kept) >= 2:
            a, b = kept[-2], kept[-1]
            u, v = b - a, p - b
            if abs(u[0] * v[1] - u[1] * v[0]) < 1e-9 * float(np.hypot(*u) * np.hypot(*v)) and (
                float(u @ v) > 0.0
            ):
                kept[-1] = p
                continue
        kept.append(p)
    return tuple((float(p[0]), float(p[1])) for p in kept)


# --------------------------------------------------------------------------------------------
# random


class RandomDriver:
    """A random continuous collision-free trajectory of ``steps`` commands.

    The turn is a random walk of the turn rate within the turn limit (pulled gently back toward
    straight ahead), the move a random walk between a fifth of the largest move and the
    largest. Before each command the driver looks ahead with
    :meth:`Simulator.free_distance`: when less than ``lookahead`` (4 largest moves) is free
    ahead, it turns away at the turn limit, toward the side with more room and consistently
    until the way is free again (1.5 lookaheads free; half as much after each full revolution,
    in a pocket), slowing down so that the move always stops well before contact. Commands are
    therefore almost never shortened by the simulator.

    The same generator state gives the same commands from the same poses.

    Args:
        limits: the command limits.
        simulator: the simulator, for looking ahead.
        rng: the driver's own random generator.
        steps: the number of commands to drive.
    """

    def __init__(
        self,
        limits: CommandLimits,
        simulator: Simulator,
        rng: np.random.Generator,
        *,
        steps: int,
    ) -> None:
        if steps < 0:
            raise ValueError(f"steps must be >= 0, not {steps}")
        self.limits = limits
        self.simulator = simulator
        self.rng = rng
        self.steps = steps
        self.laps_done = 0
        self.commands_issued = 0
        self.lookahead = 4.0 * limits.max_move
        self.turn_rate = 0.0
        self.speed = 0.6
        self._avoid = 0.0  # the side (+1 left, -1 right) being turned to, 0 when not avoiding
        self._avoiding = 0  # commands since the avoiding turn began

    def _room(self, pose: Pose, side: float) -> float:
        """How much room there is on one side (+1 left, -1 right): the free distances at 30,
        60 and 90 degrees to that side, each counted up to four lookaheads."""
        angles = (math.pi / 6, math.pi / 3, math.pi / 2)
        return sum(
            min(
                self.lookahead * 4,
                self.simulator.free_distance(Pose(pose.x, pose.y, pose.heading + side * a)),
            )
            for a in angles
        )

    def next_command(self, pose: Pose) -> Command | None:
        """The next random command, or ``None`` after ``steps`` commands."""
        if self.commands_issued >= self.steps:
            return None
        lim = self.limits
        t_max = lim.max_turn * (1.0 - 1e-6)
        # Draw the same random numbers every step, whatever branch is taken.
        d_turn, d_speed = self.rng.normal(0.0, 1.0, size=2)
        self.turn_rate = float(
            np.clip(0.97 * self.turn_rate + 0.25 * lim.max_turn * d_turn, -t_max, t_max)
        )
        self.speed = float(np.clip(self.speed + 0.1 * d_speed, 0.2, 1.0))
        turn = self.turn_rate
        ahead = self.simulator.free_distance(Pose(pose.x, pose.y, pose.heading + turn))
        if self._avoid == 0.0 and ahead < self.lookahead:
            left = self._room(pose, 1.0)
            right = self._room(pose, -1.0)
            self._avoid = 1.0 if left >= right else -1.0
            self._avoiding = 0
        if self._avoid != 0.0:
            turn = self._avoid * t_max
            ahead = self.simulator.free_distance(Pose(pose.x, pose.y, pose.heading + turn))
            # In a pocket with no such free way, every full revolution halves the way asked.
            revolutions = self._avoiding // math.ceil(2.0 * math.pi / lim.max_turn)
            self._avoiding += 1
            if ahead >= 1.5 * self.lookahead / 2.0**revolutions:
                self._avoid = 0.0
                self.turn_rate = turn
        move = self.speed * lim.max_move
        if ahead < self.lookahead:
            # Slow down near obstacles; never come closer than a quarter of the lookahead.
            move = min(move, 0.25 * max(0.0, ahead - 0.25 * self.lookahead))
        self.commands_issued += 1
        return lim.clip(turn, move)


# --------------------------------------------------------------------------------------------
# script

_SEPARATORS = re.compile(r"[\s,]+")


class ScriptDriver:
    """Reads the commands from a text file, one a line, and stops at its end.

    A line holds ``turn_deg move`` (whitespace or comma separated): the turn in degrees
    (counter-clockwise positive) and the move ahead in world units. ``#`` starts a comment;
    blank lines are ignored. The whole file is read and checked when the driver is built.

    Args:
        path: the command file.
        limits: the command limits every command must be within.
        steps: when > 0, stop after this many commands even if the file has more.

    Raises:
        CommandError: the file is missing or unreadable, a line is malformed, or a command is
            outside the limits (the message names the file and the line number).
    """

    def __init__(self, path: Path | str, limits: CommandLimits, *, steps: int = 0) -> None:
        path = Path(path)
        text = read_text(path, "command script", CommandError)
        self._init(text.splitlines(), limits, str(path), steps)

    @classmethod
    def from_lines(
        cls, lines: Iterable[str], limits: CommandLimits, source: str = "<lines>", steps: int = 0
    ) -> ScriptDriver:
        """A script driver reading ``lines`` (``source`` names them in error messages)."""
        driver = cls.__new__(cls)
        driver._init(list(lines), limits, source, steps)
        return driver

    def _init(self, lines: list[str], limits: CommandLimits, source: str, steps: int) -> None:
        self.source = source
        self.limits = limits
        self.laps_done = 0
        self.commands: list[Command] = parse_script(lines, limits, source)
        if steps > 0:
            self.commands = self.commands[:steps]
        self.commands_issued = 0

    def next_command(self, pose: Pose) -> Command | None:
        """The next command of the file, or ``None`` at its end (``pose`` is not used)."""
        if self.commands_issued >= len(self.commands):
            return None
        command = self.commands[self.commands_issued]
        self.commands_issued += 1
        return command


def parse_script(lines: Iterable[str], limits: CommandLimits, source: str) -> list[Command]:
    """The commands of a command script's lines.

    Raises:
        CommandError: a malformed line or a command outside the limits, naming ``source`` and
            the line number.
    """
    commands: list[Command] = []
    for number, raw in enumerate(lines, start=1):
        text = raw.split("#", 1)[0].strip()
        if not text:
            continue
        fields = [f for f in _SEPARATORS.split(text) if f]
        values: list[float] = []
        if len(fields) == 2:
            try:
                values = [float(f) for f in fields]
            except ValueError:
                values = []
        if len(values) != 2 or not all(math.isfinite(v) for v in values):
            raise CommandError(
                f"command script {source}, line {number}: {text!r} is not a command "
                "'turn_deg move' (two numbers)."
            )
        turn_deg, move = values
        command = Command.from_degrees(turn_deg, move)
        if not limits.contains(command):
            raise CommandError(
                f"command script {source}, line {number}: turn {turn_deg:g} deg, move {move:g} "
                f"is outside the limits |turn| < {math.degrees(limits.max_turn):g} deg and "
                f"0 <= move < {limits.max_move:g}."
            )
        commands.append(command)
    return commands


# --------------------------------------------------------------------------------------------
# the factory


def check_drivable(world: World, limits: CommandLimits, *, where: str) -> None:
    """Drive every route of ``world`` once each way round with the loop driver, from its
    first point toward its second, to show that it can be driven.

    Raises:
        WorldError: a route cannot be driven with ``limits`` (one sentence naming the route,
            the leading point the robot could not reach, and where it was stuck), or its
            first point is not a free place for the robot.
    """
    for route in world.routes:
        (x0, y0), (x1, y1) = route.points[0], route.points[1]
        simulator = Simulator(world, limits)
        try:
            simulator.reset(Pose(x0, y0, math.atan2(y1 - y0, x1 - x0)))
            driver = LoopDriver(route, limits, laps=2, simulator=simulator, direction="both")
            while (command := driver.next_command(simulator.pose)) is not None:
                simulator.apply(command)
        except (CommandError, WorldError) as exc:
            raise WorldError(
                f"{where}: {str(exc).rstrip('.')} (every route is driven once each way round, "
                f"with the command limits of a run)."
            ) from None


def make_driver(
    config: Config, world: World, simulator: Simulator, limits: CommandLimits
) -> Driver:
    """The driver the configuration's ``[driver]`` table selects.

    ``driver.use`` is ``loop`` (follow ``driver.route`` for ``driver.laps`` laps), ``coverage``
    (the loop driver on :func:`coverage_route`'s tour, lanes ``driver.spacing`` times the
    world's size apart, for ``driver.laps`` laps), ``random``
    (``driver.steps`` commands, :data:`DEFAULT_RANDOM_STEPS` when 0) or ``script`` (the file
    ``driver.script``; a relative path in a config file is relative to that file). When
    ``driver.steps > 0`` every driver stops after that many commands.

    Raises:
        ConfigError: an unknown driver, or a loop drive with no laps and no steps.
        WorldError: the world has no route of that name.
        CommandError: the script file is missing or malformed.
    """
    table = config.data["driver"]
    use = table["use"]
    steps = int(table["steps"])
    if use in ROUTE_DRIVERS:
        laps = int(table["laps"])
        if laps == 0 and steps == 0:
            raise ConfigError(
                f"driver.laps and driver.steps are both 0 {_where(config, 'driver.laps')}: "
                f"the {use} driver has nothing to drive."
            )
        route = driven_route(config, world, simulator)
        assert route is not None, "a route driver has a route"
        return LoopDriver(
            route,
            limits,
            laps=laps,
            steps=steps,
            simulator=simulator,
            direction=str(table["direction"]),
        )
    if use == "random":
        rng = rng_for(config.seed, "driver", "random")
        return RandomDriver(limits, simulator, rng, steps=steps or DEFAULT_RANDOM_STEPS)
    if use == "script":
        name = str(table["script"])
        if not name:
            raise ConfigError(
                f"driver.script is empty {_where(config, 'driver.script')}: "
                "the script driver needs a command file."
            )
        return ScriptDriver(script_path(config), limits, steps=steps)
    raise ConfigError(
        f"config key 'driver.use' {_where(config, 'driver.use')} must be one of "
        f"{', '.join(DRIVERS)}, not {use!r}."
    )


def driven_route(config: Config, world: World, simulator: Simulator) -> Route | None:
    """The route the configured driver follows: the world's route ``driver.route`` for
    ``loop``, the coverage tour with lanes ``driver.spacing`` of its size apart for
    ``coverage``, and ``None`` for the drivers that follow none (``random``, ``script``).

    Raises:
        WorldError: the world has no route of that name, or no coverage tour.
    """
    table = config.data["driver"]
    if table["use"] == "coverage":
        return coverage_route(simulator, float(table["spacing"]) * world.size)
    if table["use"] == "loop":
        return world.route(table["route"])
    return None


def script_path(config: Config) -> Path:
    """The script file ``driver.script`` names: a relative path given in a config file is
    relative to that file's folder, otherwise to the current folder."""
    path = Path(str(config.data["driver"]["script"])).expanduser()
    source = config.source("driver.script")
    if not path.is_absolute() and source not in (DEFAULT_SOURCE, SET_SOURCE):
        return Path(source).parent / path
    return path


def _where(config: Config, key: str) -> str:
    source = config.source(key)
    if source == SET_SOURCE:
        return "(given with --set)"
    return f"(in {source})"
