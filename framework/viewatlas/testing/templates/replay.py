"""``example-replay``: a viewatlas replay source, as ``viewatlas new-plugin replay`` writes it.

It reads a plain-text pose log: one scan per line, ``time x y theta r_1 ... r_n``, the
robot's odometry pose (metres, radians) and ``n`` ranges over ``fov_deg`` degrees, from right
to left. A reading that is not finite, negative, or at or beyond ``max_range`` is a no return.
The odometry of a scan is the motion since the previous one, in the previous one's frame; the
pose itself is kept as the scan's reference pose, for the evaluator. A line that does not
parse, or has another number of ranges than the first, is malformed. Replace ``_parse`` with
the reader of your format; ``viewatlas check-plugin example-replay`` says what the contract
still needs.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated

import numpy as np

from viewatlas.core.contracts import View
from viewatlas.core.errors import LogError
from viewatlas.core.files import read_text
from viewatlas.core.geometry import wrap_angle
from viewatlas.core.hookspecs import hookimpl
from viewatlas.core.registry import Registry
from viewatlas.core.validation import PositiveOption, rule
from viewatlas.world.pose import Pose
from viewatlas.world.protocols import ReplayContext, Scan

_FOV = rule("in (0, 360]", lambda v: 0 < v <= 360)


@dataclass(frozen=True)
class ExampleReplayOptions:
    """The options of ``example-replay`` (the ``[replay]`` table of a config).

    Attributes:
        fov_deg: the field of view of a scan, degrees, centred on the heading.
        max_range: the scanner's max range, metres.
    """

    fov_deg: Annotated[float, _FOV] = 180.0
    max_range: PositiveOption = 30.0


class ExampleReplay:
    """Scans of a plain-text pose log; see the module's docstring."""

    Options = ExampleReplayOptions
    capabilities = ("sample",)

    def __init__(self, options: ExampleReplayOptions, context: ReplayContext) -> None:
        self.options = options
        self.path = Path(context.path)
        self.skip_bad = context.skip_bad
        self._skipped = 0

    @property
    def skipped(self) -> int:
        """How many malformed lines the last read skipped."""
        return self._skipped

    def _parse(self, line: str, number: int, beams: int | None) -> tuple[float, Pose, list[float]]:
        fields = line.split()
        try:
            values = [float(v) for v in fields]
        except ValueError:
            values = []
        if len(values) < 5 or (beams is not None and len(values) - 4 != beams):
            expected = "at least one range" if beams is None else f"{beams} ranges"
            raise LogError(
                f"log {self.path}, line {number}: expected 'time x y theta' and {expected}."
            )
        if not all(math.isfinite(v) for v in values[:4]):
            raise LogError(f"log {self.path}, line {number}: the time and pose must be finite.")
        return values[0], Pose(values[1], values[2], values[3]), values[4:]

    def scans(self) -> Iterator[Scan]:
        """The scans in the order of the lines."""
        text = read_text(self.path, "log", LogError)
        self._skipped = 0
        previous: Pose | None = None
        beams: int | None = None
        bearings = np.empty(0)
        index = 0
        for number, line in enumerate(text.splitlines(), start=1):
            if not line.strip() or line.startswith("#"):
                continue
            try:
                time, pose, readings = self._parse(line, number, beams)
            except LogError:
                if not self.skip_bad:
                    raise
                self._skipped += 1
                continue
            if beams is None:
                beams = len(readings)
                fov = math.radians(self.options.fov_deg)
                bearings = np.linspace(-fov / 2, fov / 2, beams)
            ranges = np.array(readings, dtype=np.float64)
            with np.errstate(invalid="ignore"):
                ranges[
                    ~(np.isfinite(ranges) & (ranges >= 0) & (ranges < self.options.max_range))
                ] = np.inf
            odometry = (0.0, 0.0, 0.0) if previous is None else _motion(previous, pose)
            view = View(ranges, bearings.copy(), float(self.options.max_range), "inf", None)
            yield Scan(index, f"line {number}", view, odometry, pose, time)
            previous, index = pose, index + 1

    @staticmethod
    def write_sample(directory: Path, *, malformed: bool = False) -> Path:
        """Write a log of 20 scans into ``directory`` (one line malformed, with
        ``malformed``), with a few no-return readings; return its path."""
        lines = []
        for k in range(20):
            x, y, theta = 0.2 * k, 0.05 * k, 0.01 * k
            ranges = [5.0 + math.sin(0.3 * i + 0.1 * k) for i in range(31)]
            ranges[k % 31] = 30.0  # at the max range: no return
            lines.append(" ".join(f"{v:.6f}" for v in (0.1 * k, x, y, theta, *ranges)))
        if malformed:
            lines[10] = "0.9 not a pose"
        path = directory / "sample.log"
        path.write_text("\n".join(lines) + "\n", encoding="utf-8")
        return path


def _motion(before: Pose, after: Pose) -> tuple[float, float, float]:
    """The motion from ``before`` to ``after`` in ``before``'s frame."""
    dx, dy = after.x - before.x, after.y - before.y
    c, s = math.cos(before.heading), math.sin(before.heading)
    return (c * dx + s * dy, -s * dx + c * dy, float(wrap_angle(after.heading - before.heading)))


@hookimpl
def viewatlas_register_replay(registry: Registry) -> None:
    """Register ``example-replay``."""
    registry.add(
        "example-replay",
        ExampleReplay,
        options=ExampleReplayOptions,
        summary="plain-text pose logs: time, pose and ranges per line",
        capabilities=ExampleReplay.capabilities,
    )
