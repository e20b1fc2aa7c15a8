"""Payloads and contracts shared by the simulator side and the learning side.

Nothing here knows a pose or a world coordinate: this module is on the learning side of the
coordinate firewall (an import contract in ``make test`` forbids it to import
:mod:`viewatlas.sim`). The sensor and observer contracts, which do see poses, live in
:mod:`viewatlas.sim.contracts`.

Angles are radians inside the library and degrees in files and on the command line. Bearings
count counter-clockwise from the robot's heading; the robot frame has x ahead, y to the left.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal, Protocol, runtime_checkable

import numpy as np
from numpy.typing import NDArray

from viewatlas.errors import CommandError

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
        """Raise :class:`~viewatlas.errors.CommandError` if ``command`` is outside the limits."""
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

    def equals(self, other: View) -> bool:
        """Exact equality of two views (ranges, bearings, max range, compass)."""
        return (
            self.max_range == other.max_range
            and self.no_return == other.no_return
            and self.compass == other.compass
            and np.array_equal(self.bearings, other.bearings)
            and np.array_equal(self.ranges, other.ranges)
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
# viewatlas.sim.contracts.


@dataclass(frozen=True, slots=True, eq=False)
class Code:
    """A view encoded for comparison: a string of singular points with descriptors.

    ``symbols`` has one character per singular point, from the alphabet of the encoder (the
    default encoder uses STEP_UP, STEP_DOWN, ANGLE_TOWARD, ANGLE_OUTWARD). ``descriptors`` has
    one row per symbol (for example bearing, range, near and far range, vertex angle).
    """

    symbols: str
    descriptors: NDArray[np.float32]


@dataclass(frozen=True, slots=True)
class HeavyChange:
    """The decision of a heavy-change test: ``heavy``, its ``score`` and the editorial
    prescription (edit operations ``(op, i, j)``) it was decided from."""

    heavy: bool
    score: float
    prescription: tuple[tuple[str, int, int], ...] = ()


@dataclass(frozen=True, slots=True)
class Reachability:
    """The test on reachability: does one command lead from view a to view b?"""

    reachable: bool
    command: Command | None
    residual: float = math.inf


@dataclass(frozen=True, slots=True, eq=False)
class CommandPair:
    """A cause-and-effect pair for training the inverse memory: the view ``before``, the
    ``command`` executed, and the view ``after``."""

    before: View
    command: Command
    after: View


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


@runtime_checkable
class InverseMemory(Protocol):
    """Slot ``inverse_memory``: inverts "command to change of view"."""

    def train(self, pairs: Sequence[CommandPair]) -> None:
        """Learn from cause-and-effect pairs."""
        ...

    def estimate(self, a: View, b: View) -> Command | None:
        """The command estimated to turn view ``a`` into view ``b``, or ``None`` if unknown."""
        ...

    def reachable(self, a: View, b: View) -> Reachability:
        """The test on reachability of ``b`` from ``a`` by one command."""
        ...


@dataclass(frozen=True, slots=True, eq=False)
class Candidate:
    """A view offered to the loop-closure filters: its id, its view and its code."""

    view_id: int
    view: View
    code: Code


@runtime_checkable
class LoopFilter(Protocol):
    """Slot ``loop_filters``: narrows the candidate old views of a loop closure."""

    def select(self, current: Candidate, candidates: Sequence[Candidate]) -> list[int]:
        """Return the ids of the candidates that may close a loop with ``current``."""
        ...
