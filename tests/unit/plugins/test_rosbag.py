"""The replay source rosbag: bags written from the Intel log replay like the log itself.

The fixture writes the first scans of the Intel CARMEN log into a ROS 2 bag (sqlite3 and
mcap) and a ROS 1 bag with ``rosbags``: LaserScan as the log's readings, ``/odom`` the raw
odometry rebuilt from the ``carmen`` increments, ``/ground_truth`` the corrected poses. Small
hand-made bags cover the no-return rules, reversed scans, missing odometry, the reference
tolerance and the malformed messages.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from numpy.typing import ArrayLike
from rosbags import rosbag1, rosbag2
from rosbags.interfaces import Connection
from rosbags.rosbag2 import StoragePlugin
from rosbags.typesys import Stores, get_typestore
from rosbags.typesys.store import Typestore

from paths import TESTS
from viewatlas.core.errors import ConfigError, LogError
from viewatlas.core.geometry import between, compose, wrap_angle
from viewatlas.host import PluginHost
from viewatlas.world.protocols import ReplayContext, ReplaySource, Scan
from viewatlas_plugins.rosbag import LASER_SCAN, ODOMETRY, POSE_STAMPED, RosBag

_HERE = TESTS
_INTEL = _HERE / "data" / "intel-corrected.log.gz"
if not _INTEL.exists():
    _INTEL = _HERE.parents[1] / "shared" / "data" / "intel" / "intel-corrected.log.gz"

SCANS = 150
KINDS = ("ros2-sqlite3", "ros2-mcap", "ros1")
NS = 1_000_000_000


# -- writing bags -------------------------------------------------------------------------


@dataclass(frozen=True)
class Record:
    """One message to write: its topic, type, header stamp (ns) and fields (or raw bytes)."""

    topic: str
    msgtype: str
    stamp: int
    fields: dict[str, Any] = field(default_factory=dict)
    raw: bytes | None = None


def laser(stamp: int, ranges: ArrayLike, **fields: Any) -> Record:
    """A LaserScan record like the Intel log's SICK: 1 degree from -90, range_max 81.9."""
    values: dict[str, Any] = {
        "angle_min": -math.pi / 2,
        "angle_increment": math.pi / 180,
        "range_min": 0.0,
        "range_max": 81.9,
        "ranges": np.asarray(ranges, dtype=np.float32),
    }
    values.update(fields)
    return Record("/scan", LASER_SCAN, stamp, values)


def odometry(
    stamp: int, pose: tuple[float, float, float], topic: str = "/odom", msgtype: str = ODOMETRY
) -> Record:
    """An Odometry (or PoseStamped) record at the SE(2) ``pose``."""
    return Record(topic, msgtype, stamp, {"pose": pose})


def write_bag(path: Path, records: Sequence[Record], kind: str = "ros2-sqlite3") -> Path:
    """Write ``records`` (in stamp order) to a new bag of ``kind``; return the bag's path."""
    ros1 = kind == "ros1"
    store = get_typestore(Stores.ROS1_NOETIC if ros1 else Stores.ROS2_HUMBLE)
    writer: rosbag1.Writer | rosbag2.Writer
    if ros1:
        path = path.with_suffix(".bag")
        writer = rosbag1.Writer(path)
    else:
        plugin = StoragePlugin.MCAP if kind == "ros2-mcap" else StoragePlugin.SQLITE3
        writer = rosbag2.Writer(path, version=9, storage_plugin=plugin)
    connections: dict[tuple[str, str], Connection] = {}
    with writer:
        for seq, record in enumerate(sorted(records, key=lambda r: r.stamp)):
            key = (record.topic, record.msgtype)
            if key not in connections:
                connections[key] = writer.add_connection(*key, typestore=store)
            if record.raw is not None:
                data: bytes | memoryview = record.raw
            else:
                message = _message(store, record, seq, ros1)
                data = (
                    store.serialize_ros1(message, record.msgtype)
                    if ros1
                    else store.serialize_cdr(message, record.msgtype)
                )
            writer.write(connections[key], record.stamp, data)
    return path


