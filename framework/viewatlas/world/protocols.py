"""Contracts of the pose-side slots: the sensor, the observers and the replay source.

These see poses, so they live on the simulator side of the coordinate firewall. The
learning-side contracts are in :mod:`viewatlas.core.contracts`.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Protocol, runtime_checkable

import numpy as np
from numpy.typing import NDArray

from viewatlas.core.contracts import NoReturn, View, ViewBatch
from viewatlas.world.compass import Compass
from viewatlas.world.pose import Pose

if TYPE_CHECKING:  # the protocols load neither open3d nor a world file reader
    from viewatlas.runs.session import Session
    from viewatlas.world.scene import WorldScene
    from viewatlas.world.world import World


@dataclass(frozen=True, slots=True)
class SensorInfo:
    """What a sensor declares about its views.

    Attributes:
        beams: the number of beams of every view.
        fov: the field of view in radians; bearings lie in ``[-fov / 2, fov / 2]``.
        max_range: the largest range a view can report.
        no_return: how a beam with no return is reported (``"inf"`` or ``"max_range"``).
        compass: whether views carry a compass reading.
    """

    beams: int
    fov: float
    max_range: float
    no_return: NoReturn
    compass: bool


@dataclass(frozen=True, eq=False)
class SensorContext:
    """What a sensor factory gets besides its options.

    Attributes:
        world: the world the robot is in.
        scene: the world extruded for open3d ray casting (shared by all sensors of a run).
        rng: the sensor's own seeded random generator (for its noise model).
        compass: the virtual compass, or ``None`` when it is off.
        seed: the run's seed.
    """

    world: World
    scene: WorldScene
    rng: np.random.Generator
    compass: Compass | None
    seed: int


@runtime_checkable
class Sensor(Protocol):
    """Slot ``sensor``: what the robot sees at a pose.

    A sensor must give float64 ranges of a fixed shape, strictly increasing bearings relative
    to the heading, no NaN, no-return beams as its :attr:`info` declares, the same views for the
    same seed, and must not change the poses it is given.
    """

    @property
    def info(self) -> SensorInfo:
        """What the sensor declares about its views."""
        ...

    def sense(self, pose: Pose) -> View:
        """The view at ``pose``."""
        ...

    def sense_batch(self, poses: NDArray[np.float64]) -> ViewBatch:
        """The views at many poses (rows ``[x, y, heading]``), in one ray-casting call."""
        ...


@runtime_checkable
class Observer(Protocol):
    """Slot ``observers``: receives a run's signals and writes files when the run closes."""

    def connect(self, session: Session) -> None:
        """Connect to the signals of ``session`` (called once, before the first step)."""
        ...

    def close(self, out_dir: Path) -> list[Path]:
        """Write this observer's files into ``out_dir`` and return their paths."""
        ...


# -- replay: recorded logs ----------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class Scan:
    """One scan of a recorded log, with what the log says about it.

    Attributes:
        index: the scan's position in the log, from 0.
        where: where it is in the file, for messages (``"line 123"``, ``"message 45"``).
        view: the view: ranges with no-return beams as ``inf``, bearings relative to the
            heading, no compass.
        odometry: the raw odometry increment since the previous scan, ``(dx, dy, dtheta)`` in
            the previous scan's frame (metres, radians); zeros for the first scan.
        reference: the reference pose (SLAM-corrected, or a ground-truth topic); the
            evaluator's only, never the learner's. ``None`` when the log has none.
        timestamp: the scan's time stamp, seconds.
    """

    index: int
    where: str
    view: View
    odometry: tuple[float, float, float]
    reference: Pose | None
    timestamp: float


@dataclass(frozen=True, eq=False)
class ReplayContext:
    """What a replay source's factory gets besides its options.

    Attributes:
        path: the log file (or bag directory) to read.
        skip_bad: skip malformed lines or messages (and count them) instead of stopping.
    """

    path: Path
    skip_bad: bool = False


@runtime_checkable
class ReplaySource(Protocol):
    """Slot ``replay``: the sensor of recorded data, a log read scan by scan.

    Replay sources take a log instead of a pose, so they have their own slot beside
    ``sensor``. A source reads the file given in its :class:`ReplayContext`. A malformed line
    or message raises :class:`viewatlas.core.errors.UserError` naming the file, where in it, and
    what is wrong, unless ``skip_bad`` is set: then it is skipped and counted in
    :attr:`skipped`. Readings that are NaN, negative or at or beyond the max range are no
    returns (``inf``).
    """

    @property
    def skipped(self) -> int:
        """How many malformed lines or messages were skipped so far."""
        ...

    def scans(self) -> Iterator[Scan]:
        """The scans in the order they were recorded."""
        ...
