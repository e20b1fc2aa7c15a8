"""The replay source ``rosbag``: 2D laser scans and odometry from ROS bags (slot ``replay``).

It reads ROS 1 bags (a ``.bag`` file) and ROS 2 bags (a directory with ``metadata.yaml``,
sqlite3 or mcap storage) with ``rosbags.highlevel.AnyReader``, which reads both. Type names
are ROS 2's (``sensor_msgs/msg/LaserScan``); a ROS 1 bag's ``sensor_msgs/LaserScan`` is the
same type.

- **Topics.** ``scan_topic`` holds ``sensor_msgs/LaserScan``, ``odom_topic``
  ``nav_msgs/Odometry``, and the optional ``reference_topic`` a ground truth as
  ``nav_msgs/Odometry`` or ``geometry_msgs/PoseStamped``.
- **Time.** Every message is placed at its header stamp (at the bag's receive time when the
  stamp is zero, as from a driver that leaves it unset). ``Scan.timestamp`` is in seconds.
- **Bearings.** ``angle_min + i * angle_increment``; a scan with a negative increment has its
  readings and bearings reversed, so bearings always increase. Every scan must have as many
  beams as the bag's first scan.
- **No return.** Readings that are NaN, negative, below the message's ``range_min``, or at or
  beyond ``min(max_range, range_max)`` become ``inf``; that minimum is the view's max range.
- **Odometry.** Each scan's odometry pose is that of the latest odometry message at or before
  the scan, in SE(2) (the yaw of its quaternion). The increment between scans ``k-1`` and
  ``k`` is ``inverse(O[k-1]) o O[k]``; zeros for the first scan. Scans before the first
  odometry message are skipped and counted in :attr:`RosBag.scans_without_odometry`.
- **Reference pose.** The latest reference message at or before the scan, when it is at most
  :data:`REFERENCE_TOLERANCE` seconds older; else (or without ``reference_topic``) ``None``.
  It goes to the evaluator only.
- **Where.** ``Scan.where`` is ``"message n"``: the scan's position (from 1) among the
  messages of the scan topic, skipped ones included.
"""

from __future__ import annotations

import bisect
import difflib
import math
import shutil
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Annotated, Any, ClassVar

import numpy as np
from numpy.typing import NDArray
from rosbags import rosbag2
from rosbags.highlevel import AnyReader
from rosbags.interfaces import Connection
from rosbags.typesys import Stores, get_typestore
from rosbags.typesys.store import Typestore

from viewatlas.core.contracts import View
from viewatlas.core.errors import LogError
from viewatlas.core.geometry import between
from viewatlas.core.hookspecs import hookimpl
from viewatlas.core.limits import MAX_BEAMS
from viewatlas.core.registry import Registry
from viewatlas.core.validation import FINITE, rule, validate_options
from viewatlas.world.log_checks import bearings_problem
from viewatlas.world.pose import Pose
from viewatlas.world.protocols import ReplayContext, Scan
from viewatlas_plugins.carmen import no_returns, sample_drive

LASER_SCAN = "sensor_msgs/msg/LaserScan"
"""The message type of ``scan_topic``."""

ODOMETRY = "nav_msgs/msg/Odometry"
"""The message type of ``odom_topic`` (and one of ``reference_topic``'s)."""

POSE_STAMPED = "geometry_msgs/msg/PoseStamped"
"""The other message type ``reference_topic`` may have."""

REFERENCE_TOLERANCE = 0.1
"""How much older (seconds) than a scan its reference message may be."""

_NS = 1_000_000_000


# (a rule is a module constant: an annotation is evaluated in its class's namespace)
_TOPIC = rule("a topic", lambda v: isinstance(v, str) and bool(v), verb="name")
_ABOVE_ZERO = rule("> 0", lambda v: v > 0)
_NOT_NEGATIVE = rule(">= 0", lambda v: v >= 0)