def _message(store: Typestore, record: Record, seq: int, ros1: bool) -> object:
    t = store.types
    stamp = t["builtin_interfaces/msg/Time"](sec=record.stamp // NS, nanosec=record.stamp % NS)
    if ros1:
        header = t["std_msgs/msg/Header"](seq=seq, stamp=stamp, frame_id="base_link")
    else:
        header = t["std_msgs/msg/Header"](stamp=stamp, frame_id="base_link")
    if record.msgtype == LASER_SCAN:
        f = record.fields
        return t[LASER_SCAN](
            header=header,
            angle_min=f["angle_min"],
            angle_max=f["angle_min"] + (len(f["ranges"]) - 1) * f["angle_increment"],
            angle_increment=f["angle_increment"],
            time_increment=0.0,
            scan_time=0.0,
            range_min=f["range_min"],
            range_max=f["range_max"],
            ranges=f["ranges"],
            intensities=np.zeros(0, dtype=np.float32),
        )
    x, y, yaw = record.fields["pose"]
    pose = t["geometry_msgs/msg/Pose"](
        position=t["geometry_msgs/msg/Point"](x=x, y=y, z=0.0),
        orientation=t["geometry_msgs/msg/Quaternion"](
            x=0.0, y=0.0, z=math.sin(yaw / 2), w=math.cos(yaw / 2)
        ),
    )
    if record.msgtype == POSE_STAMPED:
        return t[POSE_STAMPED](header=header, pose=pose)
    vector = t["geometry_msgs/msg/Vector3"]
    return t[ODOMETRY](
        header=header,
        child_frame_id="base_link",
        pose=t["geometry_msgs/msg/PoseWithCovariance"](pose=pose, covariance=np.zeros(36)),
        twist=t["geometry_msgs/msg/TwistWithCovariance"](
            twist=t["geometry_msgs/msg/Twist"](
                linear=vector(x=0.0, y=0.0, z=0.0), angular=vector(x=0.0, y=0.0, z=0.0)
            ),
            covariance=np.zeros(36),
        ),
    )


def replay(bag: Path, skip_bad: bool = False, **options: Any) -> RosBag:
    """The rosbag source on ``bag``, built through the plugin host."""
    source = PluginHost().build("replay", "rosbag", options, ReplayContext(bag, skip_bad))
    source = source.component  # the host hands it out behind the slot's contract guard
    assert isinstance(source, RosBag)
    return source


def pose_of(scan: Scan) -> tuple[float, float, float]:
    assert scan.reference is not None
    return (scan.reference.x, scan.reference.y, scan.reference.heading)


# -- the Intel log as a bag ---------------------------------------------------------------


@pytest.fixture(scope="module")
def intel() -> list[Scan]:
    """The first scans of the Intel log, read by the carmen source."""
    source = PluginHost().build("replay", "carmen", {}, ReplayContext(_INTEL))
    scans = list(itertools.islice(source.scans(), SCANS))
    # The log's time stamps go back four times later on (first at scan 295); odometry is
    # looked up by time stamp, so the comparison needs them increasing.
    assert all(a.timestamp < b.timestamp for a, b in itertools.pairwise(scans))
    return scans


def intel_records(scans: Sequence[Scan]) -> list[Record]:
    """LaserScan, raw /odom and /ground_truth records of the carmen ``scans``."""
    records: list[Record] = []
    raw = pose_of(scans[0])
    for k, scan in enumerate(scans):
        if k:
            raw = compose(raw, scan.odometry)
        stamp = round(scan.timestamp * NS)
        ranges = np.where(np.isinf(scan.view.ranges), 81.83, scan.view.ranges)
        records.append(laser(stamp, ranges))
        records.append(odometry(stamp, raw))
        records.append(odometry(stamp, pose_of(scan), topic="/ground_truth"))
    return records


@pytest.fixture(scope="module", params=KINDS)
def intel_bag(
    request: pytest.FixtureRequest, intel: list[Scan], tmp_path_factory: pytest.TempPathFactory
) -> Path:
    """The Intel scans written as a bag of each kind."""
    kind: str = request.param
    return write_bag(tmp_path_factory.mktemp(kind) / "intel", intel_records(intel), kind)


def test_a_bag_written_from_the_intel_log_replays_like_the_log(
    intel_bag: Path, intel: list[Scan]
) -> None:
    source = replay(intel_bag, reference_topic="/ground_truth")
    assert isinstance(source, ReplaySource)
    scans = list(source.scans())
    assert len(scans) == len(intel) == SCANS
    for k, (got, want) in enumerate(zip(scans, intel, strict=True)):
        assert (got.index, got.where) == (k, f"message {k + 1}")
        assert got.view.max_range == want.view.max_range == 40.0
        assert np.array_equal(np.isinf(got.view.ranges), np.isinf(want.view.ranges))
        # LaserScan's ranges and angles are float32: equal to the log's to float32 precision
        # (its angle_min alone is 4.4e-8 rad from -pi/2; 180 increments add 2.4e-8).
        np.testing.assert_allclose(got.view.ranges, want.view.ranges, rtol=1e-6, atol=0)
        np.testing.assert_allclose(got.view.bearings, want.view.bearings, rtol=0, atol=1e-7)
        assert np.all(np.diff(got.view.bearings) > 0)
        np.testing.assert_allclose(got.odometry, want.odometry, rtol=0, atol=1e-6)
        gx, gy, gh = pose_of(got)
        wx, wy, wh = pose_of(want)
        assert math.hypot(gx - wx, gy - wy) < 1e-6
        assert abs(wrap_angle(gh - wh)) < 1e-6
        assert got.timestamp == pytest.approx(want.timestamp, abs=1e-9)
    assert np.isinf(np.concatenate([s.view.ranges for s in scans])).any()
    assert (source.skipped, source.scans_without_odometry) == (0, 0)


def test_without_a_reference_topic_scans_have_no_reference(intel_bag: Path) -> None:
    scans = list(itertools.islice(replay(intel_bag).scans(), 5))
    assert len(scans) == 5
    assert all(scan.reference is None for scan in scans)


def test_a_topic_the_bag_lacks_is_an_error_listing_its_topics(intel_bag: Path) -> None:
    with pytest.raises(LogError) as caught:
        list(replay(intel_bag, scan_topic="/scn").scans())
    text = str(caught.value)
    assert "'/scn'" in text and "did you mean '/scan'" in text
    for listed in (
        "/scan (sensor_msgs/msg/LaserScan)",
        "/odom (nav_msgs/msg/Odometry)",
        "/ground_truth (nav_msgs/msg/Odometry)",
    ):
        assert listed in text
    with pytest.raises(LogError, match="option 'reference_topic'"):
        list(replay(intel_bag, reference_topic="/truth").scans())


def test_a_topic_of_another_type_is_an_error(intel_bag: Path) -> None:
    with pytest.raises(LogError, match=r"'/odom' \(option 'scan_topic'\) holds nav_msgs/msg/Odom"):
        list(replay(intel_bag, scan_topic="/odom").scans())


# -- hand-made bags -----------------------------------------------------------------------


def simple_records(count: int, beams: int = 180) -> list[Record]:
    """``count`` scans 1 s apart, each with an /odom pose 0.5 m further along x."""
    records: list[Record] = []
    for k in range(count):
        records.append(laser((k + 1) * NS, np.full(beams, 2.0 + k)))
        records.append(odometry((k + 1) * NS, (0.5 * k, 0.0, 0.1 * k)))
    return records


@pytest.mark.parametrize("kind", ["ros2-sqlite3", "ros1"])
def test_a_change_of_beam_count_is_malformed_and_can_be_skipped(tmp_path: Path, kind: str) -> None:
    records = simple_records(5)
    records[4] = laser(3 * NS, np.full(179, 4.0))  # message 3 of /scan
    bag = write_bag(tmp_path / "bag", records, kind)
    with pytest.raises(LogError, match=r"message 3 on /scan: the scan has 179 readings.* 180"):
        list(replay(bag).scans())
    source = replay(bag, skip_bad=True)
    scans = list(source.scans())
    assert source.skipped == 1
    assert [s.where for s in scans] == ["message 1", "message 2", "message 4", "message 5"]
    assert [s.index for s in scans] == [0, 1, 2, 3]
    # The scan after the skipped one moved from the previous kept scan's pose.
    expected = between((0.5, 0.0, 0.1), (1.5, 0.0, 0.3))
    np.testing.assert_allclose(scans[2].odometry, expected, atol=1e-12)


def test_a_message_that_cannot_be_deserialized_is_malformed(tmp_path: Path) -> None:
    records = simple_records(3)
    records[2] = Record("/scan", LASER_SCAN, 2 * NS, raw=b"\x00\x01\x00\x00\x07")
    bag = write_bag(tmp_path / "bag", records)
    with pytest.raises(LogError, match="message 2 on /scan: it cannot be deserialized"):
        list(replay(bag).scans())
    source = replay(bag, skip_bad=True)
    assert [s.where for s in source.scans()] == ["message 1", "message 3"]
    assert source.skipped == 1


def test_a_bad_odometry_message_is_malformed(tmp_path: Path) -> None:
    records = simple_records(3)
    records[3] = odometry(2 * NS, (math.nan, 0.0, 0.0))
    bag = write_bag(tmp_path / "bag", records)
    with pytest.raises(LogError, match="message 2 on /odom: the pose is not finite"):
        list(replay(bag).scans())
    source = replay(bag, skip_bad=True)
    scans = list(source.scans())
    assert source.skipped == 1
    # Scan 2 takes the latest good odometry (scan 1's), so it did not move.
    assert scans[1].odometry == (0.0, 0.0, 0.0)


def test_no_returns_range_limits_and_a_reversed_scan(tmp_path: Path) -> None:
    readings = [2.0, math.nan, -1.0, 0.05, 30.0, 35.0, 3.0]
    records = [
        laser(
            NS,
            readings,
            angle_min=0.3,
            angle_increment=-0.1,
            range_min=0.1,
            range_max=30.0,
        ),
        odometry(NS, (0.0, 0.0, 0.0)),
    ]
    bag = write_bag(tmp_path / "bag", records)
    (scan,) = replay(bag).scans()
    view = scan.view
    assert view.max_range == 30.0  # the message's range_max is below the option's 40
    bearings = [-0.3, -0.2, -0.1, 0.0, 0.1, 0.2, 0.3]
    np.testing.assert_allclose(view.bearings, bearings, atol=1e-7)  # float32 angles
    expected = [3.0, math.inf, math.inf, math.inf, math.inf, math.inf, 2.0]
    np.testing.assert_allclose(view.ranges, expected, rtol=1e-6)
    (capped,) = replay(bag, max_range=2.5).scans()
    assert capped.view.max_range == 2.5
    assert np.isinf(capped.view.ranges[0]) and capped.view.ranges[-1] == 2.0


def test_scans_before_the_first_odometry_are_skipped_and_counted(tmp_path: Path) -> None:
    records = [r for r in simple_records(5) if not (r.topic == "/odom" and r.stamp < 3 * NS)]
    source = replay(write_bag(tmp_path / "bag", records))
    scans = list(source.scans())
    assert (source.scans_without_odometry, source.skipped) == (2, 0)
    assert [s.where for s in scans] == ["message 3", "message 4", "message 5"]
    assert scans[0].index == 0 and scans[0].odometry == (0.0, 0.0, 0.0)
    np.testing.assert_allclose(scans[1].odometry, between((1.0, 0, 0.2), (1.5, 0, 0.3)))


def test_odometry_is_the_latest_message_at_or_before_the_scan(tmp_path: Path) -> None:
    records = [
        laser(1 * NS, np.full(4, 1.0)),
        odometry(1 * NS, (0.0, 0.0, 0.0)),
        odometry(2 * NS - 1, (1.0, 0.0, 0.0)),
        laser(2 * NS, np.full(4, 1.0)),
        odometry(2 * NS + 1, (9.0, 0.0, 0.0)),  # after the scan: not used for it
    ]
    scans = list(replay(write_bag(tmp_path / "bag", records)).scans())
    assert scans[1].odometry == pytest.approx((1.0, 0.0, 0.0))


def test_a_pose_stamped_reference_within_a_tenth_of_a_second(tmp_path: Path) -> None:
    records = simple_records(3)
    truth = "/truth"
    records += [
        odometry(NS - NS // 20, (7.0, 8.0, 0.5), truth, POSE_STAMPED),  # 0.05 s before scan 1
        odometry(2 * NS - NS // 2, (1.0, 1.0, 0.0), truth, POSE_STAMPED),  # 0.5 s before scan 2
        odometry(3 * NS + NS // 100, (2.0, 2.0, 0.0), truth, POSE_STAMPED),  # after scan 3
    ]
    scans = list(replay(write_bag(tmp_path / "bag", records), reference_topic=truth).scans())
    assert pose_of(scans[0]) == pytest.approx((7.0, 8.0, 0.5))
    assert scans[1].reference is None
    assert scans[2].reference is None


def test_a_missing_or_unreadable_bag_is_an_error(tmp_path: Path) -> None:
    with pytest.raises(LogError, match=r"bag .*nowhere\.bag does not exist"):
        list(replay(tmp_path / "nowhere.bag").scans())
    with pytest.raises(LogError, match="does not exist"):
        list(replay(tmp_path / "no-such-dir").scans())
    junk = tmp_path / "junk.bag"
    junk.write_bytes(b"this is not a bag\n")
    with pytest.raises(LogError, match=r"junk\.bag cannot be opened"):
        list(replay(junk).scans())
    empty = tmp_path / "empty"
    empty.mkdir()
    with pytest.raises(LogError, match="cannot be opened"):
        list(replay(empty).scans())


def test_a_file_inside_a_ros2_bag_stands_for_the_bag(tmp_path: Path) -> None:
    bag = write_bag(tmp_path / "bag", simple_records(2))
    assert len(list(replay(bag / "metadata.yaml").scans())) == 2


@pytest.mark.parametrize(
    ("options", "message"),
    [
        ({"max_range": 0.0}, "'max_range' must be > 0"),
        ({"max_range": -1.0}, "'max_range' must be >= 0"),
        ({"scan_topic": ""}, "'scan_topic' must name a topic"),
        ({"odom_topic": ""}, "'odom_topic' must name a topic"),
    ],
)
def test_bad_options_are_config_errors(
    tmp_path: Path, options: dict[str, Any], message: str
) -> None:
    with pytest.raises(ConfigError, match=message):
        replay(tmp_path / "x.bag", **options)


def test_viewatlas_replay_of_the_bag_equals_the_replay_of_the_log(
    intel: list[Scan], tmp_path: Path
) -> None:
    import gzip
    import json

    from viewatlas.cli import main

    # The log cut after its SCANS-th scan, and the same scans as a ROS 1 and a ROS 2 bag.
    lines, scans_seen = [], 0
    with gzip.open(_INTEL, "rt") as text:
        for line in text:
            if line.startswith("FLASER"):
                if scans_seen == SCANS:
                    break
                scans_seen += 1
            lines.append(line)
    log = tmp_path / "intel-excerpt.log"
    log.write_text("".join(lines))
    reports = {}
    runs = {
        "log": [str(log)],
        "ros2": [
            str(write_bag(tmp_path / "ros2", intel_records(intel))),
            "--topic",
            "reference=/ground_truth",
        ],
        "ros1": [
            str(write_bag(tmp_path / "ros1.bag", intel_records(intel), "ros1")),
            "--topic",
            "reference=/ground_truth",
        ],
    }
    for name, args in runs.items():
        out = tmp_path / f"out-{name}"
        assert main(["replay", *args, "--out", str(out), "--quiet"]) == 0
        reports[name] = json.loads((out / "report.json").read_text())
    # A bag holds ranges as float32 and odometry as quaternions: the same scans to 1e-6
    # (tested above), not to the last bit, and scan matching turns such differences into a
    # view or a neighbourhood more or less. The flow and its judge are the same; the atlas is
    # the same within a few per cent.
    exact = ("scans", "revisits")
    want = {k: reports["log"][k] for k in exact}
    assert want["scans"] == SCANS and reports["log"]["views"] > 50
    for name in ("ros2", "ros1"):
        assert {k: reports[name][k] for k in exact} == want
        for key in ("views", "neighbourhoods_active"):
            assert reports[name][key] == pytest.approx(reports["log"][key], rel=0.05)
        assert abs(reports[name]["loop_closures"] - reports["log"]["loop_closures"]) <= 2
        assert reports[name]["format"] == "rosbag"
