"""The replay source ``carmen``: CARMEN laser logs, plain or gzip (slot ``replay``).

It reads ``FLASER`` and ``ROBOTLASER1`` scans and ``ODOM`` lines, with the conventions of
``tests/data/README.md`` and ``docs/replay.md`` (the Radish and Freiburg logs):

- **Bearings.** ``FLASER`` carries no angles: its ``n`` readings span 180 degrees
  counter-clockwise from -90 degrees, either ``180 / n`` degrees apart (``half-open``: the
  last beam at ``90 - 180 / n``) or ``180 / (n - 1)`` apart (``both-ends``: the last at 90).
  The option ``flaser_convention`` names one; ``"auto"`` (the default) picks the one under
  which consecutive scans agree best (:func:`viewatlas.world.log_checks.weigh_bearings`) and
  records the evidence in :attr:`CarmenLog.beam_evidence`. ``ROBOTLASER1`` gives its start
  angle and angular resolution.
- **No return.** Readings that are NaN, negative, or at or beyond ``max_range`` (the SICK
  logs write 81.83 or 81.91 for no return) become ``inf``. ``ROBOTLASER1`` also caps them at its
  own max range.
- **Odometry.** The increment between scans ``k-1`` and ``k`` is
  ``inverse(P[k-1]) o O[k]`` (SE(2) composition). ``P[k-1]`` is scan ``k-1``'s odometry
  pose: the ``odom_*`` triple of ``FLASER``, the robot pose of ``ROBOTLASER1``. ``O[k]`` is
  the last ``ODOM`` line before scan ``k``.
  - In the corrected logs, both triples of a scan hold the SLAM-corrected pose, and the
    ``ODOM`` lines between two scans are that pose composed with the raw increment, so this
    rebuilds the raw odometry (to 0.1 mm and 2e-5 rad on Intel).
  - In a raw log, it is the plain odometry difference.
  - Without an ``ODOM`` line between two scans, ``O[k]`` is scan ``k``'s own odometry pose.
- **Reference pose.** It is the scan's ``x y theta`` (``FLASER``) or the robot pose
  (``ROBOTLASER1``): the corrected pose in a corrected log, which goes to the evaluator only.
  In a raw log that pose is the odometry itself (the ``ODOM`` line before the scan holds it
  exactly); when :data:`ECHO_SHARE` of the first :data:`ECHO_SCANS` scans echo it so, the
  log has no reference and the scans carry none (give ``--reference FILE``).

Other messages (``PARAM``, ``NEFF``, ``SYNC``, ``RLASER``, ...) are ignored.
"""

from __future__ import annotations

import gzip
import io
import itertools
import math
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, ClassVar, Literal, TextIO

import numpy as np
from numpy.typing import NDArray

from viewatlas.core.contracts import View
from viewatlas.core.errors import LogError
from viewatlas.core.geometry import between
from viewatlas.core.hookspecs import hookimpl
from viewatlas.core.limits import MAX_BEAMS
from viewatlas.core.registry import Registry
from viewatlas.core.validation import PositiveOption, rule, validate_options
from viewatlas.world.log_checks import (
    BEAM_PAIRS,
    BeamEvidence,
    bearings_problem,
    layout_spacing,
    motion_pairs,
    round_candidate,
    weigh_bearings,
)
from viewatlas.world.pose import Pose
from viewatlas.world.protocols import ReplayContext, Scan

FlaserConvention = Literal["auto", "half-open", "both-ends"]
"""How ``FLASER`` bearings are laid out: chosen from the log's scans, or one of the two."""

FLASER_CONVENTIONS: tuple[str, ...] = ("half-open", "both-ends")
"""The bearing layouts a ``FLASER`` line may have (:func:`flaser_bearings`)."""

EVIDENCE_MAX_SCANS = 2000
"""With ``flaser_convention = "auto"``, the reader looks at most this many scans ahead for the
:data:`~viewatlas.world.log_checks.BEAM_PAIRS` pairs of scans its evidence needs."""