@dataclass(frozen=True, slots=True)
class RosbagOptions:
    """The options of ``rosbag`` (the ``[replay]`` table when ``use = "rosbag"``).

    Attributes:
        scan_topic: the ``sensor_msgs/LaserScan`` topic.
        odom_topic: the ``nav_msgs/Odometry`` topic of the raw odometry.
        reference_topic: a ground-truth ``nav_msgs/Odometry`` or ``geometry_msgs/PoseStamped``
            topic for the evaluator; ``""`` for none (every ``Scan.reference`` is ``None``).
        max_range: readings at or beyond this (metres), or beyond a message's own
            ``range_max`` when that is smaller, are no returns.
    """

    scan_topic: Annotated[str, _TOPIC] = "/scan"
    odom_topic: Annotated[str, _TOPIC] = "/odom"
    reference_topic: str = ""
    max_range: Annotated[float, _ABOVE_ZERO, _NOT_NEGATIVE, FINITE] = 40.0


class _Malformed(Exception):
    """One message is malformed; the message says what is wrong."""


@dataclass(slots=True)
class _Track:
    """The SE(2) poses of a pose topic, sorted by time stamp (nanoseconds)."""

    stamps: list[int] = field(default_factory=list)
    poses: list[tuple[float, float, float]] = field(default_factory=list)

    def latest(self, stamp: int) -> tuple[int, tuple[float, float, float]] | None:
        """The stamp and pose of the latest message at or before ``stamp``, if any."""
        at = bisect.bisect_right(self.stamps, stamp) - 1
        return None if at < 0 else (self.stamps[at], self.poses[at])


@contextmanager
def open_bag(path: Path) -> Iterator[AnyReader]:
    """The ROS 1 or ROS 2 bag at ``path``, open while the ``with`` block runs.

    ``path`` is a ROS 1 ``.bag`` file or a ROS 2 bag directory; a file inside a ROS 2 bag
    directory (its ``metadata.yaml`` or storage file) stands for the directory.

    Raises:
        LogError: the bag does not exist or cannot be opened.
    """
    bag = path
    if path.is_file() and path.suffix != ".bag" and (path.parent / "metadata.yaml").is_file():
        bag = path.parent
    if not bag.exists():
        raise LogError(f"bag {path} does not exist.")
    try:
        reader = AnyReader([bag], default_typestore=get_typestore(Stores.LATEST))
        reader.open()
    # rosbags raises its own errors, and also OSError, sqlite3 or YAML errors for some files.
    except Exception as exc:
        reason = str(exc).rstrip(". ")
        raise LogError(f"bag {path} cannot be opened: {type(exc).__name__}: {reason}.") from None
    try:
        yield reader
    finally:
        reader.close()


