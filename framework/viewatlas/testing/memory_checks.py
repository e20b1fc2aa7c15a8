"""Conformance checks of the ``inverse_memory`` slot
(:class:`viewatlas.core.contracts.InverseMemory`).

An inverse memory must train deterministically (two memories trained on the same pairs
estimate the same), estimate the zero command between a code and itself, estimate commands
close to the executed ones on held-out pairs, round-trip what it learned through
``state()``, ``json.dumps`` and ``load_state()``, change none of the codes or pairs it is
given, and answer the test on reachability (TR) strictly on heading.

Every check is ``check_memory_*(impl, kit)`` with a :class:`MemoryKit`: it builds the memory,
and gives the cause-and-effect pairs it is trained and measured on. They need no simulator: the
pairs are exact geometry (:func:`exact_pairs`). A field of point landmarks, each with a symbol
of the alphabet (:class:`LandmarkField`), is seen from a pose as a code whose descriptors are
the landmarks' bearings and ranges (columns ``BEARING`` and ``RANGE``), in scan order, inside
the field of view, and whose outline (for memories that match views by their geometry) is the
landmarks and fixed points on the walls of the square field in view, in the robot frame. The
robot executes "turn, then move ahead" exactly, as ``docs/memory.md`` states it: a landmark at
range ``r`` and bearing ``b`` is then seen at ``r' = sqrt(r^2 + d^2 - 2 r d cos b1)`` and
``b' = b1 + atan2(d sin b1, r - d cos b1)`` with ``b1 = b - turn``.
"""

from __future__ import annotations

import functools
import json
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np
from numpy.typing import NDArray

from viewatlas.core.contracts import (
    ALPHABET,
    ZERO_COMMAND,
    Code,
    Command,
    CommandLimits,
    CommandPair,
    Reachability,
)
from viewatlas.core.geometry import wrap_angle
from viewatlas.core.seeding import rng_for
from viewatlas.testing.building import KIT_LIMITS
from viewatlas.testing.checks import ConformanceError, SlotCheck
from viewatlas.testing.kit import Checked, Kit
from viewatlas.testing.samples import copy_code

WORKSPACE = 100.0
"""The side of the kit's square landmark field (world units), as the paper's workspace."""
LANDMARKS = 32
"""The landmarks of the kit's field: about 15 are in view from a pose."""
WALL_POINTS = 96
"""The fixed points on the walls of the kit's field that the outlines hold besides the landmarks:
about 50 are in view from a pose (an outline of the kit's pairs holds 26 to 98 points, about 65
on average)."""
TRAINING_PAIRS = 400
"""How many exact pairs the kit trains a memory on."""
HELD_OUT_PAIRS = 80
"""How many held-out exact pairs the kit measures a memory on."""
MIN_ACCEPTED = 0.5
"""The least share of held-out one-command pairs the test on reachability must accept."""
MAX_ACCEPTED_OFF_HEADING = 0.2
"""The largest share of pairs turned :data:`OFF_HEADING_DEG` beyond one command it may accept."""
OFF_HEADING_DEG = 20.0
"""The heading offset of the pairs no single command explains."""
MAX_RMSE_TURN_DEG = 1.0
"""The largest RMS turn error (degrees) on held-out exact pairs the kit accepts."""
MAX_RMSE_MOVE = 0.25
"""The largest RMS move error (fraction of the largest move) on held-out exact pairs."""
MAX_NO_ESTIMATE = 0.2
"""The largest share of held-out exact pairs a memory may leave without an estimate."""
ZERO_TOLERANCE = 1e-9
"""How far from the zero command the estimate between a code and itself may be."""


# -- exact geometry ----------------------------------------------------------------------------


