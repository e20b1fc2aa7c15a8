"""The default sensor range1d: geometry computed by hand, the contract, noise, compass, zbuffer."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest

from viewatlas.core.errors import ConfigError
from viewatlas.core.geometry import wrap_angle
from viewatlas.host import PluginHost
from viewatlas.world.compass import Compass
from viewatlas.world.pose import Pose
from viewatlas.world.protocols import Sensor, SensorContext
from viewatlas.world.scene import WorldScene
from viewatlas.world.world import World
from viewatlas_plugins.range1d import Range1D, Range1DOptions, zbuffer_depth

_SCENES: dict[int, WorldScene] = {}


def scene_of(world: World) -> WorldScene:
    if id(world) not in _SCENES:
        _SCENES[id(world)] = WorldScene(world)
    return _SCENES[id(world)]


def make_sensor(
    world: World, *, seed: int = 0, compass: Compass | None = None, **options: Any
) -> Range1D:
    context = SensorContext(world, scene_of(world), np.random.default_rng(seed), compass, seed)
    return Range1D(Range1DOptions(**options), context)


def free_poses(world: World, n: int, seed: int = 3) -> np.ndarray:
    """``n`` random poses at least the robot's radius away from every wall and obstacle."""
    rng = np.random.default_rng(seed)
    scene = scene_of(world)
    out: list[np.ndarray] = []
    while sum(len(o) for o in out) < n:
        xy = rng.uniform(0.0, world.size, size=(4 * n, 2))
        ok = scene.clearance(xy) > world.robot.radius
        inside = np.array([_outside_obstacles(world, p) for p in xy[ok]], dtype=bool)
        xy = xy[ok][inside]
        out.append(np.column_stack([xy, rng.uniform(-math.pi, math.pi, len(xy))]))
    return np.vstack(out)[:n]


def _outside_obstacles(world: World, point: np.ndarray) -> bool:
    import cv2

    return all(
        cv2.pointPolygonTest(poly.astype(np.float32), (float(point[0]), float(point[1])), False) < 0
        for poly in world.obstacles
    )


# -- geometry by hand ----------------------------------------------------------------------


@pytest.mark.parametrize(
    ("pose", "distance"),
    [
        (Pose(3.0, 5.0, 0.0), 7.0),
        (Pose(5.0, 2.0, math.pi / 2), 8.0),
        (Pose(6.5, 4.0, math.pi), 6.5),
        (Pose(4.0, 7.25, -math.pi / 2), 7.25),
    ],
)
def test_central_beam_reads_the_distance_to_the_wall_ahead(
    box_world: World, pose: Pose, distance: float
) -> None:
    view = make_sensor(box_world).sense(pose)
    assert view.bearings[90] == 0.0
    assert view.ranges[90] == pytest.approx(distance, abs=1e-4)


def test_beam_at_bearing_b_reads_perpendicular_distance_over_cos_b(box_world: World) -> None:
    d = 8.0
    view = make_sensor(box_world).sense(Pose(2.0, 5.0, 0.0))
    on_far_wall = np.abs(np.tan(view.bearings)) * d < 5.0 - 1e-3
    assert on_far_wall.sum() > 50
    expected = d / np.cos(view.bearings[on_far_wall])
    np.testing.assert_allclose(view.ranges[on_far_wall], expected, rtol=2e-6, atol=1e-4)
    # The beams at +-90 degrees run along y to the side walls at 5.
    assert view.ranges[0] == pytest.approx(5.0, abs=1e-4)
    assert view.ranges[-1] == pytest.approx(5.0, abs=1e-4)


def test_bearings_count_counter_clockwise_from_the_heading(box_world: World) -> None:
    # Facing +x near the bottom wall: the right side (negative bearings) sees the wall at 1.
    view = make_sensor(box_world, beams=5, fov_deg=180.0).sense(Pose(5.0, 1.0, 0.0))
    assert view.ranges[0] == pytest.approx(1.0, abs=1e-4)
    assert view.ranges[-1] == pytest.approx(9.0, abs=1e-4)


# -- the contract --------------------------------------------------------------------------


def test_registered_through_the_entry_point_and_built_by_the_host(box_world: World) -> None:
    host = PluginHost()
    impl = host.implementation("sensor", "range1d")
    assert {"pose", "batch", "deterministic"} <= impl.capabilities
    context = SensorContext(box_world, scene_of(box_world), np.random.default_rng(0), None, 0)
    sensor = host.build("sensor", "range1d", {"beams": 90, "fov_deg": 120.0}, context)
    assert isinstance(sensor, Sensor)
    assert sensor.info.beams == 90
    assert sensor.info.fov == pytest.approx(math.radians(120.0))
    assert sensor.sense(box_world.robot.start).ranges.shape == (90,)


