"""Worlds: the shipped worlds load and can be driven, PNG worlds are traced where their black
pixels are, broken world files are rejected with a sentence naming the file and the field, and
random worlds are valid, reproducible and survive a trip through TOML."""

from __future__ import annotations

import doctest
import math
import re
import tomllib
from pathlib import Path

import cv2
import numpy as np
import pytest

import viewatlas.world.world as world_module
import viewatlas.world.worldgen as worldgen_module
from paths import BAD_WORLDS, ROOT
from viewatlas.core.contracts import CommandLimits
from viewatlas.core.errors import WorldError
from viewatlas.world.drivers import LoopDriver
from viewatlas.world.pose import Pose
from viewatlas.world.simulator import Simulator
from viewatlas.world.world import (
    Robot,
    Route,
    World,
    describe_world,
    embedded_world_names,
    load_world,
    obstacles_from_image,
    route_clearance,
    validate_world,
)
from viewatlas.world.worldgen import random_world, world_to_toml, write_world

BAD = BAD_WORLDS
SHIPPED = ["blobs", "maze", "office", "paper"]


def turns_deg(route: Route) -> np.ndarray:
    """The turn at each leading point of a closed route, in degrees."""
    p = np.array(route.points)
    legs = np.roll(p, -1, axis=0) - p
    heading = np.arctan2(legs[:, 1], legs[:, 0])
    return np.degrees(np.abs((heading - np.roll(heading, 1) + math.pi) % (2 * math.pi) - math.pi))


def inside_any(world: World, x: float, y: float) -> bool:
    return any(
        cv2.pointPolygonTest(p.astype(np.float32).reshape(-1, 1, 2), (x, y), False) > 0
        for p in world.obstacles
    )


# ------------------------------------------------------------------------------ shipped worlds


def test_the_four_worlds_are_embedded() -> None:
    assert set(SHIPPED) <= set(embedded_world_names())


@pytest.mark.parametrize("name", SHIPPED)
def test_shipped_world_loads_and_validates(name: str) -> None:
    world = load_world(name)
    assert world.name == name
    assert world.source is not None and world.source.name == f"{name}.toml"
    assert world.obstacles, "a shipped world has obstacles"
    loop = world.route("loop")
    assert loop.closed
    validate_world(world, name)
    # Drivable: every leg keeps at least 3 robot radii from every wall and obstacle.
    assert route_clearance(world, loop).min() >= 3.0 * world.robot.radius
    # Every shipped file explains itself in a header comment.
    assert world.source.read_text().startswith("# ")


@pytest.mark.parametrize("name", SHIPPED)
def test_one_lap_of_the_loop_is_driven_without_touching_anything(name: str) -> None:
    world = load_world(name)
    limits = CommandLimits.for_world(world.size, 4.0, 0.03)
    simulator = Simulator(world, limits)
    driver = LoopDriver(world.route("loop"), limits, laps=1, simulator=simulator)
    shortened = 0
    while (command := driver.next_command(simulator.pose)) is not None:
        shortened += simulator.apply(command).shortened
        assert simulator.steps < 400, "the lap does not end"
    assert driver.laps_done == 1
    assert shortened == 0
    if name == "paper":
        assert 100 <= simulator.steps <= 125  # the paper's lap, with turns below 4 degrees


def test_paper_world_is_like_fig_1a() -> None:
    world = load_world("paper")
    assert world.size == 100.0
    assert 6 <= len(world.obstacles) <= 8
    assert len({len(p) for p in world.obstacles}) >= 3, "obstacles of different shapes"
    loop = world.route("loop")
    assert 5 <= len(loop.points) <= 8
    assert turns_deg(loop).max() <= 90.0
    start = world.robot.start
    assert 40.0 <= start.x <= 60.0 and start.y <= 20.0, "starts near the bottom middle"
    first_leg = np.subtract(loop.points[1], loop.points[0])
    assert math.degrees(abs(start.heading - math.atan2(first_leg[1], first_leg[0]))) < 1.0


