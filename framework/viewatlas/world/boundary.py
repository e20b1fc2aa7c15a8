"""Run-time contract checks at the slot boundary, for the pose-side slots.

The sensor, observer and replay guards of :mod:`viewatlas.core.boundary`'s kind: the host
wraps each component it builds, and the guard checks the type, shape and dtype of what the
plugin returns where the host receives it, ending the command with one sentence naming the
plugin and the rule (:class:`~viewatlas.core.boundary.ContractError`). A sensor returning
ranges of the wrong shape stops at ``sense()``, not inside the drawings.
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from viewatlas.core.boundary import Guard, kind
from viewatlas.core.contracts import View, ViewBatch
from viewatlas.world.pose import Pose
from viewatlas.world.protocols import Scan, SensorInfo

_F64 = np.dtype(np.float64)


def _array_problem(name: str, array: object, shape: tuple[int, ...]) -> str | None:
    """What is wrong with ``array`` as a float64 array of ``shape``, or ``None``."""
    if not isinstance(array, np.ndarray) or array.dtype != _F64 or array.shape != shape:
        what = kind(array)
        if isinstance(array, np.ndarray):
            what = f"{array.dtype} of shape {array.shape}"
        return f"{name} must be a float64 array of shape {shape}, not {what}"
    return None


def view_problem(view: object, beams: int | None, compass: bool | None) -> str | None:
    """What is wrong with ``view`` as a :class:`View` of ``beams`` beams (any number when
    ``None``) with a compass reading exactly when ``compass`` (either when ``None``)."""
    if not isinstance(view, View):
        return f"it must return a View, not {kind(view)}"
    ranges = view.ranges
    n = beams if beams is not None else getattr(ranges, "shape", (0,))[0]
    problem = _array_problem("a View's ranges", ranges, (n,)) or _array_problem(
        "a View's bearings", view.bearings, (n,)
    )
    if problem is not None:
        return problem
    if compass is not None and (view.compass is None) == compass:
        return "a View's compass must be a float when info.compass is true, and None otherwise"
    return None


class GuardedSensor(Guard):
    """A sensor whose views are checked against its :class:`SensorInfo`."""

    __slots__ = ("_beams", "_compass")
    contract = "Sensor"

    def __init__(self, component: Any, where: str) -> None:
        super().__init__(component, where)
        info = component.info
        if not isinstance(info, SensorInfo):
            self.broken(f"info must be a SensorInfo, not {kind(info)}")
        self._beams = info.beams
        self._compass = info.compass

    @property
    def info(self) -> SensorInfo:
        """The component's info."""
        info: SensorInfo = self.component.info
        return info

    def sense(self, pose: Pose) -> View:
        """The component's view at ``pose``, checked."""
        view = self.component.sense(pose)
        problem = view_problem(view, self._beams, self._compass)
        if problem is not None:
            self.broken(f"sense(pose): {problem} (info.beams = {self._beams})")
        return view  # type: ignore[no-any-return]

    def sense_batch(self, poses: NDArray[np.float64]) -> ViewBatch:
        """The component's views at ``poses``, checked."""
        batch = self.component.sense_batch(poses)
        if not isinstance(batch, ViewBatch):
            self.broken(f"sense_batch(poses) must return a ViewBatch, not {kind(batch)}")
        shape = (len(poses), self._beams)
        problem = _array_problem("a ViewBatch's ranges", batch.ranges, shape) or _array_problem(
            "a ViewBatch's bearings", batch.bearings, (self._beams,)
        )
        if problem is None and (batch.compass is None) == self._compass:
            problem = "a ViewBatch's compass must be an array when info.compass is true"
        if problem is not None:
            self.broken(f"sense_batch(poses): {problem}")
        return batch


class GuardedObserver(Guard):
    """An observer whose list of written files is checked."""

    __slots__ = ()
    contract = "Observer"

    def connect(self, session: Any) -> None:
        """Connect the component."""
        self.component.connect(session)

    def close(self, out_dir: Path) -> list[Path]:
        """The component's written files, checked to be a list of paths."""
        written = self.component.close(out_dir)
        if not isinstance(written, list) or not all(isinstance(p, Path) for p in written):
            self.broken(f"close(out_dir) must return a list of pathlib.Path, not {written!r}")
        return written


class GuardedReplay(Guard):
    """A replay source whose scans are checked one by one as they are read."""

    __slots__ = ()
    contract = "ReplaySource"

    @property
    def skipped(self) -> int:
        """The component's count of skipped records, checked to be an int."""
        skipped = self.component.skipped
        if type(skipped) is not int:
            self.broken(f"skipped must be an int, not {kind(skipped)}")
        return skipped

    def scans(self) -> Iterator[Scan]:
        """The component's scans, each checked: a Scan whose view has as many beams as the
        first one's."""
        beams: int | None = None
        for scan in self.component.scans():
            if not isinstance(scan, Scan):
                self.broken(f"scans() must yield Scan records, not {kind(scan)}")
            problem = view_problem(scan.view, beams, None)
            if problem is not None:
                self.broken(f"scans(), {scan.where}: {problem}")
            beams = scan.view.beams
            yield scan


__all__ = ["GuardedObserver", "GuardedReplay", "GuardedSensor", "view_problem"]