class RosBag:
    """Reads a ROS 1 or ROS 2 bag scan by scan (see the module docstring for the conventions).

    Args:
        options: the options.
        context: the bag's path and whether to skip malformed messages.

    Raises:
        ConfigError: ``max_range`` is not a finite positive number, or ``scan_topic`` or
            ``odom_topic`` is empty.
    """

    Options: ClassVar[type] = RosbagOptions
    capabilities: ClassVar[tuple[str, ...]] = ("sample",)

    def __init__(self, options: RosbagOptions, context: ReplayContext) -> None:
        validate_options(options, "replay 'rosbag'")
        self.options = options
        self.path = Path(context.path)
        self.skip_bad = context.skip_bad
        self._skipped = 0
        self._without_odometry = 0

    @property
    def skipped(self) -> int:
        """How many malformed messages (scans, odometry or reference poses) were skipped."""
        return self._skipped

    @staticmethod
    def write_sample(directory: Path, *, malformed: bool = False) -> Path:
        """Write a small ROS 2 bag (sqlite3) for the conformance kit and return its path.

        It holds the drive of ``carmen``'s sample log (:func:`~viewatlas_plugins.carmen.
        sample_drive`): :data:`~viewatlas_plugins.carmen.SAMPLE_SCANS` ``LaserScan`` messages
        on ``/scan`` with a few no-return readings (81.91 beyond ``range_max``, and NaN), an
        ``Odometry`` message on ``/odom`` at each scan's stamp and the true pose as a
        ``PoseStamped`` on ``/ground_truth`` (read when ``reference_topic`` names it). With
        ``malformed``, the scan message in the middle holds bytes that do not deserialize, so
        that the bag has exactly one malformed message.

        Args:
            directory: an existing directory; the bag is the directory ``sample-bag`` (or
                ``sample-malformed-bag``) in it, replaced if it exists.
            malformed: corrupt one scan message in the middle.
        """
        path = directory / ("sample-malformed-bag" if malformed else "sample-bag")
        if path.exists():
            shutil.rmtree(path)
        store = get_typestore(Stores.ROS2_HUMBLE)
        drive = sample_drive()
        with rosbag2.Writer(path, version=9) as writer:
            scan = writer.add_connection("/scan", LASER_SCAN, typestore=store)
            odom = writer.add_connection("/odom", ODOMETRY, typestore=store)
            truth = writer.add_connection("/ground_truth", POSE_STAMPED, typestore=store)
            for k, (true_pose, odometry_pose, readings, seconds) in enumerate(drive):
                stamp = round(seconds * _NS)
                header = _sample_header(store, stamp)
                writer.write(
                    odom,
                    stamp,
                    store.serialize_cdr(_sample_odometry(store, header, odometry_pose), ODOMETRY),
                )
                pose = store.types[POSE_STAMPED](header=header, pose=_sample_pose(store, true_pose))
                writer.write(truth, stamp, store.serialize_cdr(pose, POSE_STAMPED))
                if malformed and k == len(drive) // 2:
                    writer.write(scan, stamp, b"\x00\x01\x00\x00\x07")
                    continue
                message = store.types[LASER_SCAN](
                    header=header,
                    angle_min=-0.5 * math.pi,
                    angle_max=-0.5 * math.pi + (len(readings) - 1) * (math.pi / len(readings)),
                    angle_increment=math.pi / len(readings),
                    time_increment=0.0,
                    scan_time=0.0,
                    range_min=0.0,
                    range_max=81.9,  # the SICK of the Intel log: its no-return 81.91 is beyond
                    ranges=np.asarray(readings, dtype=np.float32),
                    intensities=np.zeros(0, dtype=np.float32),
                )
                writer.write(scan, stamp, store.serialize_cdr(message, LASER_SCAN))
        return path

    @property
    def scans_without_odometry(self) -> int:
        """How many scans came before the first odometry message (skipped, not an error)."""
        return self._without_odometry

    def scans(self) -> Iterator[Scan]:
        """The scans of the bag, in the order they were recorded.

        Raises:
            LogError: the bag is missing or cannot be opened, a topic option names a topic the
                bag does not have or one of another type, or (without ``skip_bad``) a message
                is malformed: the message names the bag, the message and what is wrong.
        """
        self._skipped = 0
        self._without_odometry = 0
        options = self.options
        with open_bag(self.path) as reader:
            scan_conns = self._connections(reader, "scan_topic", (LASER_SCAN,))
            odom_conns = self._connections(reader, "odom_topic", (ODOMETRY,))
            odometry = self._track(reader, odom_conns, options.odom_topic)
            reference: _Track | None = None
            if options.reference_topic:
                ref_conns = self._connections(reader, "reference_topic", (ODOMETRY, POSE_STAMPED))
                reference = self._track(reader, ref_conns, options.reference_topic)
            yield from self._scans(reader, scan_conns, odometry, reference)

    def _scans(
        self,
        reader: AnyReader,
        connections: list[Connection],
        odometry: _Track,
        reference: _Track | None,
    ) -> Iterator[Scan]:
        beams: int | None = None
        previous: tuple[float, float, float] | None = None
        tolerance = round(REFERENCE_TOLERANCE * _NS)
        index = 0
        for number, (connection, received, raw) in enumerate(
            reader.messages(connections=connections), start=1
        ):
            try:
                message = _deserialize(reader, raw, connection.msgtype)
                ranges, bearings, max_range = self._laser(message)
                stamp = _stamp(message, received)
                if beams is None:
                    beams = len(ranges)
                elif len(ranges) != beams:
                    raise _Malformed(
                        f"the scan has {len(ranges)} readings, but the bag's first scan had {beams}"
                    )
            except _Malformed as exc:
                self._fail(number, self.options.scan_topic, exc)
                continue
            at = odometry.latest(stamp)
            if at is None:
                self._without_odometry += 1
                continue
            pose = at[1]
            increment = (0.0, 0.0, 0.0) if previous is None else between(previous, pose)
            previous = pose
            ref: Pose | None = None
            if reference is not None:
                found = reference.latest(stamp)
                if found is not None and stamp - found[0] <= tolerance:
                    ref = Pose(*found[1])
            view = View(ranges, bearings, max_range, "inf", None)
            yield Scan(index, f"message {number}", view, increment, ref, stamp / _NS)
            index += 1

    def _laser(self, message: Any) -> tuple[NDArray[np.float64], NDArray[np.float64], float]:
        """The no-return-cleaned ranges, increasing bearings and max range of a LaserScan."""
        if not 1 <= len(message.ranges) <= MAX_BEAMS:
            raise _Malformed(
                f"the scan has {len(message.ranges)} readings; a scan has 1 to {MAX_BEAMS}"
            )
        readings = np.asarray(message.ranges, dtype=np.float64).reshape(-1)
        angle_min = float(message.angle_min)
        increment = float(message.angle_increment)
        if not math.isfinite(angle_min):
            raise _Malformed(f"angle_min is {angle_min}, not a finite number")
        if not math.isfinite(increment) or increment == 0.0:
            raise _Malformed(f"angle_increment is {increment}, not a finite non-zero number")
        bearings = angle_min + np.arange(readings.size, dtype=np.float64) * increment
        if increment < 0.0:
            readings, bearings = readings[::-1].copy(), bearings[::-1].copy()
        problem = bearings_problem(bearings)
        if problem is not None:
            raise _Malformed(problem)
        own_max = float(message.range_max)
        max_range = self.options.max_range
        if math.isfinite(own_max) and own_max > 0.0:
            max_range = min(max_range, own_max)
        ranges = no_returns(readings, max_range)
        range_min = float(message.range_min)
        if math.isfinite(range_min) and range_min > 0.0:
            ranges[ranges < range_min] = np.inf
        return ranges, bearings, max_range

    def _connections(
        self, reader: AnyReader, option: str, types: tuple[str, ...]
    ) -> list[Connection]:
        """The connections of the topic that ``option`` names, checked for its type.

        Raises:
            LogError: the bag has no such topic (the message lists its topics with their
                types), or the topic has another type.
        """
        topic: str = getattr(self.options, option)
        topics = reader.topics
        if topic not in topics:
            listed = ", ".join(f"{name} ({info.msgtype})" for name, info in sorted(topics.items()))
            close = difflib.get_close_matches(topic, list(topics), n=1)
            hint = f" (did you mean {close[0]!r}?)" if close else ""
            raise LogError(
                f"bag {self.path} has no topic {topic!r} for option {option!r}{hint}; its topics "
                f"are: {listed or 'none'}."
            )
        have = {c.msgtype for c in topics[topic].connections}
        if not have or not have <= set(types):
            raise LogError(
                f"bag {self.path}: topic {topic!r} (option {option!r}) holds "
                f"{', '.join(sorted(have)) or 'no type'}, not {' or '.join(types)}."
            )
        return list(topics[topic].connections)

    def _track(self, reader: AnyReader, connections: list[Connection], topic: str) -> _Track:
        """The SE(2) poses of a pose topic (Odometry or PoseStamped), sorted by stamp."""
        entries: list[tuple[int, tuple[float, float, float]]] = []
        for number, (connection, received, raw) in enumerate(
            reader.messages(connections=connections), start=1
        ):
            try:
                message = _deserialize(reader, raw, connection.msgtype)
                pose = _se2(message.pose.pose if connection.msgtype == ODOMETRY else message.pose)
                entries.append((_stamp(message, received), pose))
            except _Malformed as exc:
                self._fail(number, topic, exc)
        entries.sort(key=lambda entry: entry[0])
        return _Track([s for s, _ in entries], [p for _, p in entries])

    def _fail(self, number: int, topic: str, exc: _Malformed) -> None:
        """Count a malformed message under ``skip_bad``; else raise the LogError for it."""
        if not self.skip_bad:
            raise LogError(f"{self.path}: message {number} on {topic}: {exc}.") from None
        self._skipped += 1


