"""The inverse memory's training stage, on the simulator side: cause-and-effect pairs and the
memory's error against the executed commands.

The paper trains the Kohonen memory "by a set of 'cause-effect' pairs {robot command; change
of views}" before learning the geography. :func:`collect_pairs` makes such pairs in the
session's world: a random collision-free pose, a random command within the limits executed
from it, and the codes of the views before and after (the session's sensor, with its own
noise, and the run's encoder). :func:`memory_error` measures a trained memory on held-out
pairs as ``docs/memory.md`` states it: the RMS error of the estimated turn (degrees) and move
(fraction of the largest move).

Only the pose sampling happens here; the memory itself sees codes and commands, never a pose.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from viewatlas.core.contracts import Command, CommandLimits, CommandPair, InverseMemory, ViewEncoder
from viewatlas.runs.session import Session
from viewatlas.world.pose import Pose
from viewatlas.world.protocols import Sensor
from viewatlas.world.simulator import Simulator

_BATCH = 256
"""Poses drawn, and views sensed, per batch."""


@dataclass(frozen=True, slots=True)
class MemoryErrorReport:
    """A memory's error on held-out pairs (``docs/memory.md``, "memory error").

    Attributes:
        rmse_turn_deg: RMS error of the estimated turn, degrees, over the pairs with an
            estimate (``nan`` when none has one).
        rmse_move: RMS error of the estimated move as a fraction of the largest move.
        no_estimate_fraction: the share of pairs the memory gave no estimate for.
        count: the number of pairs.
    """

    rmse_turn_deg: float
    rmse_move: float
    no_estimate_fraction: float
    count: int


def collect_pairs(
    session: Session,
    encoder: ViewEncoder,
    count: int,
    rng: np.random.Generator,
    *,
    sensor: Sensor | None = None,
    progress: Callable[[int], object] | None = None,
) -> list[CommandPair]:
    """``count`` training pairs ``{code before; command; code after}`` in the session's world.

    Poses are drawn uniformly over the workspace with a uniform heading, and kept when the
    robot's disc touches nothing there. A command is drawn uniformly within the limits
    (``turn`` in ``(-max_turn, max_turn)``, ``move`` in ``[0, max_move)``) and executed from the
    pose on a separate simulator of the same world and scene, so the session's own pose and
    step count do not change. A pair whose move a wall or obstacle shortened is dropped (its
    command is not the one the views show). The views at both poses come from the session's
    sensor in batches (its noise applies, and draws from its generator); both are encoded
    with ``encoder``.

    Args:
        session: the run: world, scene, limits and sensor.
        encoder: turns each view into a code.
        count: how many pairs (0 gives none).
        rng: where the poses and commands come from.
        sensor: the sensor to read the views with (default: the session's own; a learning
            run passes :meth:`Session.make_sensor`'s, so training draws nothing from the
            generators of the flow it learns from).
        progress: called with the number of pairs made, after each batch (a progress bar's
            ``update``).

    Returns:
        The pairs, in the order drawn.

    Raises:
        ValueError: ``count`` is negative.
    """
    return collect_offset_pairs(session, encoder, count, rng, sensor=sensor, progress=progress)


def collect_offset_pairs(
    session: Session,
    encoder: ViewEncoder,
    count: int,
    rng: np.random.Generator,
    *,
    sideways: float = 0.0,
    heading_deg: float = 0.0,
    sensor: Sensor | None = None,
    progress: Callable[[int], object] | None = None,
) -> list[CommandPair]:
    """Pairs like :func:`collect_pairs`, whose second view is taken off the pose the command
    reached: ``sideways`` world units to its left or right (the side at random, the heading
    unchanged), and turned by ``heading_deg`` degrees one way or the other (at random).

    With both offsets 0 these are true one-command pairs. Offset pairs test the test on
    reachability (TR): a small sideways offset should still pass, a heading offset beyond
    the turn limit or a large sideways one should not. The pair's command is the one
    executed, not what would reach the offset pose. Offset poses that collide are redrawn.

    Args:
        session: the run: world, scene, limits and sensor.
        encoder: turns each view into a code.
        count: how many pairs (0 gives none).
        rng: where the poses, commands and offset sides come from.
        sideways: the sideways offset of the second pose, world units (>= 0).
        heading_deg: the heading offset of the second pose, degrees (>= 0).
        sensor: the sensor to read the views with (default: the session's own).
        progress: called with the number of pairs made, after each batch.

    Raises:
        ValueError: ``count``, ``sideways`` or ``heading_deg`` is negative.
    """
    if count < 0 or sideways < 0 or heading_deg < 0:
        raise ValueError(
            f"collect_offset_pairs needs count, sideways and heading_deg >= 0, not {count}, "
            f"{sideways}, {heading_deg}."
        )
    simulator = Simulator(session.world, session.limits, scene=session.scene)
    pairs: list[CommandPair] = []
    while len(pairs) < count:
        motions = draw_motions(simulator, rng, sideways=sideways, heading_deg=heading_deg)
        need = count - len(pairs)
        starts, commands, ends = motions.starts[:need], motions.commands[:need], motions.ends[:need]
        if not commands:
            continue
        before = (sensor or session.sensor).sense_batch(starts)
        after = (sensor or session.sensor).sense_batch(ends)
        for i, command in enumerate(commands):
            pairs.append(CommandPair(encoder.encode(before[i]), command, encoder.encode(after[i])))
        if progress is not None:
            progress(len(commands))
    return pairs


@dataclass(frozen=True, eq=False)
class Motions:
    """Commands executed from random poses: rows ``[x, y, heading]`` of ``starts`` and
    ``ends`` (the pose each command reached, moved off by the offsets asked for)."""

    starts: NDArray[np.float64]
    commands: list[Command]
    ends: NDArray[np.float64]


def draw_motions(
    simulator: Simulator,
    rng: np.random.Generator,
    *,
    batch: int = _BATCH,
    sideways: float = 0.0,
    heading_deg: float = 0.0,
) -> Motions:
    """Draw ``batch`` random poses and commands; keep the collision-free poses whose command
    runs unshortened (and whose offset end pose is collision-free too).

    Args:
        simulator: executes the commands (its pose is changed; use one of your own).
        rng: where the poses, commands and offset sides come from.
        batch: how many to draw (fewer are kept).
        sideways: move each end pose this far to its left or right (the side at random).
        heading_deg: turn each end pose by this many degrees one way or the other.
    """
    limits = simulator.limits
    offset = (float(sideways), math.radians(heading_deg))
    xy = rng.uniform(0.0, simulator.world.size, (batch, 2))
    headings = rng.uniform(-math.pi, math.pi, batch)
    turns = rng.uniform(-limits.max_turn, limits.max_turn, batch)
    moves = rng.uniform(0.0, limits.max_move, batch)
    sides = rng.choice([-1.0, 1.0], (batch, 2))
    clear = simulator.clearance(xy) >= simulator.radius
    starts: list[tuple[float, float, float]] = []
    commands: list[Command] = []
    ends: list[tuple[float, float, float]] = []
    for i in np.flatnonzero(clear):
        pose = Pose(float(xy[i, 0]), float(xy[i, 1]), float(headings[i]))
        if simulator.collides(pose):  # inside an obstacle, or closer than the clearance says
            continue
        command = Command(float(turns[i]), float(moves[i]))
        if not limits.contains(command):  # -max_turn itself can be drawn
            continue
        simulator.reset(pose)
        done = simulator.apply(command)
        if done.shortened:
            continue
        end = done.pose
        if offset != (0.0, 0.0):
            side = sides[i, 0] * offset[0]
            end = Pose(
                end.x - side * math.sin(end.heading),
                end.y + side * math.cos(end.heading),
                end.heading + sides[i, 1] * offset[1],
            )
            if simulator.collides(end):
                continue
        starts.append((pose.x, pose.y, pose.heading))
        commands.append(command)
        ends.append((end.x, end.y, end.heading))
    shape = (len(commands), 3)
    return Motions(
        np.array(starts, dtype=np.float64).reshape(shape),
        commands,
        np.array(ends, dtype=np.float64).reshape(shape),
    )


def memory_error(
    memory: InverseMemory, pairs: Sequence[CommandPair], limits: CommandLimits
) -> MemoryErrorReport:
    """The memory's error against the executed commands of ``pairs``.

    Args:
        memory: a trained inverse memory.
        pairs: held-out pairs (not used in its training).
        limits: the command limits; the move error is a fraction of ``limits.max_move``.

    Returns:
        The RMS turn error in degrees and move error as a fraction of the largest move, over
        the pairs with an estimate, and the share of pairs without one.
    """
    turn_errors: list[float] = []
    move_errors: list[float] = []
    for pair in pairs:
        estimate = memory.estimate(pair.before, pair.after)
        if estimate is None:
            continue
        turn_errors.append(estimate.turn - pair.command.turn)
        move_errors.append(estimate.move - pair.command.move)
    count = len(pairs)
    if not turn_errors:
        return MemoryErrorReport(math.nan, math.nan, 1.0 if count else 0.0, count)
    return MemoryErrorReport(
        rmse_turn_deg=math.degrees(_rms(turn_errors)),
        rmse_move=_rms(move_errors) / limits.max_move,
        no_estimate_fraction=1.0 - len(turn_errors) / count,
        count=count,
    )


def _rms(values: Sequence[float]) -> float:
    array: NDArray[np.float64] = np.asarray(values, dtype=np.float64)
    return float(np.sqrt(np.mean(array * array)))


__all__ = [
    "MemoryErrorReport",
    "Motions",
    "collect_offset_pairs",
    "collect_pairs",
    "draw_motions",
    "memory_error",
]
