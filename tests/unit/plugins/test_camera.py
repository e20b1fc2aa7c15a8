"""The rendered colour camera and the ``camera-cv`` sensor that recovers ranges from it."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import pytest

from viewatlas.cli import main
from viewatlas.core.errors import ConfigError
from viewatlas.testing import check_plugin
from viewatlas.world.camera import RenderSettings, focal_length, render
from viewatlas.world.colours import obstacle_colours
from viewatlas.world.pose import Pose
from viewatlas.world.protocols import SensorContext
from viewatlas.world.scene import WorldScene
from viewatlas.world.world import Robot, World
from viewatlas_plugins.camera_cv import CameraCV, CameraCVOptions

SMALL: dict[str, Any] = {"width": 160, "height": 120}


@pytest.fixture(scope="module")
def pillar_world() -> World:
    """A 10 x 10 box (no 3D settings: wall height 1) with one square pillar at x = 6..7."""
    pillar = np.array([[6.0, 4.5], [7.0, 4.5], [7.0, 5.5], [6.0, 5.5]])
    return World("pillar", 10.0, Robot(Pose(2.0, 5.0, 0.0), 0.3), (pillar,))


@pytest.fixture(scope="module")
def paper_scene(paper_world: World) -> WorldScene:
    return WorldScene(paper_world)


def make(world: World, scene: WorldScene | None = None, seed: int = 0, **options: Any) -> CameraCV:
    context = SensorContext(
        world, scene or WorldScene(world), np.random.default_rng(seed), None, seed
    )
    # The geometry tests use a plain 90-degree camera with square pixels, one beam per column,
    # unless they ask.
    options = {"hfov_deg": 90.0, "vfov_deg": 0.0, "beams": 0, **options}
    return CameraCV(CameraCVOptions(**options), context)


def true_ranges(scene: WorldScene, pose: Pose, bearings: np.ndarray) -> np.ndarray:
    angles = pose.heading + bearings
    origins = np.repeat([[pose.x, pose.y]], angles.shape[0], axis=0)
    return scene.cast(origins, np.column_stack([np.cos(angles), np.sin(angles)]))


def free_poses(world: World, scene: WorldScene, n: int, seed: int) -> list[Pose]:
    """Random poses at least 3 units from every wall and outside every obstacle."""
    rng = np.random.default_rng(seed)
    contours = [p.astype(np.float32) for p in world.obstacles]
    poses: list[Pose] = []
    while len(poses) < n:
        x, y = rng.uniform(0.0, world.size, 2)
        inside = any(cv2.pointPolygonTest(c, (float(x), float(y)), False) >= 0 for c in contours)
        if not inside and scene.clearance(np.array([[x, y]]))[0] > 3.0:
            poses.append(Pose(float(x), float(y), float(rng.uniform(-math.pi, math.pi))))
    return poses


def relative_errors(sensor: CameraCV, scene: WorldScene, poses: list[Pose]) -> np.ndarray:
    errors = []
    for pose in poses:
        view = sensor.sense(pose)
        true = true_ranges(scene, pose, view.bearings)
        both = np.isfinite(true) & np.isfinite(view.ranges)
        assert both.mean() > 0.5, f"most beams at {pose} should have a range"
        errors.append(np.abs(view.ranges[both] - true[both]) / true[both])
    return np.concatenate(errors)


def test_the_image_shows_sky_above_floor_below_and_the_pillar_in_its_colour(
    pillar_world: World,
) -> None:
    scene = WorldScene(pillar_world)
    settings = RenderSettings(**SMALL, camera_height=0.4)
    image = render(scene, Pose(2.0, 5.0, 0.0), settings)
    assert image.shape == (120, 160, 3) and image.dtype == np.uint8
    assert tuple(image[0, 80]) == settings.sky_colour
    assert tuple(image[-1, 80]) == settings.floor_colour
    # The pillar (4 units ahead, 1 wide) fills the centre; its colour is the supervisor's
    # colour for it, shaded (a scale between the ambient 0.6 and 1).
    pillar = np.array(obstacle_colours(1)[0][:3]) * 255.0
    centre = image[60, 80].astype(float)
    scale = centre @ pillar / (pillar @ pillar)
    assert 0.55 < scale <= 1.01
    assert np.abs(centre - scale * pillar).max() < 3.0
    # Beside the pillar the far wall is grey, in the outer walls' colour.
    side = image[60, 30]
    assert side[0] == side[1] == side[2]
    assert 0.55 * settings.wall_colour[0] <= side[0] <= settings.wall_colour[0]


def test_pixel_noise_is_seeded_and_shows(pillar_world: World) -> None:
    scene = WorldScene(pillar_world)
    settings = RenderSettings(**SMALL, camera_height=0.4, pixel_noise=8.0)
    pose = Pose(2.0, 5.0, 0.0)
    a = render(scene, pose, settings, np.random.default_rng(3))
    b = render(scene, pose, settings, np.random.default_rng(3))
    clean = render(scene, pose, RenderSettings(**SMALL, camera_height=0.4))
    assert np.array_equal(a, b)
    spread = float((a.astype(float) - clean.astype(float))[40:80].std())
    assert 6.0 < spread < 10.0


def test_a_world_without_3d_settings_gets_the_documented_camera_height(
    pillar_world: World,
) -> None:
    sensor = make(pillar_world, **SMALL)
    assert pillar_world.wall_height == pytest.approx(1.0)  # 0.1 * size
    assert sensor.camera_height == pytest.approx(0.4)  # 0.4 * wall height
    # The range to the pillar's face, 4 units ahead, read from the image.
    view = sensor.sense(Pose(2.0, 5.0, 0.0))
    centre = view.ranges[np.argmin(np.abs(view.bearings))]
    assert centre == pytest.approx(4.0, rel=0.01)


def test_ranges_match_the_true_ones_within_the_targets(
    paper_world: World, paper_scene: WorldScene
) -> None:
    sensor = make(paper_world, paper_scene)
    errors = relative_errors(sensor, paper_scene, free_poses(paper_world, paper_scene, 8, 5))
    assert np.median(errors) <= 0.01
    assert np.percentile(errors, 95) <= 0.05


def test_the_default_wide_camera_with_its_own_vertical_focal_length_is_accurate(
    paper_world: World, paper_scene: WorldScene
) -> None:
    context = SensorContext(paper_world, paper_scene, np.random.default_rng(0), None, 0)
    wide = CameraCV(CameraCVOptions(), context)  # 160 x 120 degrees, 181 beams
    assert wide.fy > 2.0 * wide.f  # non-square pixels: far walls stay tall
    poses = free_poses(paper_world, paper_scene, 8, 5)
    errors = relative_errors(wide, paper_scene, poses)
    assert np.median(errors) <= 0.01
    assert np.percentile(errors, 95) <= 0.05
    square = CameraCV(CameraCVOptions(vfov_deg=0.0), context)
    assert np.percentile(relative_errors(square, paper_scene, poses), 95) > np.percentile(
        errors, 95
    )


def test_binned_beams_are_counter_clockwise_and_still_accurate(
    paper_world: World, paper_scene: WorldScene
) -> None:
    sensor = make(paper_world, paper_scene, beams=40)
    bearings = sensor.bearings
    assert bearings.shape == (40,)
    assert np.all(np.diff(bearings) > 0)
    assert -math.pi / 4 < bearings[0] < -math.radians(40) and bearings[-1] == -bearings[0]
    errors = relative_errors(sensor, paper_scene, free_poses(paper_world, paper_scene, 4, 6))
    assert np.median(errors) <= 0.01


def test_a_wall_that_leaves_the_image_is_a_no_return(
    paper_world: World, paper_scene: WorldScene
) -> None:
    sensor = make(paper_world, paper_scene, **SMALL)
    assert sensor.info.no_return == "inf"
    # 2 units from the bottom wall, facing it: the wall fills the image top to bottom.
    near = sensor.sense(Pose(50.0, 2.0, -math.pi / 2))
    assert np.isinf(near.ranges).all()
    image = sensor.last_image
    assert image is not None and image.shape == (120, 160, 3)
    # 7 units away the top edge is cut (it needs 8) but the bottom edge alone gives the range.
    far = sensor.sense(Pose(50.0, 7.0, -math.pi / 2))
    centre = far.ranges[np.argmin(np.abs(far.bearings))]
    assert centre == pytest.approx(7.0, rel=0.02)


def test_the_focal_length_and_bearings_follow_the_pinhole_geometry(pillar_world: World) -> None:
    sensor = make(pillar_world, **SMALL)
    f = focal_length(160, 90.0)
    assert sensor.f == pytest.approx(f) == pytest.approx(80.0)
    assert sensor.bearings[-1] == pytest.approx(math.atan(79.5 / 80.0))
    assert sensor.info.fov == pytest.approx(math.pi / 2)


def test_the_conformance_kit_passes() -> None:
    report = check_plugin("camera-cv")
    assert report.passed and not report.failed, [r.message for r in report.failed]


@pytest.mark.parametrize(
    ("options", "words"),
    [
        ({"width": 0}, "'width' must be an integer >= 2"),
        ({"height": -5}, "'height' must be an integer >= 2"),
        ({"hfov_deg": 180.0}, "'hfov_deg' must be in (0, 180) degrees"),
        ({"hfov_deg": 0.0}, "'hfov_deg' must be in (0, 180) degrees"),
        ({"camera_height": 1.0}, "sees no wall top edge"),
        ({"camera_height": 2.5}, "must be below the wall height (1)"),
        ({"supersample": 0}, "'supersample' must be an integer >= 1"),
        ({"beams": 1}, "'beams' must be 0 or an integer in [2, width = 320]"),
        ({"pixel_noise": -1.0}, "'pixel_noise' must be a finite number >= 0"),
        ({"sky_colour": [1, 2]}, "'sky_colour' must be a list of three integers"),
        ({"max_range": -1.0}, "'max_range' must be a finite number >= 0"),
    ],
)
def test_bad_options_are_rejected_with_one_sentence(
    pillar_world: World, options: dict[str, Any], words: str
) -> None:
    with pytest.raises(ConfigError) as caught:
        make(pillar_world, **options)
    message = str(caught.value)
    assert message.startswith("sensor 'camera-cv': option ") and words in message
    assert message.count(". ") == 0 and message.endswith(".")


def test_an_impossible_camera_exits_with_status_2(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    argv = ["render", "--out", str(tmp_path), "--quiet", "--set", "sensor.use=camera-cv"]
    assert main([*argv, "--set", "sensor.camera_height=12"]) == 2
    assert "sees no wall top edge" in capsys.readouterr().err


def test_render_writes_the_camera_image_beside_the_others(tmp_path: Path) -> None:
    out = tmp_path / "cam"
    argv = ["render", "--out", str(out), "--quiet", "--set", "sensor.use=camera-cv"]
    small = ["--set", "sensor.width=160", "--set", "sensor.height=120", "--set", "sensor.beams=0"]
    assert main([*argv, *small]) == 0
    for name in ("camera.png", "supervisor.png", "range.png"):
        assert (out / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n", name
    camera = cv2.imread(str(out / "camera.png"), cv2.IMREAD_COLOR)
    assert camera is not None
    assert camera.shape == (120, 160, 3)
    assert tuple(camera[0, 80]) == (255, 255, 255)  # sky on top (BGR = RGB for white)
    assert tuple(camera[-1, 80]) == (40, 40, 40)  # the floor below
    plain = tmp_path / "plain"
    assert main(["render", "--out", str(plain), "--quiet"]) == 0
    assert (plain / "range.png").exists() and not (plain / "camera.png").exists()


def test_pixel_noise_leaves_the_ranges_within_the_targets(
    paper_world: World, paper_scene: WorldScene
) -> None:
    sensor = make(paper_world, paper_scene, seed=4, pixel_noise=5.0)
    errors = relative_errors(sensor, paper_scene, free_poses(paper_world, paper_scene, 4, 7))
    assert np.median(errors) <= 0.01
    assert np.percentile(errors, 95) <= 0.05