# (a rule is a module constant: an annotation is evaluated in its class's namespace)
_CONVENTION = rule(
    "'auto', 'half-open' or 'both-ends'", lambda v: v in ("auto", "half-open", "both-ends")
)


@dataclass(frozen=True, slots=True)
class CarmenOptions:
    """The options of ``carmen`` (the ``[replay]`` table when ``use = "carmen"``).

    Attributes:
        max_range: readings at or beyond this (metres) are no returns; the SICK logs write
            81.83 or 81.91 for no return, and real returns end below 40 m.
        flaser_convention: the bearings of ``FLASER`` lines, which carry no angles:
            ``"half-open"`` (``180 / n`` degrees apart), ``"both-ends"`` (``180 / (n - 1)``
            apart, the last beam at +90 degrees) or ``"auto"``: the one under which the first
            pairs of scans agree best, the other one only on clear evidence.
    """

    max_range: PositiveOption = 40.0
    flaser_convention: Annotated[FlaserConvention, _CONVENTION] = "auto"


def no_returns(readings: NDArray[np.float64], max_range: float) -> NDArray[np.float64]:
    """``readings`` with NaN, negative and at-or-beyond-``max_range`` values as ``inf``."""
    out = readings.copy()
    with np.errstate(invalid="ignore"):
        bad = ~np.isfinite(out) | (out < 0.0) | (out >= max_range)
    out[bad] = np.inf
    return out


def flaser_bearings(beams: int, convention: str = "half-open") -> NDArray[np.float64]:
    """FLASER bearings: 180 degrees counter-clockwise from -90, ``180 / n`` apart
    (``"half-open"``) or ``180 / (n - 1)`` apart, ending at +90 (``"both-ends"``)."""
    if convention not in FLASER_CONVENTIONS:
        raise ValueError(f"unknown FLASER convention {convention!r}")
    step = math.pi / beams if convention == "half-open" or beams < 2 else math.pi / (beams - 1)
    return -0.5 * math.pi + np.arange(beams, dtype=np.float64) * step


SAMPLE_SCANS = 20
"""How many scans the sample logs of :meth:`CarmenLog.write_sample` (and ``rosbag``'s) hold."""

SAMPLE_BEAMS = 180
"""The beams of a sample scan: 180 degrees, one degree apart, as the SICK of the Intel log."""

SAMPLE_NO_RETURN = 81.91
"""What a sample scan reads for no return, like the SICK logs."""


SampleScan = tuple[tuple[float, float, float], tuple[float, float, float], list[float], float]
"""One scan of a sample drive: ``(truth, odometry, readings, stamp)``."""


def sample_drive(
    scans: int = SAMPLE_SCANS,
    *,
    beams: int = SAMPLE_BEAMS,
    convention: str = "half-open",
    drift_deg: float = 0.5,
) -> list[SampleScan]:
    """A drive through an empty 12 m x 8 m room, for the sample logs of the conformance kit.

    The robot drives a slow left arc. Each scan is ``(truth, odometry, readings, stamp)``:
    the true pose, the odometry pose (the truth with a heading drift of ``drift_deg`` degrees
    per scan, its position integrated with that heading), ``beams`` readings (the distance to
    the walls by the FLASER bearings of ``convention``, with two beams of each scan reading
    :data:`SAMPLE_NO_RETURN` and, in every fifth scan, one reading NaN) and the time stamp.
    The defaults give the conformance kit's sample; the tests vary them.
    """
    width, height = 12.0, 8.0
    bearings = flaser_bearings(beams, convention)
    drive = []
    x, y, theta = 2.0, 2.0, 0.2
    ox, oy, otheta = x, y, theta
    for k in range(scans):
        angles = theta + bearings
        c, s = np.cos(angles), np.sin(angles)
        with np.errstate(divide="ignore"):
            tx = np.where(c > 0, (width - x) / c, np.where(c < 0, -x / c, np.inf))
            ty = np.where(s > 0, (height - y) / s, np.where(s < 0, -y / s, np.inf))
        readings = [float(v) for v in np.minimum(tx, ty)]
        for beam in ((7 * k) % beams, (7 * k + 90) % beams):
            readings[beam] = SAMPLE_NO_RETURN
        if k % 5 == 2:
            readings[(11 * k) % beams] = math.nan
        drive.append(((x, y, theta), (ox, oy, otheta), readings, 1000.0 + 0.1 * k))
        step, turn = 0.25, 0.05
        x, y, theta = x + step * math.cos(theta), y + step * math.sin(theta), theta + turn
        otheta += turn + math.radians(drift_deg)
        ox, oy = ox + step * math.cos(otheta), oy + step * math.sin(otheta)
    return drive