def test_defaults_shape_dtype_and_info(paper_world: World) -> None:
    sensor = make_sensor(paper_world)
    info = sensor.info
    assert (info.beams, info.no_return, info.compass) == (181, "inf", False)
    assert info.fov == pytest.approx(math.pi)
    assert info.max_range == pytest.approx(paper_world.size * math.sqrt(2.0))
    view = sensor.sense(paper_world.robot.start)
    assert view.ranges.shape == view.bearings.shape == (181,)
    assert view.ranges.dtype == view.bearings.dtype == np.float64
    assert view.bearings[0] == pytest.approx(-math.pi / 2)
    assert view.bearings[-1] == pytest.approx(math.pi / 2)
    assert np.all(np.diff(view.bearings) > 0)
    assert view.max_range == info.max_range
    assert view.compass is None


def test_full_circle_leaves_out_the_duplicate_end(box_world: World) -> None:
    view = make_sensor(box_world, beams=360, fov_deg=360.0).sense(Pose(5.0, 5.0, 0.0))
    assert view.bearings[0] == pytest.approx(-math.pi)
    assert view.bearings[-1] == pytest.approx(math.pi - 2 * math.pi / 360)
    np.testing.assert_allclose(np.diff(view.bearings), 2 * math.pi / 360)
    # Behind the robot (bearing -180) is the wall at x = 0, 5 away.
    assert view.ranges[0] == pytest.approx(5.0, abs=1e-4)


def test_no_nan_and_no_returns_in_a_closed_world(paper_world: World) -> None:
    batch = make_sensor(paper_world).sense_batch(free_poses(paper_world, 300))
    assert not np.isnan(batch.ranges).any()
    assert np.isfinite(batch.ranges).all()
    assert (batch.ranges > 0).all()


def test_beyond_max_range_is_a_no_return_reported_as_inf(box_world: World) -> None:
    pose = Pose(1.5, 5.0, math.pi)
    full = make_sensor(box_world).sense(pose)
    short = make_sensor(box_world, max_range=3.0).sense(pose)
    near = full.ranges < 3.0
    assert 0 < near.sum() < near.size
    np.testing.assert_array_equal(short.ranges[near], full.ranges[near])
    assert np.isposinf(short.ranges[~near]).all()
    assert not short.returns[~near].any() and short.returns[near].all()
    assert make_sensor(box_world, max_range=3.0).info.max_range == 3.0


def test_views_do_not_share_memory_with_the_next_scan(box_world: World) -> None:
    sensor = make_sensor(box_world)
    first = sensor.sense(Pose(2.0, 5.0, 0.0))
    kept = first.ranges.copy()
    sensor.sense(Pose(8.0, 3.0, 2.0))
    sensor.sense_batch(np.array([[8.0, 3.0, 2.0], [1.0, 1.0, 0.5]]))
    np.testing.assert_array_equal(first.ranges, kept)
    assert not first.ranges.flags.writeable


def test_batch_equals_single_scans_and_leaves_the_poses_alone(paper_world: World) -> None:
    sensor = make_sensor(paper_world)
    poses = free_poses(paper_world, 40)
    before = poses.copy()
    batch = sensor.sense_batch(poses)
    np.testing.assert_array_equal(poses, before)
    assert batch.ranges.shape == (40, 181) and batch.ranges.dtype == np.float64
    for i, (x, y, h) in enumerate(poses):
        single = sensor.sense(Pose(x, y, h))
        np.testing.assert_allclose(batch[i].ranges, single.ranges, rtol=1e-5, atol=1e-4)
    # A smaller batch after a larger one reuses nothing stale.
    again = sensor.sense_batch(poses[5:8])
    np.testing.assert_allclose(again.ranges, batch.ranges[5:8], rtol=1e-5, atol=1e-4)
    assert len(sensor.sense_batch(np.empty((0, 3)))) == 0


def test_batch_rejects_a_wrong_shape(box_world: World) -> None:
    with pytest.raises(ValueError, match=r"\(n, 3\)"):
        make_sensor(box_world).sense_batch(np.zeros((4, 2)))


# -- noise -----------------------------------------------------------------------------------


def test_noise_is_seeded(paper_world: World) -> None:
    poses = free_poses(paper_world, 5)

    def views(seed: int) -> list[np.ndarray]:
        sensor = make_sensor(paper_world, seed=seed, noise_std=0.2, noise_rel=0.01)
        singles = [sensor.sense(Pose(*p)).ranges for p in poses]
        return [*singles, sensor.sense_batch(poses).ranges]

    same_a, same_b, other = views(7), views(7), views(8)
    for a, b in zip(same_a, same_b, strict=True):
        np.testing.assert_array_equal(a, b)
    assert all(not np.array_equal(a, c) for a, c in zip(same_a, other, strict=True))


def test_noise_spread_matches_sigma(box_world: World) -> None:
    pose = np.array([[3.0, 5.0, 0.0]])
    clean = make_sensor(box_world).sense_batch(pose).ranges[0]
    poses = np.repeat(pose, 400, axis=0)
    noisy = make_sensor(box_world, noise_std=0.05).sense_batch(poses).ranges
    error = noisy - clean
    assert abs(error.mean()) < 0.005
    assert error.std() == pytest.approx(0.05, rel=0.05)
    relative = make_sensor(box_world, noise_rel=0.02).sense_batch(poses).ranges
    assert ((relative - clean) / clean).std() == pytest.approx(0.02, rel=0.05)