# ------------------------------------------------------------------------------ PNG worlds


def test_blobs_black_pixels_are_inside_obstacles_and_white_ones_are_not() -> None:
    world = load_world("blobs")
    grey = cv2.imread(str(ROOT / "worlds" / "blobs.png"), cv2.IMREAD_GRAYSCALE)
    scale = world.size / grey.shape[1]
    for x, y in [(33.0, 34.0), (50.0, 56.0), (67.0, 68.0), (98.0, 52.0)]:  # blob centres
        row, col = round((world.size - y) / scale - 0.5), round(x / scale - 0.5)
        assert grey[row, col] == 0
        assert inside_any(world, x, y), (x, y)
    for x, y in [(50.0, 12.0), (90.0, 90.0), (15.0, 50.0)]:
        row, col = round((world.size - y) / scale - 0.5), round(x / scale - 0.5)
        assert grey[row, col] == 255
        assert not inside_any(world, x, y), (x, y)
    # The black frame is the workspace wall: dropped, not an obstacle round everything.
    assert all(np.ptp(p, axis=0).max() < 0.5 * world.size for p in world.obstacles)
    # The half disc against the east wall reaches the wall.
    assert max(p[:, 0].max() for p in world.obstacles) == world.size


def write_png_world(folder: Path, grey: np.ndarray, sidecar: str, stem: str = "w") -> Path:
    cv2.imwrite(str(folder / f"{stem}.png"), grey)
    path = folder / f"{stem}.toml"
    path.write_text(sidecar)
    return path


SIDECAR = """image = "w.png"
size = 50.0
[robot]
start = [10.0, 10.0, 0.0]
radius = 1.0
"""


def test_png_rows_are_flipped_so_that_world_y_points_up(tmp_path: Path) -> None:
    grey = np.full((100, 100), 255, np.uint8)
    grey[10:30, 60:80] = 0  # near the top right of the image
    world = load_world(write_png_world(tmp_path, grey, SIDECAR))
    (polygon,) = world.obstacles
    assert polygon.min(axis=0).tolist() == [30.25, 35.25]
    assert polygon.max(axis=0).tolist() == [39.75, 44.75]
    assert world.name == "w"
    # The same world through the image's path, with the sidecar found beside it.
    assert load_world(tmp_path / "w.png").same_as(world)


def test_png_frame_is_dropped_but_a_blob_against_the_border_is_kept(tmp_path: Path) -> None:
    grey = np.full((100, 100), 255, np.uint8)
    cv2.rectangle(grey, (0, 0), (99, 99), 0, thickness=6)
    grey[40:60, 90:100] = 0  # against the east side, joined to the frame
    world = load_world(write_png_world(tmp_path, grey, SIDECAR))
    (polygon,) = world.obstacles
    assert polygon[:, 0].max() == 50.0  # snapped onto the east wall
    assert polygon[:, 0].min() == pytest.approx(45.25)


def test_png_larger_simplify_gives_fewer_vertices(tmp_path: Path) -> None:
    grey = np.full((200, 200), 255, np.uint8)
    cv2.circle(grey, (100, 100), 60, 0, -1)
    fine = obstacles_from_image(grey, 100.0, simplify=0.1)[0]
    coarse = obstacles_from_image(grey, 100.0, simplify=2.0)[0]
    assert len(coarse) < len(fine)
    # Both trace the disc of radius 30 units round the centre.
    for polygon in (fine, coarse):
        r = np.hypot(*(polygon - 50.25).T)
        assert np.all(np.abs(r - 30.0) < 2.5)


def test_png_must_be_square(tmp_path: Path) -> None:
    path = write_png_world(tmp_path, np.full((30, 40), 255, np.uint8), SIDECAR)
    with pytest.raises(WorldError, match=r"w\.png' is 40 x 30 pixels; a PNG world must be square"):
        load_world(path)