def write_drive(path: Path, drive: list[SampleScan], *, malformed: bool = False) -> Path:
    """Write a drive (:func:`sample_drive`, or one changed from it) as a raw CARMEN log.

    Each scan becomes an ``ODOM`` line at its odometry pose, then a ``FLASER`` line with its
    readings (``nan`` as such, others to the millimetre), its true pose as the reference, its
    odometry pose and its stamp. With ``malformed``, the scan in the middle has a reading that
    is not a number. Returns ``path``, replaced if it exists.
    """
    lines = ["# A sample log written by viewatlas_plugins.carmen for the conformance kit."]
    for k, (truth, odometry, readings, stamp) in enumerate(drive):
        values = " ".join("nan" if math.isnan(r) else f"{r:.3f}" for r in readings)
        if malformed and k == len(drive) // 2:
            values = "oops " + values.split(" ", 1)[1]
        odom = " ".join(f"{v:.6f}" for v in odometry)
        pose = " ".join(f"{v:.6f}" for v in truth)
        lines.append(f"ODOM {odom} 0 0 0 {stamp:.3f} sample {stamp:.3f}")
        lines.append(
            f"FLASER {len(readings)} {values} {pose} {odom} {stamp:.3f} sample {stamp:.3f}"
        )
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return path


def open_log(path: Path) -> TextIO:
    """The log at ``path`` as text, gunzipped when it is gzip (by its first bytes).

    Raises:
        LogError: it does not exist or cannot be read.
    """
    try:
        with path.open("rb") as raw:
            magic = raw.read(2)
        if magic == b"\x1f\x8b":
            return io.TextIOWrapper(gzip.open(path, "rb"), encoding="utf-8", errors="replace")
        return path.open("r", encoding="utf-8", errors="replace")
    except FileNotFoundError:
        raise LogError(f"log file {path} does not exist.") from None
    except OSError as exc:
        raise LogError(f"log file {path} cannot be read: {exc}.") from None


class _Malformed(Exception):
    """One line is malformed; the message says what is wrong."""


_Parsed = tuple[
    NDArray[np.float64], NDArray[np.float64] | None, float, Pose, tuple[float, float, float], float
]
"""A parsed scan line: ranges, bearings (``None`` for FLASER), max range, reference pose,
odometry pose, stamp."""


@dataclass(frozen=True, slots=True)
class _Record:
    """One scan as parsed; ``bearings`` is ``None`` for a FLASER line (it carries none)."""

    where: str
    ranges: NDArray[np.float64]
    bearings: NDArray[np.float64] | None
    max_range: float
    reference: Pose
    increment: tuple[float, float, float]
    stamp: float
    echo: bool = False
    """Whether the scan's pose equals the ``ODOM`` line just before it: raw odometry, not a
    reference."""
    after_odom: bool = False
    """Whether an ``ODOM`` line came between the previous scan and this one."""


ECHO_SCANS = 200
"""How many first scans decide whether a log's scan poses are only its odometry."""

ECHO_SHARE = 0.95
"""A log is raw (its scan poses are odometry, no reference) when this share of its first
:data:`ECHO_SCANS` scans that follow an ``ODOM`` line carry that line's pose exactly."""


