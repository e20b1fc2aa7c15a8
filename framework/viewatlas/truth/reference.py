"""Reference trajectories for recorded logs given beside them (``viewatlas replay --reference``).

A raw log carries raw odometry only; a separate file then gives a reference pose per scan
(a SLAM-corrected trajectory, a motion-capture track). The format, one line per scan::

    # comments start with '#'
    index timestamp x y theta [kind]

``index`` is the scan's 0-based position in the log, ``timestamp`` its time stamp (seconds),
``x y`` metres and ``theta`` radians in one fixed frame, and ``kind`` an optional word saying
how the pose was made (``keyframe``, ``interpolated``, ``extrapolated``, ...). Scans the file
does not name get no reference pose. The poses reach the evaluator only, never the learner.
"""

from __future__ import annotations

import math
from collections import Counter
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from viewatlas.core.errors import LogError
from viewatlas.core.files import read_text
from viewatlas.world.protocols import Scan

TIMESTAMP_TOLERANCE = 1e-3
"""A reference line's time stamp may differ from its scan's by this many seconds at most."""


@dataclass(frozen=True)
class Reference:
    """A reference trajectory read from a file.

    Attributes:
        path: the file it was read from.
        poses: one row ``x, y, theta`` per scan index named in the file (NaN elsewhere),
            as long as the largest index plus one.
        timestamps: the time stamp of each row (NaN where the file names no scan).
        kinds: how many poses of each ``kind`` the file holds.
        lines: the file's line number of each row (0 where the file names no scan), for
            messages.
    """

    path: Path
    poses: NDArray[np.float64]
    timestamps: NDArray[np.float64]
    kinds: dict[str, int]
    lines: NDArray[np.int64]

    def for_scans(self, scans: list[Scan]) -> NDArray[np.float64]:
        """The reference pose of each of ``scans`` (rows ``x, y, theta``; NaN where none).

        Raises:
            LogError: the file names scans the log does not have, or a time stamp differs
                from its scan's by more than :data:`TIMESTAMP_TOLERANCE`.
        """
        if len(self.poses) > len(scans):
            beyond = int(np.flatnonzero(self.lines[len(scans) :])[0]) + len(scans)
            raise LogError(
                f"reference {self.path}: line {self.lines[beyond]}: names scan {beyond}, but "
                f"the log has {len(scans)} scans (0 to {len(scans) - 1})."
            )
        out = np.full((len(scans), 3), np.nan)
        out[: len(self.poses)] = self.poses
        stamps = np.array([s.timestamp for s in scans[: len(self.poses)]])
        named = np.isfinite(self.timestamps)
        off = np.abs(stamps[named] - self.timestamps[named]) > TIMESTAMP_TOLERANCE
        if off.any():
            index = int(np.flatnonzero(named)[np.argmax(off)])
            raise LogError(
                f"reference {self.path}: line {self.lines[index]}: scan {index} has time stamp "
                f"{self.timestamps[index]:.6f}, but the log's scan {index} has "
                f"{stamps[index]:.6f}, so the file is not this log's reference."
            )
        return out


def read_reference(path: Path) -> Reference:
    """Read a reference trajectory file (the format of this module's docstring).

    Raises:
        LogError: the file is missing, unreadable, or a line is malformed (naming the line).
    """
    text = read_text(path, "reference", LogError)
    rows: dict[int, tuple[float, float, float, float]] = {}
    numbers: dict[int, int] = {}
    kinds: Counter[str] = Counter()
    for number, line in enumerate(text.splitlines(), 1):
        fields = line.split("#", 1)[0].split()
        if not fields:
            continue
        where = f"reference {path}: line {number}"
        if len(fields) not in (5, 6):
            raise LogError(
                f"{where} has {len(fields)} fields; expected 'index timestamp x y theta [kind]'."
            )
        try:
            index = int(fields[0])
            stamp, x, y, theta = (float(v) for v in fields[1:5])
        except ValueError:
            raise LogError(f"{where}: index must be an integer and the rest numbers.") from None
        if index < 0 or index > 10_000_000:
            raise LogError(f"{where}: scan index {index} is out of range.")
        if not all(math.isfinite(v) for v in (stamp, x, y, theta)):
            raise LogError(f"{where}: the time stamp and the pose must be finite.")
        if index in rows:
            raise LogError(
                f"{where}: scan {index} is named twice (first on line {numbers[index]})."
            )
        rows[index] = (stamp, x, y, theta)
        numbers[index] = number
        kinds[fields[5] if len(fields) == 6 else "pose"] += 1
    if not rows:
        raise LogError(f"reference {path} holds no pose.")
    size = max(rows) + 1
    poses = np.full((size, 3), np.nan)
    stamps = np.full(size, np.nan)
    lines = np.zeros(size, dtype=np.int64)
    for index, (stamp, x, y, theta) in rows.items():
        poses[index] = (x, y, theta)
        stamps[index] = stamp
        lines[index] = numbers[index]
    return Reference(path, poses, stamps, dict(kinds), lines)
