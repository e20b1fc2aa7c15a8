"""Payloads and contracts shared by the simulator side and the learning side.

Nothing here knows a pose or a world coordinate: this module is on the learning side of the
coordinate firewall (:mod:`viewatlas.core` is the lowest layer: it imports no other). The
sensor and observer contracts, which do see poses, live in :mod:`viewatlas.world.protocols`.

Angles are radians inside the library and degrees in files and on the command line. Bearings
count counter-clockwise from the robot's heading; the robot frame has x ahead, y to the left.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Literal, Protocol, overload, runtime_checkable

import numpy as np
from numpy.typing import NDArray

from viewatlas.core.errors import CommandError

NoReturn = Literal["inf", "max_range"]
"""How a sensor reports a beam that hit nothing within its range: ``inf`` or ``max_range``."""


@dataclass(frozen=True, slots=True)
class Command:
    """A robot control: turn in place by ``turn`` radians (counter-clockwise), then move
    ``move`` world units straight ahead."""

    turn: float
    move: float

    @classmethod
    def from_degrees(cls, turn_deg: float, move: float) -> Command:
        """Build a command from a turn in degrees and a move in world units."""
        return cls(math.radians(turn_deg), float(move))

    @property
    def turn_deg(self) -> float:
        """The turn in degrees."""
        return math.degrees(self.turn)


ZERO_COMMAND = Command(0.0, 0.0)
"""The command that changes nothing: a view is reachable from itself by it."""


@dataclass(frozen=True, slots=True)
class CommandLimits:
    """The paper's command limits: ``|turn| < max_turn`` and ``0 <= move < max_move``."""

    max_turn: float
    max_move: float

    @classmethod
    def for_world(cls, size: float, max_turn_deg: float, max_move_fraction: float) -> CommandLimits:
        """Limits for a workspace of side ``size``: the move limit is a fraction of it."""
        return cls(math.radians(max_turn_deg), max_move_fraction * size)

    def contains(self, command: Command) -> bool:
        """Whether ``command`` is inside the limits."""
        return abs(command.turn) < self.max_turn and 0.0 <= command.move < self.max_move

    def check(self, command: Command) -> None:
        """Raise :class:`~viewatlas.core.errors.CommandError` if ``command`` is outside the
        limits."""
        if not (math.isfinite(command.turn) and math.isfinite(command.move)):
            raise CommandError(f"command {command} is not finite.")
        if not self.contains(command):
            raise CommandError(
                f"command turn {command.turn_deg:.3f} deg, move {command.move:.4f} is outside the "
                f"limits |turn| < {math.degrees(self.max_turn):.3f} deg and "
                f"0 <= move < {self.max_move:.4f}."
            )

    def clip(self, turn: float, move: float, margin: float = 1e-6) -> Command:
        """The command closest to (``turn``, ``move``) that is strictly inside the limits."""
        t = self.max_turn * (1.0 - margin)
        m = self.max_move * (1.0 - margin)
        return Command(min(max(turn, -t), t), min(max(move, 0.0), m))


def _frozen(array: NDArray[np.float64]) -> NDArray[np.float64]:
    array.flags.writeable = False
    return array


@dataclass(frozen=True, slots=True, eq=False)
class View:
    """One range image: what the robot's sensor gives at one moment.

    ``ranges[i]`` is the distance to the first obstacle along the beam at ``bearings[i]``
    (radians, counter-clockwise from the heading, strictly increasing). A beam with no return
    within ``max_range`` holds ``inf`` or ``max_range``, as the sensor's ``no_return`` says.
    ``compass`` is the virtual compass's heading reading in radians, or ``None`` when the compass
    is off. The arrays are read-only: receivers must not change a view.
    """

    ranges: NDArray[np.float64]
    bearings: NDArray[np.float64]
    max_range: float
    no_return: NoReturn = "inf"
    compass: float | None = None

    def __post_init__(self) -> None:
        self.ranges.flags.writeable = False
        self.bearings.flags.writeable = False

    @property
    def beams(self) -> int:
        """The number of beams."""
        return int(self.ranges.shape[0])

    @property
    def returns(self) -> NDArray[np.bool_]:
        """A mask of the beams that hit something within range."""
        return np.isfinite(self.ranges) & (self.ranges < self.max_range)

    def equals(self, other: View, *, nan_equal: bool = False) -> bool:
        """Exact equality of two views (ranges, bearings, max range, compass); with
        ``nan_equal``, a NaN equals a NaN (to compare views that may hold them)."""
        return (
            self.max_range == other.max_range
            and self.no_return == other.no_return
            and self.compass == other.compass
            and np.array_equal(self.bearings, other.bearings, equal_nan=nan_equal)
            and np.array_equal(self.ranges, other.ranges, equal_nan=nan_equal)
        )