def _echoes(records: list[_Record]) -> bool:
    """Whether the scan poses of these records are the odometry (a raw log)."""
    followed = [r for r in records if r.after_odom]
    return bool(followed) and sum(r.echo for r in followed) >= ECHO_SHARE * len(followed)


def _read_ahead(records: Iterator[_Record]) -> list[_Record]:
    """The first records of a log: enough for the FLASER evidence's pairs of scans, at most
    :data:`EVIDENCE_MAX_SCANS`."""
    ahead: list[_Record] = []
    block = 2 * BEAM_PAIRS
    while len(ahead) < EVIDENCE_MAX_SCANS:
        more = list(itertools.islice(records, min(block, EVIDENCE_MAX_SCANS - len(ahead))))
        ahead += more
        if len(more) < block:
            break
        usable = [r.bearings is None for r in ahead]
        if len(motion_pairs([r.increment for r in ahead], usable)) >= BEAM_PAIRS:
            break
    return ahead


def _stated(beams: int, convention: str) -> BeamEvidence:
    """The record of a FLASER convention named in the config (no evidence measured)."""
    spacing = layout_spacing({c: flaser_bearings(beams, c) for c in FLASER_CONVENTIONS})
    return BeamEvidence(beams, spacing, convention, "option", round_candidate(spacing))