def test_noise_keeps_no_returns_inf_and_ranges_non_negative(box_world: World) -> None:
    sensor = make_sensor(box_world, max_range=3.0, noise_std=1.0)
    batch = sensor.sense_batch(np.repeat([[0.5, 5.0, math.pi]], 50, axis=0))
    assert (batch.ranges >= 0).all()
    assert (batch.ranges == 0).any()  # a sigma of 1 at range 0.5 needs the clip
    clean = make_sensor(box_world, max_range=3.0).sense(Pose(0.5, 5.0, math.pi))
    assert np.isposinf(batch.ranges[:, np.isinf(clean.ranges)]).all()
    finite = batch.ranges[np.isfinite(batch.ranges)]
    assert finite.size > 0 and (finite < 3.0).all()
    assert not np.isnan(batch.ranges).any()


# -- compass ---------------------------------------------------------------------------------


def test_compass_reading_comes_with_each_view(box_world: World) -> None:
    compass = Compass(0.0, np.random.default_rng(0))
    sensor = make_sensor(box_world, compass=compass)
    assert sensor.info.compass is True
    view = sensor.sense(Pose(5.0, 5.0, 3.5))
    assert view.compass == pytest.approx(wrap_angle(3.5))
    headings = np.array([0.1, -2.0, 4.0])
    poses = np.column_stack([np.full(3, 5.0), np.full(3, 5.0), headings])
    batch = sensor.sense_batch(poses)
    assert batch.compass is not None
    np.testing.assert_allclose(batch.compass, [wrap_angle(h) for h in headings])
    assert batch[2].compass == pytest.approx(wrap_angle(4.0))


def test_noisy_compass_is_seeded_by_its_generator(box_world: World) -> None:
    def reading(seed: int) -> float | None:
        sensor = make_sensor(box_world, compass=Compass(2.0, np.random.default_rng(seed)))
        return sensor.sense(Pose(5.0, 5.0, 1.0)).compass

    assert reading(1) == reading(1) != reading(2)
    assert reading(1) == pytest.approx(1.0, abs=math.radians(10.0))


# -- zbuffer ---------------------------------------------------------------------------------


def test_zbuffer_is_monotone_and_compresses_far_ranges(paper_world: World) -> None:
    poses = free_poses(paper_world, 20)
    linear = make_sensor(paper_world).sense_batch(poses).ranges.ravel()
    zsensor = make_sensor(paper_world, depth="zbuffer")
    z = zsensor.sense_batch(poses).ranges.ravel()
    order = np.argsort(linear, kind="stable")
    assert np.all(np.diff(z[order]) >= -1e-9)
    assert (z <= zsensor.info.max_range + 1e-9).all() and (z >= 0).all()
    near, far = 0.01 * paper_world.size, zsensor.info.max_range
    expected = far * (1 / near - 1 / linear) / (1 / near - 1 / far)
    np.testing.assert_allclose(z, expected, rtol=1e-9)
    # Far ranges are compressed: the top half of the distances shares a few % of the depth.
    assert zbuffer_depth(np.array([far / 2]), near, far)[0] > 0.95 * far


def test_zbuffer_keeps_no_returns_and_clips_inside_near(box_world: World) -> None:
    sensor = make_sensor(box_world, depth="zbuffer", max_range=4.0, near=1.0)
    view = sensor.sense(Pose(0.5, 5.0, math.pi))
    assert view.ranges[90] == 0.0  # the wall 0.5 away is inside the near plane
    assert np.isposinf(view.ranges).any()


# -- invalid options ------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("options", "message"),
    [
        ({"beams": 1}, "option 'beams' must be an integer >= 2, not 1"),
        ({"fov_deg": 0.0}, r"option 'fov_deg' must be in \(0, 360\] degrees, not 0.0"),
        ({"fov_deg": 361.0}, r"option 'fov_deg' must be in \(0, 360\]"),
        ({"max_range": -1.0}, "option 'max_range' must be a finite number >= 0"),
        ({"noise_std": -0.1}, "option 'noise_std' must be a finite number >= 0"),
        ({"noise_rel": float("nan")}, "option 'noise_rel' must be a finite number >= 0"),
        ({"depth": "log"}, "option 'depth' must be 'linear' or 'zbuffer', not 'log'"),
        ({"near": -1.0}, "option 'near' must be a finite number >= 0"),
        (
            {"depth": "zbuffer", "near": 5.0, "max_range": 4.0},
            r"option 'near' \(5\) must be smaller than the max range \(4\)",
        ),
    ],
)
def test_invalid_options_are_rejected_with_one_sentence(
    box_world: World, options: dict[str, Any], message: str
) -> None:
    with pytest.raises(ConfigError, match=f"^sensor 'range1d': {message}") as info:
        make_sensor(box_world, **options)
    assert str(info.value).endswith(".") and "\n" not in str(info.value)


def test_invalid_option_from_the_config_table_is_a_config_error(box_world: World) -> None:
    context = SensorContext(box_world, scene_of(box_world), np.random.default_rng(0), None, 0)
    with pytest.raises(ConfigError, match="option 'beams' must be an integer >= 2, not 0"):
        PluginHost().build("sensor", "range1d", {"beams": 0}, context)