@dataclass(frozen=True, slots=True, eq=False)
class ViewBatch:
    """Many views of one sensor at once: ``ranges`` has one row per view.

    ``compass`` has one reading per view, or is ``None`` when the compass is off. Indexing a
    batch gives a :class:`View`.
    """

    ranges: NDArray[np.float64]
    bearings: NDArray[np.float64]
    max_range: float
    no_return: NoReturn = "inf"
    compass: NDArray[np.float64] | None = None

    def __post_init__(self) -> None:
        self.ranges.flags.writeable = False
        self.bearings.flags.writeable = False
        if self.compass is not None:
            self.compass.flags.writeable = False

    def __len__(self) -> int:
        return int(self.ranges.shape[0])

    def __getitem__(self, index: int) -> View:
        compass = None if self.compass is None else float(self.compass[index])
        return View(self.ranges[index], self.bearings, self.max_range, self.no_return, compass)


# --------------------------------------------------------------------------------------------
# Learning-side component contracts. The simulator-side ones (sensor, observer) are in
# viewatlas.world.protocols.


STEP_UP = "U"
"""A range discontinuity where the range jumps up in scan order (near, then far)."""
STEP_DOWN = "D"
"""A range discontinuity where the range jumps down in scan order (far, then near)."""
ANGLE_TOWARD = "T"
"""A polygon vertex pointing toward the robot (convex as seen from it: locally nearest)."""
ANGLE_OUTWARD = "O"
"""A polygon vertex pointing away from the robot (concave as seen from it: locally farthest)."""
ALPHABET = STEP_UP + STEP_DOWN + ANGLE_TOWARD + ANGLE_OUTWARD
"""The paper's alphabet of singular points."""

BEARING = 0
"""Descriptor column of a singular point's bearing (radians)."""
RANGE = 1
"""Descriptor column of a singular point's range (world units; a step's near range)."""


@dataclass(frozen=True, slots=True, eq=False)
class Code:
    """A view encoded for comparison: a string of singular points with descriptors.

    ``symbols`` has one character per singular point, in scan order (increasing bearing), from
    the encoder's alphabet (the default encoder uses :data:`ALPHABET`). ``descriptors`` is a
    read-only ``(len(symbols), k)`` float32 array, one row per symbol; every encoder puts the
    bearing in column :data:`BEARING` and the range in column :data:`RANGE`, and may add
    columns of its own (near and far range of a step, vertex angle, segment lengths).
    ``fov`` and ``max_range`` are those of the view the code was made from; ``compass`` is the
    view's compass reading (radians) or ``None``. ``outline`` is, for encoders that keep it,
    a read-only ``(m, 2)`` float32 array of the view's returns as points ``x, y`` in the robot
    frame (x ahead, y to the left), for view-to-view scan matching; ``None`` when the encoder
    keeps none. It is the view's own geometry, never a pose.
    """

    symbols: str
    descriptors: NDArray[np.float32]
    fov: float
    max_range: float
    compass: float | None = None
    outline: NDArray[np.float32] | None = None

    def __post_init__(self) -> None:
        self.descriptors.flags.writeable = False
        if self.outline is not None:
            self.outline.flags.writeable = False

    def __len__(self) -> int:
        return len(self.symbols)

    @property
    def bearings(self) -> NDArray[np.float32]:
        """The bearing of every singular point."""
        return self.descriptors[:, BEARING]

    @property
    def ranges(self) -> NDArray[np.float32]:
        """The range of every singular point."""
        return self.descriptors[:, RANGE]

    def equals(self, other: Code) -> bool:
        """Exact equality of symbols, descriptors, fov, max range and compass."""
        return (
            self.symbols == other.symbols
            and self.fov == other.fov
            and self.max_range == other.max_range
            and self.compass == other.compass
            and np.array_equal(self.descriptors, other.descriptors)
            and (
                self.outline is None
                if other.outline is None
                else self.outline is not None and np.array_equal(self.outline, other.outline)
            )
        )

    def to_dict(self) -> dict[str, Any]:
        """The code as JSON-compatible data (for model files); :meth:`from_dict` reads it."""
        data: dict[str, Any] = {
            "symbols": self.symbols,
            "descriptors": self.descriptors.tolist(),
            "columns": int(self.descriptors.shape[1]),
            "fov": self.fov,
            "max_range": self.max_range,
            "compass": self.compass,
        }
        if self.outline is not None:
            data["outline"] = self.outline.tolist()
        return data

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> Code:
        """The code :meth:`to_dict` described.

        Raises:
            KeyError, TypeError, ValueError: ``data`` is not such a description.
        """
        symbols = str(data["symbols"])
        outline = data.get("outline")
        return cls(
            symbols,
            np.asarray(data["descriptors"], dtype=np.float32).reshape(
                len(symbols), int(data["columns"])
            ),
            float(data["fov"]),
            float(data["max_range"]),
            None if data["compass"] is None else float(data["compass"]),
            None if outline is None else np.asarray(outline, dtype=np.float32).reshape(-1, 2),
        )