@dataclass(frozen=True)
class LandmarkField:
    """Point landmarks in the plane, each with a symbol: the kit's world of exact geometry.

    Attributes:
        points: ``(n, 2)`` landmark positions.
        symbols: one symbol per landmark.
        fov: the field of view of the codes seen in it (radians, centred on the heading).
        max_range: the farthest a landmark is seen.
        walls: ``(k, 2)`` fixed points on the field's walls, which the codes' outlines hold
            besides the landmarks (they have no symbol); ``None`` for none.
    """

    points: NDArray[np.float64]
    symbols: str
    fov: float = math.pi
    max_range: float = WORKSPACE * math.sqrt(2.0)
    walls: NDArray[np.float64] | None = None

    @classmethod
    def random(
        cls, rng: np.random.Generator, count: int = LANDMARKS, size: float = WORKSPACE
    ) -> LandmarkField:
        """``count`` landmarks uniform in the square ``[0, size]^2`` with random symbols, and
        the square's :func:`wall_points`."""
        points = rng.uniform(0.0, size, (count, 2))
        symbols = "".join(ALPHABET[int(i)] for i in rng.integers(0, len(ALPHABET), count))
        return cls(points, symbols, walls=wall_points(size=size))

    def code(self, x: float, y: float, heading: float, columns: int = 2) -> Code:
        """The code seen from pose ``(x, y, heading)``: the landmarks inside the field of view
        and range, in scan order (increasing bearing), with bearing and range descriptors
        (``columns`` of them, at least 2; those past ``RANGE`` hold zeros); its outline is the
        landmarks and wall points in view, in scan order, in the robot frame."""
        bearings, ranges, order = self._seen(self.points, x, y, heading)
        descriptors = np.zeros((order.size, max(2, columns)), dtype=np.float32)
        descriptors[:, 0] = bearings[order]
        descriptors[:, 1] = ranges[order]
        symbols = "".join(self.symbols[int(i)] for i in order)
        everything = self.points if self.walls is None else np.vstack([self.points, self.walls])
        b, r, in_view = self._seen(everything, x, y, heading)
        b, r = b[in_view], r[in_view]
        outline = np.column_stack([r * np.cos(b), r * np.sin(b)]).astype(np.float32)
        return Code(symbols, descriptors, self.fov, self.max_range, None, outline)

    def _seen(
        self, points: NDArray[np.float64], x: float, y: float, heading: float
    ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.intp]]:
        """The bearings and ranges of ``points`` from the pose, and the indices of those in
        view (inside the field of view and range), in scan order."""
        d = points - np.array([x, y])
        ranges = np.hypot(d[:, 0], d[:, 1])
        bearings = wrap_angle(np.arctan2(d[:, 1], d[:, 0]) - heading)
        seen = (np.abs(bearings) <= 0.5 * self.fov) & (ranges <= self.max_range) & (ranges > 0)
        order = np.flatnonzero(seen)[np.argsort(bearings[seen], kind="stable")]
        return bearings, ranges, order


