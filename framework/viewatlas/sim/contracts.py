"""Contracts of the simulator-side slots: the sensor and the observers.

These see poses, so they live on the simulator side of the coordinate firewall. The
learning-side contracts are in :mod:`viewatlas.contracts`.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Protocol, runtime_checkable

import numpy as np
from numpy.typing import NDArray

from viewatlas.contracts import NoReturn, View, ViewBatch
from viewatlas.sim.compass import Compass
from viewatlas.sim.pose import Pose
from viewatlas.sim.scene import WorldScene
from viewatlas.sim.world import World

if TYPE_CHECKING:
    from viewatlas.sim.session import Session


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