@dataclass(frozen=True, slots=True)
class HeavyChange:
    """The decision of a heavy-change test (THC) on two codes.

    Attributes:
        heavy: whether there is a heavy change between the two codes.
        score: the weighted cost of the editorial prescription; heavy when above a threshold.
        prescription: the edit operations ``(op, i, j)`` (``op`` in ``replace``, ``insert``,
            ``delete``; ``i`` indexes the first code, ``j`` the second) the decision was made
            from, after re-pairing.
    """

    heavy: bool
    score: float
    prescription: tuple[tuple[str, int, int], ...] = ()


@dataclass(frozen=True, slots=True)
class Reachability:
    """The test on reachability (TR): does one command lead from code a's view to code b's?

    Attributes:
        reachable: the decision.
        command: the inverse memory's estimate of the command, or ``None`` when it has none
            (too few matched objects).
        residual: how far the object shifts the estimate predicts are from the observed ones
            (radians, RMS); ``inf`` without an estimate.
        matched: the number of singular points matched between the two codes.
        sideways: the part of the motion across the command's final heading that no single
            command does (0 where the memory does not estimate it).
    """

    reachable: bool
    command: Command | None
    residual: float = math.inf
    matched: int = 0
    sideways: float = 0.0


@dataclass(frozen=True, slots=True, eq=False)
class CommandPair:
    """A cause-and-effect pair for training the inverse memory: the code of the view
    ``before``, the ``command`` executed, and the code of the view ``after``."""

    before: Code
    command: Command
    after: Code


@dataclass(frozen=True, slots=True)
class ComponentContext:
    """What a view-encoder, heavy-change or inverse-memory factory gets besides its options.

    Attributes:
        limits: the command limits (for motion-aware tolerances; a memory reaches a view only
            by a command inside them).
        rng: the component's own seeded random generator.
    """

    limits: CommandLimits
    rng: np.random.Generator


MemoryContext = ComponentContext
"""The context of an inverse memory: the same :class:`ComponentContext` as the other
learning-side components (the name stays for plugins written against it)."""


@dataclass(frozen=True, eq=False)
class LoopFilterContext:
    """What a loop-closure filter factory gets besides its options.

    Attributes:
        limits: the command limits.
        rng: the filter's own seeded random generator.
        oracle: the supervisor: ``oracle(current_view_step, candidate_view_step)`` answers
            whether the robot's states at those two steps of the flow are the same place. It
            is given by the simulator side when a supervisor is available, else ``None``. The
            learning side sees only the yes or no, never a pose.
    """

    limits: CommandLimits
    rng: np.random.Generator
    oracle: Callable[[int, int], bool] | None = None