def test_png_frame_with_a_gap_is_reported(tmp_path: Path) -> None:
    grey = np.full((100, 100), 255, np.uint8)
    cv2.rectangle(grey, (0, 0), (99, 99), 0, thickness=4)
    grey[0, 50] = grey[99, 50] = grey[50, 0] = grey[50, 99] = 255  # no side is all black
    grey[40:50, 40:50] = 0
    with pytest.raises(WorldError, match="outer frame that is not made of full rows and columns"):
        load_world(write_png_world(tmp_path, grey, SIDECAR))


def test_png_sidecar_without_size(tmp_path: Path) -> None:
    grey = np.full((20, 20), 255, np.uint8)
    path = write_png_world(tmp_path, grey, SIDECAR.replace("size = 50.0\n", ""))
    with pytest.raises(WorldError, match=r"w\.toml: size is missing; a PNG world's sidecar needs"):
        load_world(path)


def test_png_without_sidecar_and_unreadable_png(tmp_path: Path) -> None:
    cv2.imwrite(str(tmp_path / "lonely.png"), np.full((10, 10), 255, np.uint8))
    with pytest.raises(WorldError, match=r"lonely\.png: a PNG world needs a sidecar lonely\.toml"):
        load_world(tmp_path / "lonely.png")
    (tmp_path / "w.png").write_bytes(b"not a png")
    (tmp_path / "w.toml").write_text(SIDECAR)
    with pytest.raises(WorldError, match=r"image 'w\.png' is not a readable image"):
        load_world(tmp_path / "w.toml")


# ------------------------------------------------------------------------------ broken worlds

EXPECTED = {
    "not_toml": r"not valid TOML: .*line 3",
    "missing_name": r"name is missing",
    "missing_size": r"size is missing",
    "missing_robot": r"robot is missing",
    "missing_start": r"robot\.start is missing",
    "missing_radius": r"robot\.radius is missing",
    "size_string": r"size must be a number, not a string",
    "size_zero": r"size is 0; it must be greater than 0",
    "wall_height_negative": r"wall_height is -1; it must be greater than 0",
    "start_two_numbers": r"robot\.start must be an array \[x, y, heading_deg\], not 2 items",
    "radius_boolean": r"robot\.radius must be a number, not a boolean",
    "obstacles_table": r"obstacles must be an array of tables \(write each as \[\[obstacles\]\]\)",
    "polygon_two_vertices": (
        r"obstacles\[2\]\.polygon has 2 vertices; a polygon needs at least 3\.$"
    ),
    "polygon_not_points": r"obstacles\[0\]\.polygon\[3\]\[0\] must be a number, not a string",
    "polygon_self_intersecting": r"obstacles\[0\]\.polygon is self-intersecting: its edges 0 and 2",
    "obstacle_outside": r"obstacles\[1\]\.polygon vertex 2 \(105, 50\) is outside the workspace",
    "start_in_obstacle": r"robot\.start \(25, 35\) is inside obstacles\[0\]",
    "start_near_obstacle": r"robot\.start \(36, 40\) is 1 from obstacles\[0\], closer than robot",
    "start_near_wall": r"robot\.start \(50, 1\) is 1 from a wall, closer than robot\.radius 1\.5",
    "start_outside": r"robot\.start \(50, -5\) is outside the workspace",
    "route_point_in_obstacle": r"routes\[0\]\.points\[4\] \(30, 40\) is inside obstacles\[0\]",
    "route_point_near_wall": r"routes\[0\]\.points\[2\] \(99\.5, 80\) is 0\.5 from a wall",
    "route_segment_hits_obstacle": (
        r"routes\[0\] \('loop'\) segment 4, from points\[4\] to points\[0\], crosses obstacles\[0\]"
    ),
    "route_too_short": r"routes\[0\]\.points of route 'loop' has 2 points; a closed route needs",
    "route_repeated_point": r"routes\[0\]\.points\[2\] of route 'loop' repeats points\[1\]",
    "route_closed_string": r"routes\[0\]\.closed must be true or false, not a string",
    "unknown_key": r"unknown key 'obstacle' in a world file; did you mean 'obstacles'\?",
    "unknown_robot_key": r"unknown key 'robot\.speed' in the robot table",
    "duplicate_route": r"routes\[1\]\.name 'loop' repeats routes\[0\]\.name",
    "missing_image": r"image 'nowhere\.png' does not exist",
    "sidecar_obstacles": r"obstacles is not allowed in a PNG world's sidecar",
}