def wall_points(count: int = WALL_POINTS, size: float = WORKSPACE) -> NDArray[np.float64]:
    """``count`` fixed points on the walls of the square ``[0, size]^2``, spread irregularly
    along its perimeter (the golden-ratio sequence: no random number, no regular spacing a
    point-matching memory could confuse with a motion)."""
    golden = (math.sqrt(5.0) - 1.0) / 2.0
    along = (np.arange(count) * golden % 1.0) * 4.0 * size
    side = (along // size).astype(np.intp)
    corner = np.array([[0.0, 0.0], [size, 0.0], [size, size], [0.0, size]])
    direction = np.array([[1.0, 0.0], [0.0, 1.0], [-1.0, 0.0], [0.0, -1.0]])
    points: NDArray[np.float64] = corner[side] + (along - side * size)[:, None] * direction[side]
    return points


def exact_pairs(
    count: int,
    rng: np.random.Generator,
    *,
    field: LandmarkField | None = None,
    limits: CommandLimits = KIT_LIMITS,
    columns: int = 2,
    heading_offset_deg: float = 0.0,
    sideways: float = 0.0,
) -> list[CommandPair]:
    """``count`` cause-and-effect pairs of exact geometry in a landmark field.

    Each pair starts at a random pose in the middle of the field (at least 2 units from every
    landmark, so that nothing is under the robot), executes a random command uniform within
    the limits (turn in place, then move ahead), and pairs the codes seen before and after.
    With offsets, the second code is seen from the reached pose turned by
    ``heading_offset_deg`` (one way or the other, at random) and moved ``sideways`` to its
    left or right: pairs no single command explains.

    Args:
        count: the number of pairs.
        rng: where every random number comes from.
        field: the landmarks; a random field of :data:`LANDMARKS` from ``rng`` when ``None``.
        limits: the command limits.
        columns: the descriptor columns of the codes.
        heading_offset_deg: the heading offset of the second pose, degrees.
        sideways: the sideways offset of the second pose, world units.
    """
    field = LandmarkField.random(rng) if field is None else field
    pairs: list[CommandPair] = []
    low, high = 0.25 * WORKSPACE, 0.75 * WORKSPACE
    while len(pairs) < count:
        x, y = (float(v) for v in rng.uniform(low, high, 2))
        if np.min(np.hypot(*(field.points - np.array([x, y])).T)) < 2.0 + limits.max_move:
            continue
        heading = float(rng.uniform(-math.pi, math.pi))
        command = Command(
            float(rng.uniform(-limits.max_turn, limits.max_turn)),
            float(rng.uniform(0.0, limits.max_move)),
        )
        h1 = heading + command.turn
        x1, y1 = x + command.move * math.cos(h1), y + command.move * math.sin(h1)
        if heading_offset_deg or sideways:
            sign = rng.choice([-1.0, 1.0], 2)
            x1 -= sign[0] * sideways * math.sin(h1)
            y1 += sign[0] * sideways * math.cos(h1)
            h1 += sign[1] * math.radians(heading_offset_deg)
        pairs.append(
            CommandPair(
                field.code(x, y, heading, columns), command, field.code(x1, y1, h1, columns)
            )
        )
    return pairs


# -- the kit -----------------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class MemoryKit(Kit):
    """Builds inverse memories, and the exact pairs they are trained and measured on.

    The pairs are seen in one seeded landmark field (:attr:`field`) and are always the same
    ones, on every machine. Each access gives fresh copies (a new list of new pairs of new
    codes), so that a memory that changes what it is given cannot change what the next check
    is given.
    """

    slot: ClassVar[str] = "inverse_memory"
    needs: ClassVar[str] = (
        "An inverse memory needs train, estimate, reachable, state and load_state."
    )

    @functools.cached_property
    def field(self) -> LandmarkField:
        """The kit's landmark field."""
        return LandmarkField.random(rng_for(0, "kit", "inverse_memory", "field"))

    @property
    def training(self) -> list[CommandPair]:
        """The :data:`TRAINING_PAIRS` pairs the kit trains memories on."""
        return _fresh(self._training)

    @property
    def held_out(self) -> list[CommandPair]:
        """The :data:`HELD_OUT_PAIRS` pairs, not trained on, the kit measures memories on."""
        return _fresh(self._held_out)

    @property
    def off_heading(self) -> list[CommandPair]:
        """:data:`HELD_OUT_PAIRS` held-out pairs whose second pose is turned
        :data:`OFF_HEADING_DEG` beyond the command: no single command explains them."""
        return _fresh(self._off_heading)

    @functools.cached_property
    def _training(self) -> tuple[CommandPair, ...]:
        return self._exact("training", TRAINING_PAIRS)

    @functools.cached_property
    def _held_out(self) -> tuple[CommandPair, ...]:
        return self._exact("held-out", HELD_OUT_PAIRS)

    @functools.cached_property
    def _off_heading(self) -> tuple[CommandPair, ...]:
        return self._exact("off-heading", HELD_OUT_PAIRS, OFF_HEADING_DEG)

    def _exact(self, kind: str, count: int, offset: float = 0.0) -> tuple[CommandPair, ...]:
        rng = rng_for(0, "kit", "inverse_memory", kind)
        return tuple(exact_pairs(count, rng, field=self.field, heading_offset_deg=offset))


def _fresh(pairs: Sequence[CommandPair]) -> list[CommandPair]:
    return [CommandPair(copy_code(p.before), p.command, copy_code(p.after)) for p in pairs]


def _trained(impl: Checked, kit: MemoryKit, pairs: list[CommandPair] | None = None) -> Any:
    """A memory built by the kit and trained on ``pairs`` (the kit's training pairs)."""
    memory = kit.build(impl)
    pairs = kit.training if pairs is None else pairs
    try:
        memory.train(pairs)
    except Exception as exc:
        raise ConformanceError(
            f"train() on the kit's {len(pairs)} exact pairs raised {type(exc).__name__}: {exc}; "
            f"a memory must learn from any cause-and-effect pairs within the limits."
        ) from None
    return memory


def _estimate(memory: Any, a: Code, b: Code, what: str) -> Command | None:
    try:
        estimate = memory.estimate(a, b)
    except Exception as exc:
        raise ConformanceError(
            f"estimate() on {what} raised {type(exc).__name__}: {exc}; return None when the "
            f"views give no estimate."
        ) from None
    if estimate is not None and not isinstance(estimate, Command):
        raise ConformanceError(
            f"estimate() on {what} returned a {type(estimate).__name__}; return a "
            f"viewatlas.core.contracts.Command or None."
        )
    return estimate


def _estimates(memory: Any, pairs: Sequence[CommandPair]) -> list[Command | None]:
    return [_estimate(memory, p.before, p.after, f"held-out pair {i}") for i, p in enumerate(pairs)]


def _differs(a: Command | None, b: Command | None, tolerance: float) -> bool:
    if a is None or b is None:
        return (a is None) != (b is None)
    return abs(a.turn - b.turn) > tolerance or abs(a.move - b.move) > tolerance


def _show(command: Command | None) -> str:
    if command is None:
        return "None"
    return f"(turn {command.turn_deg:.6g} deg, move {command.move:.6g})"


# -- the checks --------------------------------------------------------------------------------


def check_memory_builds(impl: Checked, kit: MemoryKit) -> None:
    """Check that the memory builds from the kit's options and has every method.

    Raises:
        ConformanceError: the factory raised, or its result lacks a method of the contract.
    """
    kit.build(impl)


def check_memory_deterministic(impl: Checked, kit: MemoryKit) -> None:
    """Check that training is deterministic for a seed: two memories built with the same seed
    and trained on the same pairs give the same estimates (within 1e-9) on held-out pairs.

    Raises:
        ConformanceError: the estimates differ; the message names the first pair that differs.
    """
    first = _estimates(_trained(impl, kit), kit.held_out)
    second = _estimates(_trained(impl, kit), kit.held_out)
    for i, (a, b) in enumerate(zip(first, second, strict=True)):
        if _differs(a, b, 1e-9):
            raise ConformanceError(
                f"two memories built with seed {kit.seed} and trained on the same pairs estimate "
                f"differently on held-out pair {i}: {_show(a)} and {_show(b)}; draw every random "
                f"number from context.rng and do not depend on global state."
            )


def check_memory_zero_command(impl: Checked, kit: MemoryKit) -> None:
    """Check that the estimate between a code and itself, or an equal copy of it, is the zero
    command (within :data:`ZERO_TOLERANCE`).

    Raises:
        ConformanceError: an estimate is ``None`` or not zero.
    """
    memory = _trained(impl, kit, kit.training[:300])
    for i, pair in enumerate(kit.held_out[:40]):
        for what, other in (("itself", pair.before), ("an equal copy", copy_code(pair.before))):
            estimate = _estimate(memory, pair.before, other, f"held-out code {i} against {what}")
            if estimate is None or _differs(estimate, ZERO_COMMAND, ZERO_TOLERANCE):
                raise ConformanceError(
                    f"the estimate of held-out code {i} ({len(pair.before)} objects) against "
                    f"{what} is {_show(estimate)}, not the zero command; a view is reached from "
                    f"itself by no motion (no constant term in the memory)."
                )


def check_memory_held_out_accuracy(impl: Checked, kit: MemoryKit) -> None:
    """Check that estimates on held-out exact pairs are close to the executed commands.

    Trained on the kit's training pairs, the memory must estimate its held-out pairs with an
    RMS turn error of at most :data:`MAX_RMSE_TURN_DEG` degrees and an RMS move error of at
    most :data:`MAX_RMSE_MOVE` of the largest move, leaving at most :data:`MAX_NO_ESTIMATE` of
    them without an estimate.

    Raises:
        ConformanceError: an error or the share without an estimate is too large.
    """
    pairs = kit.held_out
    estimates = _estimates(_trained(impl, kit), pairs)
    turn = [e.turn - p.command.turn for e, p in zip(estimates, pairs, strict=True) if e]
    move = [e.move - p.command.move for e, p in zip(estimates, pairs, strict=True) if e]
    missing = 1.0 - len(turn) / len(pairs)
    if missing > MAX_NO_ESTIMATE:
        raise ConformanceError(
            f"the memory gave no estimate for {missing:.0%} of the kit's held-out exact pairs "
            f"(at most {MAX_NO_ESTIMATE:.0%}); every pair shares about 15 objects with known "
            f"shifts."
        )
    rmse_turn = math.degrees(math.sqrt(float(np.mean(np.square(turn)))))
    rmse_move = math.sqrt(float(np.mean(np.square(move)))) / KIT_LIMITS.max_move
    if rmse_turn > MAX_RMSE_TURN_DEG or rmse_move > MAX_RMSE_MOVE:
        raise ConformanceError(
            f"on the kit's held-out exact pairs the RMS errors are {rmse_turn:.3f} deg of turn "
            f"and {rmse_move:.3f} of the largest move (at most {MAX_RMSE_TURN_DEG} deg and "
            f"{MAX_RMSE_MOVE}); the estimate must follow the objects' shifts, learned from the "
            f"training pairs."
        )


def check_memory_state_round_trip(impl: Checked, kit: MemoryKit) -> None:
    """Check that ``state()`` is JSON data and that a fresh memory (built with another seed)
    given it by ``load_state()`` (after ``json.dumps`` and ``json.loads``) estimates the same
    (within 1e-9) and decides reachability the same on held-out pairs.

    Raises:
        ConformanceError: the state is not JSON-compatible, loading it raised, or the loaded
            memory answers differently.
    """
    memory = _trained(impl, kit)
    try:
        text = json.dumps(memory.state())
    except (TypeError, ValueError) as exc:
        raise ConformanceError(
            f"state() is not JSON-compatible ({exc}); return only dicts, lists, str, int, "
            f"float, bool and None (numpy arrays: .tolist())."
        ) from None
    loaded = kit.build(impl, seed=kit.seed + 1)
    try:
        loaded.load_state(json.loads(text))
    except Exception as exc:
        raise ConformanceError(
            f"load_state() of what state() returned raised {type(exc).__name__}: {exc}."
        ) from None
    pairs = kit.held_out[:60]
    for i, (a, b) in enumerate(
        zip(_estimates(memory, pairs), _estimates(loaded, pairs), strict=True)
    ):
        if _differs(a, b, 1e-9):
            raise ConformanceError(
                f"after state(), json.dumps, json.loads and load_state() the memory estimates "
                f"held-out pair {i} as {_show(b)} instead of {_show(a)}; state() must hold all "
                f"that was learned, at full precision."
            )
    for i, pair in enumerate(pairs):
        if (
            memory.reachable(pair.before, pair.after).reachable
            != loaded.reachable(pair.before, pair.after).reachable
        ):
            raise ConformanceError(
                f"after the round trip through state() the memory decides reachability of "
                f"held-out pair {i} differently; state() must hold all that was learned."
            )


def check_memory_does_not_mutate(impl: Checked, kit: MemoryKit) -> None:
    """Check that training, estimating and the test on reachability change neither the list
    of pairs nor any code or command in it.

    Raises:
        ConformanceError: the list was reordered or changed, or a code's symbols or
            descriptors changed.
    """
    pairs = kit.training[:200]
    kept = kit.training[:200]  # equal copies, to compare with
    given = list(pairs)
    memory = kit.build(impl)
    try:
        memory.train(given)
    except Exception as exc:
        raise ConformanceError(f"train() raised {type(exc).__name__}: {exc}.") from None
    if len(given) != len(pairs) or any(g is not p for g, p in zip(given, pairs, strict=False)):
        raise ConformanceError(
            "train() reordered or changed the list of pairs it was given; a memory must not "
            "change what it is given: work on a copy (sorted(pairs, ...), rng.permutation)."
        )
    for pair in pairs[:40]:
        memory.estimate(pair.before, pair.after)
        memory.reachable(pair.before, pair.after)
    for i, (pair, then) in enumerate(zip(pairs, kept, strict=True)):
        for what in ("before", "after"):
            if not getattr(pair, what).equals(getattr(then, what)):
                raise ConformanceError(
                    f"pair {i}'s code {what} changed while the memory trained, estimated or "
                    f"tested reachability; a memory must not change what it is given."
                )
        if pair.command != then.command:
            raise ConformanceError(f"pair {i}'s command changed while the memory trained.")


def check_memory_reachability(impl: Checked, kit: MemoryKit) -> None:
    """Check the test on reachability (TR): a code is reachable from itself with the zero
    command; ``reachable()`` returns a :class:`~viewatlas.core.contracts.Reachability` whose
    positive answers carry a command; it accepts at least :data:`MIN_ACCEPTED` of held-out
    one-command pairs and at most :data:`MAX_ACCEPTED_OFF_HEADING` of pairs turned
    :data:`OFF_HEADING_DEG` beyond their command (strict on heading).

    Raises:
        ConformanceError: one of these does not hold; the message says which.
    """
    memory = _trained(impl, kit)

    def answer(a: Code, b: Code, what: str) -> Reachability:
        try:
            result = memory.reachable(a, b)
        except Exception as exc:
            raise ConformanceError(
                f"reachable() on {what} raised {type(exc).__name__}: {exc}."
            ) from None
        if not isinstance(result, Reachability):
            raise ConformanceError(
                f"reachable() on {what} returned a {type(result).__name__}; return a "
                f"viewatlas.core.contracts.Reachability."
            )
        if result.reachable and result.command is None:
            raise ConformanceError(
                f"reachable() on {what} says reachable but gives no command; a positive TR "
                f"carries the estimated command."
            )
        return result

    held = kit.held_out
    for i, pair in enumerate(held[:20]):
        itself = answer(pair.before, pair.before, f"held-out code {i} against itself")
        if not itself.reachable or _differs(itself.command, ZERO_COMMAND, ZERO_TOLERANCE):
            raise ConformanceError(
                f"reachable() of held-out code {i} from itself is {itself.reachable} with "
                f"command {_show(itself.command)}; a view is reachable from itself by the zero "
                f"command."
            )
    accepted = np.mean([answer(p.before, p.after, "a held-out pair").reachable for p in held])
    if accepted < MIN_ACCEPTED:
        raise ConformanceError(
            f"the test on reachability accepts only {accepted:.0%} of the kit's held-out "
            f"one-command pairs (at least {MIN_ACCEPTED:.0%}); each was made by one command "
            f"within the limits."
        )
    off = kit.off_heading
    wrong = np.mean([answer(p.before, p.after, "an off-heading pair").reachable for p in off])
    if wrong > MAX_ACCEPTED_OFF_HEADING:
        raise ConformanceError(
            f"the test on reachability accepts {wrong:.0%} of the kit's pairs turned "
            f"{OFF_HEADING_DEG:g} deg beyond one command (at most "
            f"{MAX_ACCEPTED_OFF_HEADING:.0%}); a turn beyond the limits is no single command."
        )


# -- the catalogue -----------------------------------------------------------------------------

KIT = MemoryKit
"""The kit the ``inverse_memory`` checks take."""

CHECKS: tuple[SlotCheck, ...] = tuple(
    SlotCheck.of("inverse_memory", check, **how)
    for check, how in (
        (check_memory_builds, {"gate": True}),
        (check_memory_deterministic, {}),
        (check_memory_zero_command, {}),
        (check_memory_held_out_accuracy, {"kind": "quality"}),
        (check_memory_state_round_trip, {}),
        (check_memory_does_not_mutate, {}),
        (check_memory_reachability, {}),
    )
)
"""The checks of the ``inverse_memory`` slot, in the order they run."""


__all__ = [
    "CHECKS",
    "HELD_OUT_PAIRS",
    "KIT",
    "LANDMARKS",
    "MAX_ACCEPTED_OFF_HEADING",
    "MAX_NO_ESTIMATE",
    "MAX_RMSE_MOVE",
    "MAX_RMSE_TURN_DEG",
    "MIN_ACCEPTED",
    "OFF_HEADING_DEG",
    "TRAINING_PAIRS",
    "WALL_POINTS",
    "WORKSPACE",
    "ZERO_TOLERANCE",
    "LandmarkField",
    "MemoryKit",
    "check_memory_builds",
    "check_memory_deterministic",
    "check_memory_does_not_mutate",
    "check_memory_held_out_accuracy",
    "check_memory_reachability",
    "check_memory_state_round_trip",
    "check_memory_zero_command",
    "exact_pairs",
    "wall_points",
]