class CarmenLog:
    """Reads a CARMEN log scan by scan (see the module docstring for the conventions).

    Args:
        options: the options.
        context: the log's path and whether to skip malformed lines.

    Raises:
        ConfigError: ``max_range`` is not a finite positive number, or ``flaser_convention``
            is not one of ``auto``, ``half-open`` and ``both-ends``.
    """

    Options: ClassVar[type] = CarmenOptions
    capabilities: ClassVar[tuple[str, ...]] = ("sample",)

    def __init__(self, options: CarmenOptions, context: ReplayContext) -> None:
        validate_options(options, "replay 'carmen'")
        self.options = options
        self.path = Path(context.path)
        self.skip_bad = context.skip_bad
        self._skipped = 0
        self.beam_evidence: BeamEvidence | None = None
        self.has_reference = True
        """Whether the scans' poses are a reference (``False`` for a raw log, whose scan
        poses are its odometry): known once :meth:`scans` has started."""
        """How the ``FLASER`` bearings were chosen (set while :meth:`scans` reads), or ``None``
        before, and for a log without ``FLASER`` lines."""

    @property
    def skipped(self) -> int:
        """How many malformed lines were skipped."""
        return self._skipped

    @staticmethod
    def write_sample(directory: Path, *, malformed: bool = False) -> Path:
        """Write a small raw CARMEN log for the conformance kit and return its path.

        The log holds :data:`SAMPLE_SCANS` ``FLASER`` scans of a drive through a room
        (:func:`sample_drive`), each after an ``ODOM`` line, with a few no-return readings
        (81.91, the SICK's, and ``nan``) and the true pose as the reference. With
        ``malformed``, the scan in the middle has a reading that is not a number, so that the
        log has exactly one malformed line.

        Args:
            directory: an existing directory; the log is ``sample.log`` (or
                ``sample-malformed.log``) in it, replaced if it exists.
            malformed: corrupt one line in the middle.
        """
        path = directory / ("sample-malformed.log" if malformed else "sample.log")
        return write_drive(path, sample_drive(), malformed=malformed)

    def scans(self) -> Iterator[Scan]:
        """The scans of the log, in order.

        With ``flaser_convention = "auto"``, the first scans are read ahead (up to
        :data:`EVIDENCE_MAX_SCANS`) to choose the ``FLASER`` bearings before the first scan is
        given; :attr:`beam_evidence` then says which layout was used and why.

        Raises:
            LogError: the file is missing or unreadable, or (without ``skip_bad``) a line is
                malformed: the message names the file, the line number and what is wrong.
        """
        self._skipped = 0
        self.beam_evidence = None
        records = self._records()
        ahead: list[_Record] = []
        convention: str = self.options.flaser_convention
        if convention == "auto":
            ahead = _read_ahead(records)
            convention = self._weigh(ahead)
        if len(ahead) < ECHO_SCANS:
            ahead += list(itertools.islice(records, ECHO_SCANS - len(ahead)))
        # a raw log's scan poses are its odometry: the evaluator must not take them for truth
        self.has_reference = not _echoes(ahead[:ECHO_SCANS])
        bearings: dict[int, NDArray[np.float64]] = {}
        for index, record in enumerate(itertools.chain(ahead, records)):
            beam_layout = record.bearings
            if beam_layout is None:  # FLASER: the bearings of the chosen convention
                beams = len(record.ranges)
                if beams not in bearings:
                    bearings[beams] = flaser_bearings(beams, convention)
                    if self.beam_evidence is None:
                        self.beam_evidence = _stated(beams, convention)
                beam_layout = bearings[beams].copy()
            view = View(record.ranges, beam_layout, record.max_range, "inf", None)
            reference = record.reference if self.has_reference else None
            yield Scan(index, record.where, view, record.increment, reference, record.stamp)

    def _weigh(self, ahead: list[_Record]) -> str:
        """Choose the FLASER convention from the scans read ahead; record the evidence."""
        flaser = [r.bearings is None for r in ahead]
        if not any(flaser):
            return FLASER_CONVENTIONS[0]
        beams = len(ahead[flaser.index(True)].ranges)
        self.beam_evidence = weigh_bearings(
            [r.ranges for r in ahead],
            [r.increment for r in ahead],
            {c: flaser_bearings(beams, c) for c in FLASER_CONVENTIONS},
            usable=flaser,
            fallback=FLASER_CONVENTIONS[0],
        )
        return self.beam_evidence.picked

    def _records(self) -> Iterator[_Record]:
        """The scans of the log as parsed, FLASER bearings left open (``None``)."""
        beams: int | None = None
        previous_odometry: tuple[float, float, float] | None = None
        last_odom: tuple[float, float, float] | None = None
        with open_log(self.path) as text:
            for number, line in enumerate(text, start=1):
                fields = line.split()
                if not fields or fields[0].startswith("#"):
                    continue
                kind = fields[0]
                try:
                    if kind == "ODOM":
                        last_odom = _triple(fields, 1, "ODOM")
                        continue
                    if kind == "FLASER":
                        parsed = self._flaser(fields)
                    elif kind == "ROBOTLASER1":
                        parsed = self._robotlaser(fields)
                    else:
                        continue
                    ranges, bearings, max_range, reference, odometry_pose, stamp = parsed
                    if beams is None:
                        beams = len(ranges)
                    elif len(ranges) != beams:
                        raise _Malformed(
                            f"{kind} has {len(ranges)} readings, but the log's first scan had "
                            f"{beams}"
                        )
                except _Malformed as exc:
                    if self.skip_bad:
                        self._skipped += 1
                        continue
                    raise LogError(f"{self.path}: line {number}: {exc}.") from None
                if previous_odometry is None:
                    increment = (0.0, 0.0, 0.0)
                else:
                    after = last_odom if last_odom is not None else odometry_pose
                    increment = between(previous_odometry, after)
                after_odom = last_odom is not None
                echo = last_odom is not None and all(
                    abs(u - v) <= 1e-6
                    for u, v in zip(
                        last_odom, (reference.x, reference.y, reference.heading), strict=True
                    )
                )
                previous_odometry, last_odom = odometry_pose, None
                yield _Record(
                    f"line {number}",
                    ranges,
                    bearings,
                    max_range,
                    reference,
                    increment,
                    stamp,
                    echo,
                    after_odom,
                )

    def _flaser(self, fields: list[str]) -> _Parsed:
        n = _count(fields, 1, "FLASER")
        if not 1 <= n <= MAX_BEAMS:
            raise _Malformed(f"FLASER has {n} readings; a scan has 1 to {MAX_BEAMS}")
        readings = _numbers(fields, 2, n, "FLASER readings")
        rest = 2 + n
        reference = _triple(fields, rest, "FLASER x y theta")
        odometry = _triple(fields, rest + 3, "FLASER odom_x odom_y odom_theta")
        stamp = _number(fields, rest + 6, "FLASER ipc_timestamp")
        max_range = self.options.max_range
        return (
            no_returns(readings, max_range),
            None,  # FLASER carries no angles: scans() lays them out
            max_range,
            Pose(*reference),
            odometry,
            stamp,
        )

    def _robotlaser(self, fields: list[str]) -> _Parsed:
        start = _number(fields, 2, "ROBOTLASER1 start_angle")
        resolution = _number(fields, 4, "ROBOTLASER1 angular_res")
        own_max = _number(fields, 5, "ROBOTLASER1 max_range")
        n = _count(fields, 8, "ROBOTLASER1")
        readings = _numbers(fields, 9, n, "ROBOTLASER1 readings")
        m = _count(fields, 9 + n, "ROBOTLASER1 remissions")
        rest = 10 + n + m
        robot = _triple(fields, rest + 3, "ROBOTLASER1 robot_x robot_y robot_theta")
        stamp = _number(fields, rest + 11, "ROBOTLASER1 ipc_timestamp")
        if not resolution > 0:
            raise _Malformed(f"ROBOTLASER1 angular_res must be > 0, not {resolution:g}")
        max_range = min(self.options.max_range, own_max) if own_max > 0 else self.options.max_range
        bearings = start + np.arange(n, dtype=np.float64) * resolution
        problem = bearings_problem(bearings)
        if problem is not None:
            raise _Malformed(f"ROBOTLASER1 {problem}")
        return no_returns(readings, max_range), bearings, max_range, Pose(*robot), robot, stamp