def test_every_bad_world_has_an_expected_message() -> None:
    assert {p.stem for p in BAD.glob("*.toml")} == set(EXPECTED)


@pytest.mark.parametrize("stem", sorted(EXPECTED))
def test_bad_world_is_rejected_with_one_sentence_naming_file_and_field(stem: str) -> None:
    path = BAD / f"{stem}.toml"
    with pytest.raises(WorldError) as caught:
        load_world(path)
    message = str(caught.value)
    assert message.startswith(f"{path}: ")
    assert re.search(EXPECTED[stem], message), message
    assert message.endswith((".", "?")) and "\n" not in message
    assert caught.value.exit_status == 2


def test_the_bad_worlds_differ_from_a_valid_world_only_in_their_flaw(tmp_path: Path) -> None:
    # The template the bad worlds are cut from is itself valid, so each is rejected for its flaw.
    text = (BAD / "duplicate_route.toml").read_text()
    valid = text[: text.rindex("[[routes]]")]
    (tmp_path / "ok.toml").write_text(valid)
    assert load_world(tmp_path / "ok.toml").name == "bad"


def test_unknown_names_and_paths() -> None:
    with pytest.raises(WorldError, match=r"'papr' is neither an embedded world .* mean 'paper'"):
        load_world("papr")
    with pytest.raises(WorldError, match=r"nowhere/x\.toml: no such world file\."):
        load_world("nowhere/x.toml")
    with pytest.raises(WorldError, match=r"must be a \.toml file or a \.png"):
        load_world(Path(__file__))


def test_overlapping_obstacles_are_allowed(tmp_path: Path) -> None:
    text = (BAD / "start_near_wall.toml").read_text().replace("[50.0, 1.0, 90.0]", "[50, 12, 90]")
    text += "\n[[obstacles]]\npolygon = [[30.0, 40.0], [40.0, 40.0], [40.0, 50.0]]\n"
    (tmp_path / "overlap.toml").write_text(text)
    assert len(load_world(tmp_path / "overlap.toml").obstacles) == 2


def test_validate_world_checks_worlds_built_in_code(box_world: World) -> None:
    validate_world(box_world)
    bow_tie = np.array([[1.0, 1.0], [3.0, 3.0], [3.0, 1.0], [1.0, 3.0]])
    broken = World("x", 10.0, Robot(Pose(5.0, 5.0, 0.0), 0.3), (bow_tie,))
    with pytest.raises(WorldError, match=r"^here: obstacles\[0\]\.polygon is self-intersecting"):
        validate_world(broken, "here")


def test_self_intersection_test_sees_any_pair_of_edges() -> None:
    t = np.linspace(0.0, 2.0 * math.pi, 40, endpoint=False)
    star = np.column_stack([np.cos(t), np.sin(t)]) * np.where(np.arange(40) % 2, 1.0, 0.5)[:, None]
    assert world_module.crossing_edges(star) is None
    crossed = star.copy()
    crossed[[7, 23]] = crossed[[23, 7]]  # two far-apart vertices swapped
    assert world_module.crossing_edges(crossed) is not None


# ------------------------------------------------------------------------------ random worlds

SEEDS = [0, 1, 2, 3, 11, 42]


@pytest.mark.parametrize("seed", SEEDS)
def test_random_world_is_valid_with_a_clear_loop(seed: int) -> None:
    world = random_world(seed)
    validate_world(world)
    assert world.name == f"random-{seed}"
    assert len(world.obstacles) == 7
    loop = world.route("loop")
    assert loop.closed and 6 <= len(loop.points) <= 8
    assert turns_deg(loop).max() <= 90.0
    assert route_clearance(world, loop).min() >= 4.0 * world.robot.radius - 1e-9
    assert (world.robot.start.x, world.robot.start.y) == loop.points[0]