class CodeSelection(Sequence[Code]):
    """Codes picked from a store by index, without copying them (for 1e5 candidates).

    The store only grows: a position always names the same code (VIEWS never reuses an RV
    id). A plugin may therefore keep per-position work (:attr:`store`, :attr:`positions`)
    from one call to the next, as long as it keeps the store object itself alive.

    Args:
        store: the codes, indexed by RV id.
        index: the positions in ``store`` of the selected codes, in order.
    """

    __slots__ = ("_index", "_store")

    def __init__(self, store: Sequence[Code], index: NDArray[np.intp]) -> None:
        self._store = store
        self._index = index

    def __len__(self) -> int:
        return int(self._index.shape[0])

    @overload
    def __getitem__(self, i: int) -> Code: ...

    @overload
    def __getitem__(self, i: slice) -> Sequence[Code]: ...

    def __getitem__(self, i: int | slice) -> Code | Sequence[Code]:
        if isinstance(i, slice):
            return CodeSelection(self._store, self._index[i])
        return self._store[int(self._index[i])]

    def __iter__(self) -> Iterator[Code]:
        return map(self._store.__getitem__, self._index.tolist())

    def select(self, positions: NDArray[np.intp]) -> CodeSelection:
        """The codes at ``positions`` of this selection."""
        return CodeSelection(self._store, self._index[positions])

    @property
    def store(self) -> Sequence[Code]:
        """The store the codes are picked from (append-only)."""
        return self._store

    @property
    def positions(self) -> NDArray[np.intp]:
        """The positions in :attr:`store` of the selected codes, in order."""
        return self._index


@dataclass(frozen=True, slots=True, eq=False)
class Candidates:
    """Candidate old reference views of a loop closure, as parallel arrays.

    Attributes:
        ids: the RV ids, int64.
        codes: the RV codes, one per id.
        compass: the RVs' compass readings (radians), NaN where there is none.
        steps: the step of the flow at which each RV was taken, int64.
    """

    ids: NDArray[np.int64]
    codes: Sequence[Code]
    compass: NDArray[np.float64]
    steps: NDArray[np.int64]

    def __len__(self) -> int:
        return int(self.ids.shape[0])

    def take(self, positions: NDArray[np.intp] | Sequence[int]) -> Candidates:
        """The candidates at ``positions`` (indices into these arrays), in that order."""
        index = np.asarray(positions, dtype=np.intp)
        codes = (
            self.codes.select(index)
            if isinstance(self.codes, CodeSelection)
            else [self.codes[i] for i in index]
        )
        return Candidates(self.ids[index], codes, self.compass[index], self.steps[index])


@runtime_checkable
class ViewEncoder(Protocol):
    """Slot ``view_encoder``: turns a view into a code."""

    def encode(self, view: View) -> Code:
        """Encode ``view``; the same view always gives an equal code."""
        ...


@runtime_checkable
class HeavyChangeTest(Protocol):
    """Slot ``heavy_change``: is there a qualitative change between two codes?"""

    def compare(self, a: Code, b: Code) -> HeavyChange:
        """Compare two codes; a code against itself is never a heavy change."""
        ...

    def compare_many(self, a: Code, others: Sequence[Code]) -> list[HeavyChange]:
        """Compare ``a`` with each of ``others`` (batched, for the loop-closure search).

        Gives the same decisions as :meth:`compare` on each pair; an implementation may skip
        the full analysis of pairs a cheap bound already proves heavy.
        """
        ...


@runtime_checkable
class InverseMemory(Protocol):
    """Slot ``inverse_memory``: inverts "command to change of view"."""

    def train(self, pairs: Sequence[CommandPair]) -> None:
        """Learn from cause-and-effect pairs (replacing what was learnt before)."""
        ...

    def estimate(self, a: Code, b: Code) -> Command | None:
        """The command estimated to turn view ``a`` into view ``b``, or ``None`` if unknown."""
        ...

    def reachable(self, a: Code, b: Code) -> Reachability:
        """The test on reachability of ``b`` from ``a`` by one command."""
        ...

    def state(self) -> dict[str, Any]:
        """What was learnt, as JSON-compatible data (for the model file)."""
        ...

    def load_state(self, state: Mapping[str, Any]) -> None:
        """Restore what :meth:`state` returned."""
        ...


@runtime_checkable
class LoopFilter(Protocol):
    """Slot ``loop_filters``: narrows the candidate old views of a loop closure."""

    def select(self, current: Code, current_step: int, candidates: Candidates) -> NDArray[np.intp]:
        """The positions (into ``candidates``) of those that may close a loop with ``current``.

        Must return a subset of ``range(len(candidates))`` in increasing order, and be
        idempotent: filtering what it returned returns all of it again.
        """
        ...