def _number(fields: list[str], at: int, what: str) -> float:
    if at >= len(fields):
        raise _Malformed(f"{what} is missing: the line ends after {len(fields)} fields")
    try:
        value = float(fields[at])
    except ValueError:
        raise _Malformed(f"{what} is {fields[at]!r}, not a number") from None
    return value


def _count(fields: list[str], at: int, what: str) -> int:
    value = _number(fields, at, f"{what} count")
    if not math.isfinite(value) or value != int(value) or value < 0:
        raise _Malformed(f"{what} count is {fields[at]!r}, not a non-negative integer")
    if at + 1 + int(value) > len(fields):
        raise _Malformed(
            f"{what} announces {int(value)} values but the line ends after {len(fields) - at - 1}"
        )
    return int(value)


def _numbers(fields: list[str], at: int, count: int, what: str) -> NDArray[np.float64]:
    try:
        return np.array([float(v) for v in fields[at : at + count]], dtype=np.float64)
    except ValueError:
        bad = next(v for v in fields[at : at + count] if not _is_float(v))
        raise _Malformed(f"{what} hold {bad!r}, not a number") from None


def _triple(fields: list[str], at: int, what: str) -> tuple[float, float, float]:
    x, y, theta = (_number(fields, at + i, what) for i in range(3))
    if not all(math.isfinite(v) for v in (x, y, theta)):
        raise _Malformed(f"{what} is not finite")
    return x, y, theta


def _is_float(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


@hookimpl
def viewatlas_register_replay(registry: Registry) -> None:
    """Register the replay source ``carmen``."""
    registry.add(
        "carmen",
        CarmenLog,
        options=CarmenOptions,
        summary="CARMEN laser logs (FLASER, ROBOTLASER1, ODOM), plain or gzip",
        capabilities=CarmenLog.capabilities,
    )


__all__ = [
    "EVIDENCE_MAX_SCANS",
    "FLASER_CONVENTIONS",
    "SAMPLE_BEAMS",
    "SAMPLE_NO_RETURN",
    "SAMPLE_SCANS",
    "CarmenLog",
    "CarmenOptions",
    "FlaserConvention",
    "SampleScan",
    "flaser_bearings",
    "no_returns",
    "open_log",
    "sample_drive",
    "write_drive",
]