def test_random_world_is_deterministic_and_depends_on_the_seed() -> None:
    assert random_world(5).same_as(random_world(5))
    a, b = random_world(5), random_world(6)
    assert a.route("loop").points != b.route("loop").points
    assert not np.array_equal(a.obstacles[0], b.obstacles[0])


def test_random_world_options() -> None:
    world = random_world(2, size=40.0, obstacles=3)
    assert world.size == 40.0 and len(world.obstacles) == 3
    assert world.robot.radius == pytest.approx(0.6)
    with pytest.raises(WorldError, match=r"only \d+ of 200 obstacles fit"):
        random_world(2, obstacles=200)


@pytest.mark.parametrize("seed", SEEDS[:3])
def test_random_world_round_trips_through_toml(seed: int, tmp_path: Path) -> None:
    world = random_world(seed)
    path = write_world(world, tmp_path / "random.toml", "A random world.\nFor a test.")
    text = path.read_text()
    assert text.startswith("# A random world.\n# For a test.\nname = ")
    back = load_world(path)
    assert back.same_as(world)
    assert back.source == path
    assert [p.name for p in tmp_path.iterdir()] == ["random.toml"]  # no temporary file left


@pytest.mark.parametrize("name", SHIPPED)
def test_shipped_worlds_round_trip_through_toml(name: str, tmp_path: Path) -> None:
    world = load_world(name)
    text = world_to_toml(world, f"{name}, rewritten")
    assert tomllib.loads(text)["name"] == name
    assert "polygon = [\n    [" in text or not world.obstacles  # one vertex a line
    back = load_world(write_world(world, tmp_path / f"{name}.toml", "again"))
    assert back.same_as(world)


def test_same_as_notices_a_moved_vertex() -> None:
    world = load_world("paper")
    moved = [p.copy() for p in world.obstacles]
    moved[3][0, 0] += 0.01
    changed = World(world.name, world.size, world.robot, tuple(moved), world.routes, 10.0)
    assert not world.same_as(changed)


def test_describe_world_is_one_line() -> None:
    line = describe_world(load_world("office"))
    assert line.startswith("office: size 100, 16 obstacles, 1 route ('loop', closed, 5 points)")
    assert "\n" not in line


# ------------------------------------------------------------------------------ documentation


def test_world_snippets_in_the_docs_load(tmp_path: Path) -> None:
    text = (ROOT / "docs" / "worlds.md").read_text()
    snippets = re.findall(r"```toml\n(.*?)```", text, flags=re.S)
    worlds = [s for s in snippets if "image" not in tomllib.loads(s)]
    assert worlds, "docs/worlds.md shows a TOML world"
    for i, snippet in enumerate(worlds):
        path = tmp_path / f"snippet{i}.toml"
        path.write_text(snippet)
        load_world(path)


def test_docs_list_the_shipped_worlds() -> None:
    text = (ROOT / "docs" / "worlds.md").read_text()
    for name in SHIPPED:
        assert f"`{name}`" in text


@pytest.mark.parametrize("module", [world_module, worldgen_module], ids=lambda m: m.__name__)
def test_docstring_examples_run(module: object) -> None:
    result = doctest.testmod(module, optionflags=doctest.ELLIPSIS)  # type: ignore[arg-type]
    assert result.attempted > 0 and result.failed == 0


@pytest.mark.parametrize("seed", [30, 79, 84, 97])
def test_a_random_world_never_holds_a_star_obstacle_that_crosses_itself(seed: int) -> None:
    # These seeds drew star-shaped obstacles whose angles left a gap of half a turn, which
    # crossed themselves, and `viewatlas world random` failed on its own world.
    from viewatlas.world.worldgen import random_world

    world = random_world(seed)
    assert all(world_module.crossing_edges(p) is None for p in world.obstacles)