def _sample_header(store: Typestore, stamp: int) -> Any:
    t = store.types
    time = t["builtin_interfaces/msg/Time"](sec=stamp // _NS, nanosec=stamp % _NS)
    return t["std_msgs/msg/Header"](stamp=time, frame_id="base_link")


def _sample_pose(store: Typestore, pose: tuple[float, float, float]) -> Any:
    t = store.types
    x, y, yaw = pose
    return t["geometry_msgs/msg/Pose"](
        position=t["geometry_msgs/msg/Point"](x=x, y=y, z=0.0),
        orientation=t["geometry_msgs/msg/Quaternion"](
            x=0.0, y=0.0, z=math.sin(yaw / 2), w=math.cos(yaw / 2)
        ),
    )


def _sample_odometry(store: Typestore, header: Any, pose: tuple[float, float, float]) -> Any:
    t = store.types
    still = t["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=0.0)
    return t[ODOMETRY](
        header=header,
        child_frame_id="base_link",
        pose=t["geometry_msgs/msg/PoseWithCovariance"](
            pose=_sample_pose(store, pose), covariance=np.zeros(36)
        ),
        twist=t["geometry_msgs/msg/TwistWithCovariance"](
            twist=t["geometry_msgs/msg/Twist"](linear=still, angular=still),
            covariance=np.zeros(36),
        ),
    )


def _deserialize(reader: AnyReader, raw: bytes, msgtype: str) -> Any:
    try:
        return reader.deserialize(raw, msgtype)
    # Corrupt data can fail anywhere in the generated deserializers (struct, index, unicode).
    except Exception as exc:
        reason = str(exc).rstrip(". ")
        raise _Malformed(f"it cannot be deserialized as {msgtype}: {reason}") from None


def _stamp(message: Any, received: int) -> int:
    """The header stamp in nanoseconds, or the receive time when the stamp is zero."""
    stamp = message.header.stamp
    nanoseconds = int(stamp.sec) * _NS + int(stamp.nanosec)
    return nanoseconds if nanoseconds != 0 else int(received)


def _se2(pose: Any) -> tuple[float, float, float]:
    """A ``geometry_msgs/Pose`` as ``(x, y, yaw)``."""
    x, y = float(pose.position.x), float(pose.position.y)
    q = pose.orientation
    qx, qy, qz, qw = (float(v) for v in (q.x, q.y, q.z, q.w))
    if not all(math.isfinite(v) for v in (x, y, qx, qy, qz, qw)):
        raise _Malformed("the pose is not finite")
    if qx * qx + qy * qy + qz * qz + qw * qw == 0.0:
        raise _Malformed("the orientation quaternion is zero")
    # The yaw of a quaternion of any norm: both arguments scale with its squared norm.
    yaw = math.atan2(2.0 * (qw * qz + qx * qy), qw * qw + qx * qx - qy * qy - qz * qz)
    return x, y, yaw


@hookimpl
def viewatlas_register_replay(registry: Registry) -> None:
    """Register the replay source ``rosbag``."""
    registry.add(
        "rosbag",
        RosBag,
        options=RosbagOptions,
        summary="ROS 1 and ROS 2 bags (sensor_msgs/LaserScan, nav_msgs/Odometry)",
        capabilities=RosBag.capabilities,
    )


__all__ = [
    "LASER_SCAN",
    "ODOMETRY",
    "POSE_STAMPED",
    "REFERENCE_TOLERANCE",
    "RosBag",
    "RosbagOptions",
    "open_bag",
]
