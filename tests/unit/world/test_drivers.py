"""The drivers: loop laps and their command count, blocked routes, the random driver's
collision-free determinism, the script format and its errors, and make_driver's config."""

from __future__ import annotations

import dataclasses
import itertools
import math
import re
from pathlib import Path

import numpy as np
import pytest

from paths import ROOT
from viewatlas.core.config import load_config
from viewatlas.core.contracts import Command, CommandLimits
from viewatlas.core.errors import CommandError, ConfigError, WorldError
from viewatlas.world.drivers import (
    DEFAULT_RANDOM_STEPS,
    Driver,
    LoopDriver,
    RandomDriver,
    ScriptDriver,
    check_drivable,
    coverage_route,
    make_driver,
)
from viewatlas.world.events import StepDone
from viewatlas.world.pose import Pose
from viewatlas.world.simulator import Simulator
from viewatlas.world.world import Robot, Route, World, load_world

LIMITS = CommandLimits.for_world(100.0, 4.0, 0.03)
LOOP_POINTS = ((50.0, 12.0), (85.0, 15.0), (88.0, 80.0), (15.0, 85.0), (12.0, 15.0))


def polygon(points: list[tuple[float, float]]) -> np.ndarray:
    array = np.array(points, dtype=np.float64)
    array.flags.writeable = False
    return array


def make_world() -> World:
    """100 x 100 with obstacles inside and outside the loop, and three routes."""
    return World(
        name="drivers",
        size=100.0,
        robot=Robot(Pose.from_degrees(50.0, 12.0, 90.0), 1.5),
        obstacles=(
            polygon([(20.0, 30.0), (35.0, 30.0), (35.0, 45.0), (20.0, 45.0)]),
            polygon([(55.0, 30.0), (70.0, 30.0), (62.0, 45.0)]),
            polygon([(40.0, 60.0), (55.0, 60.0), (55.0, 70.0), (40.0, 70.0)]),
            polygon([(90.0, 90.0), (96.0, 90.0), (96.0, 96.0), (90.0, 96.0)]),
            polygon([(3.0, 40.0), (7.0, 40.0), (7.0, 55.0), (3.0, 55.0)]),
        ),
        routes=(
            Route("loop", LOOP_POINTS, closed=True),
            Route("corridor", ((50.0, 12.0), (85.0, 12.0), (85.0, 50.0)), closed=False),
            # The second leg runs straight into the square (20..35, 30..45).
            Route("blocked", ((50.0, 12.0), (27.0, 20.0), (27.0, 55.0)), closed=True),
        ),
    )


@pytest.fixture(scope="module")
def world() -> World:
    return make_world()


def drive(sim: Simulator, driver: Driver, limit: int = 20000) -> list[tuple[StepDone, int]]:
    """Run ``driver`` to its end; each step with the laps done when it was commanded."""
    steps: list[tuple[StepDone, int]] = []
    while len(steps) < limit:
        command = driver.next_command(sim.pose)
        if command is None:
            return steps
        laps = driver.laps_done
        steps.append((sim.apply(command), laps))
    raise AssertionError("the driver did not stop")


# ------------------------------------------------------------------------------ coverage


def test_the_coverage_tour_starts_at_the_robot_and_keeps_clear_of_everything(
    world: World,
) -> None:
    sim = Simulator(world, LIMITS)
    route = coverage_route(sim, 12.0)
    assert route.name == "coverage" and route.closed
    assert route.points[0] == (world.robot.start.x, world.robot.start.y)
    points = np.array(route.points)
    legs = np.vstack([points, points[:1]])
    samples = np.vstack([np.linspace(a, b, 40) for a, b in itertools.pairwise(legs)])
    assert sim.clearance(samples).min() >= 2.0 * world.robot.radius - 1e-6
    assert not any(sim.collides(Pose(float(x), float(y), 0.0)) for x, y in samples)


def test_the_coverage_tour_passes_every_free_place_of_its_grid(world: World) -> None:
    sim = Simulator(world, LIMITS)
    spacing = 12.0
    points = np.array(coverage_route(sim, spacing).points)
    legs = np.vstack([points, points[:1]])
    samples = np.vstack([np.linspace(a, b, 200) for a, b in itertools.pairwise(legs)])
    # The grid's places: 8 x 8, 6 units from the walls; the free ones keep two robot radii.
    axis = 8.0 + spacing * np.arange(8)
    places = np.array([(x, y) for y in axis for x in axis])
    free = places[sim.clearance(places) >= 3.0]
    free = free[[not sim.collides(Pose(float(x), float(y), 0.0)) for x, y in free]]
    assert len(free) > 40
    nearest = np.hypot(*(free[:, None, :] - samples[None, :, :]).transpose(2, 0, 1)).min(axis=1)
    assert nearest.max() < 0.5  # the tour goes through every one (legs sampled 0.42 apart)


def test_the_coverage_driver_drives_its_tour_lap_after_lap(world: World) -> None:
    sim = Simulator(world, LIMITS)
    sim.reset(world.robot.start)
    config = load_config(None, ["driver.use=coverage", "driver.laps=3"])
    driver = make_driver(config, world, sim, LIMITS)
    assert isinstance(driver, LoopDriver) and driver.route.name == "coverage"
    steps = drive(sim, driver)
    assert driver.laps_done == 3
    assert not any(done.shortened for done, _ in steps)  # it never touched anything
    second, third = lap_slices(steps)[1:3]
    assert abs(len(second) - len(third)) <= 1  # the same tour each lap


@pytest.mark.parametrize("name", ["paper", "office", "maze", "blobs"])
def test_every_shipped_world_has_a_drivable_coverage_tour(name: str) -> None:
    world = load_world(name)
    sim = Simulator(world, LIMITS)
    sim.reset(world.robot.start)
    driver = LoopDriver(coverage_route(sim, 12.0), LIMITS, laps=1, simulator=sim)
    drive(sim, driver)
    assert driver.laps_done == 1


def test_the_coverage_spacing_is_checked() -> None:
    with pytest.raises(ConfigError, match=r"'driver\.spacing' given with --set must be in"):
        load_config(None, ["driver.spacing=0.9"])


# ------------------------------------------------------------------------------ loop


def lap_slices(steps: list[tuple[StepDone, int]]) -> list[list[StepDone]]:
    laps: dict[int, list[StepDone]] = {}
    for done, lap in steps:
        laps.setdefault(lap, []).append(done)
    return [laps[k] for k in sorted(laps)]


def test_the_loop_driver_drives_the_laps_asked_and_stops(world: World) -> None:
    sim = Simulator(world, LIMITS)
    driver = LoopDriver(world.route("loop"), LIMITS, laps=4, simulator=sim)
    steps = drive(sim, driver)
    assert driver.laps_done == 4
    assert driver.next_command(sim.pose) is None
    laps = lap_slices(steps)
    assert len(laps) == 4
    for lap in laps:
        assert 85 <= len(lap) <= 160, [len(x) for x in laps]
    assert all(LIMITS.contains(done.requested) for done, _ in steps)
    assert not any(done.shortened for done, _ in steps)
    # Each lap ends back at the first leading point.
    for lap in laps:
        end = lap[-1].pose
        assert math.hypot(end.x - 50.0, end.y - 12.0) < 6.0


def test_the_loop_driver_passes_every_leading_point(world: World) -> None:
    sim = Simulator(world, LIMITS)
    driver = LoopDriver(world.route("loop"), LIMITS, laps=1, simulator=sim)
    assert 20.0 < driver.corner_radius < 35.0
    xy = np.array([(d.pose.x, d.pose.y) for d, _ in drive(sim, driver)])
    for x, y in LOOP_POINTS[1:]:
        # Corners are cut by the driving arc: by less than half the corner radius.
        gap = np.hypot(xy[:, 0] - x, xy[:, 1] - y).min()
        assert gap < 0.5 * driver.corner_radius, (x, y, gap)


def test_repeated_laps_are_almost_identical(world: World) -> None:
    sim = Simulator(world, LIMITS)
    laps = lap_slices(drive(sim, LoopDriver(world.route("loop"), LIMITS, laps=4, simulator=sim)))
    second, third, fourth = laps[1], laps[2], laps[3]
    assert abs(len(second) - len(third)) <= 1 and abs(len(third) - len(fourth)) <= 1
    # Every pose of a later lap lies on the path of the lap before (within a small distance).
    for before, after in ((second, third), (third, fourth)):
        poses = [before[0].before, *(d.pose for d in before)]
        path = np.array([(pose.x, pose.y) for pose in poses])
        a, b = path[:-1], path[1:]
        for done in after:
            p = np.array([done.pose.x, done.pose.y])
            t = np.clip(
                np.einsum("ij,ij->i", p - a, b - a) / np.einsum("ij,ij->i", b - a, b - a), 0, 1
            )
            gap = np.hypot(*(a + t[:, None] * (b - a) - p).T).min()
            assert gap < 0.25, (done.step, gap)


def _order_of_passing(xy: np.ndarray, points: tuple[tuple[float, float], ...]) -> list[int]:
    """The leading points in the order the drive comes nearest to each (its closest step)."""
    nearest = [int(np.hypot(xy[:, 0] - x, xy[:, 1] - y).argmin()) for x, y in points]
    return sorted(range(len(points)), key=lambda k: nearest[k])


@pytest.mark.parametrize(
    ("direction", "orders"),
    [
        ("forward", [[1, 2, 3, 4], [1, 2, 3, 4], [1, 2, 3, 4]]),
        ("reverse", [[4, 3, 2, 1], [4, 3, 2, 1], [4, 3, 2, 1]]),
        ("both", [[1, 2, 3, 4], [4, 3, 2, 1], [1, 2, 3, 4]]),
    ],
)
def test_the_loop_driver_goes_round_the_way_it_is_told(
    world: World, direction: str, orders: list[list[int]]
) -> None:
    sim = Simulator(world, LIMITS)
    driver = LoopDriver(world.route("loop"), LIMITS, laps=3, simulator=sim, direction=direction)
    laps = lap_slices(drive(sim, driver))
    assert driver.laps_done == 3 and len(laps) == 3
    for lap, order in zip(laps, orders, strict=True):
        xy = np.array([(d.pose.x, d.pose.y) for d in lap])
        assert _order_of_passing(xy, LOOP_POINTS[1:]) == [k - 1 for k in order]
        end = lap[-1].pose
        assert math.hypot(end.x - 50.0, end.y - 12.0) < 6.0  # each lap ends at the first point
    assert not any(done.shortened for lap in laps for done in lap)


def test_make_driver_reads_the_direction_and_refuses_an_unknown_one(world: World) -> None:
    sim = Simulator(world, LIMITS)
    driver = make_driver(load_config(None, ["driver.direction=both"]), world, sim, LIMITS)
    assert isinstance(driver, LoopDriver) and driver.direction == "both"
    with pytest.raises(ConfigError, match=r"'driver\.direction' given with --set must be one of"):
        load_config(None, ["driver.direction=backwards"])


def corner_world(obstacle: list[tuple[float, float]]) -> World:
    """The drivers' world with one more obstacle."""
    world = make_world()
    return dataclasses.replace(world, obstacles=(*world.obstacles, polygon(obstacle)))


# An L-shaped obstacle standing inside the loop's first corner, 6 units from both legs: the
# corner's wide arc (radius about 28) would cut through it.
CORNER_L = [(76.0, 20.0), (81.0, 20.0), (81.0, 30.0), (78.5, 30.0), (78.5, 22.5), (76.0, 22.5)]


def test_a_corner_with_an_obstacle_in_it_is_driven_on_a_tighter_arc() -> None:
    world = corner_world(CORNER_L)
    sim = Simulator(world, LIMITS)
    driver = LoopDriver(world.route("loop"), LIMITS, laps=2, simulator=sim, direction="both")
    steps = drive(sim, driver)
    assert driver.laps_done == 2
    assert not any(done.shortened for done, _ in steps)  # it never touched the obstacle
    plain = make_world()
    open_corner = LoopDriver(
        plain.route("loop"), LIMITS, laps=1, simulator=Simulator(plain, LIMITS)
    )
    assert driver._reaches[0][1] < 0.5 * open_corner._reaches[0][1]  # the tighter arc
    assert driver._reaches[0][2:] == open_corner._reaches[0][2:]  # the other corners as before


def test_check_drivable_drives_every_route_both_ways_and_names_the_one_that_fails() -> None:
    world = corner_world(CORNER_L)
    with pytest.raises(WorldError) as caught:
        check_drivable(world, LIMITS, where="corner.toml")
    message = str(caught.value)
    assert message.startswith("corner.toml: route 'blocked' cannot be driven: the robot made no")
    assert message.endswith(
        "(every route is driven once each way round, with the command limits of a run)."
    )
    assert "\n" not in message
    drivable = dataclasses.replace(world, routes=(world.route("loop"),))
    check_drivable(drivable, LIMITS, where="corner.toml")  # the loop alone passes


def test_the_loop_driver_stops_after_steps_when_steps_are_given(world: World) -> None:
    sim = Simulator(world, LIMITS)
    steps = drive(sim, LoopDriver(world.route("loop"), LIMITS, laps=1, steps=300, simulator=sim))
    assert len(steps) == 300
    assert steps[-1][1] >= 2  # it drove on past the one lap


def test_an_open_route_is_driven_there_and_back(world: World) -> None:
    sim = Simulator(world, LIMITS)
    driver = LoopDriver(world.route("corridor"), LIMITS, laps=2, simulator=sim)
    steps = drive(sim, driver)
    assert driver.laps_done == 2
    xy = np.array([(d.pose.x, d.pose.y) for d, _ in steps])
    assert np.hypot(xy[:, 0] - 85.0, xy[:, 1] - 50.0).min() < 3.5  # the far end is reached
    end = steps[-1][0].pose
    assert math.hypot(end.x - 50.0, end.y - 12.0) < 3.5  # and it came back
    assert not any(d.shortened for d, _ in steps)


def test_a_route_through_an_obstacle_cannot_be_driven(world: World) -> None:
    sim = Simulator(world, LIMITS)
    driver = LoopDriver(world.route("blocked"), LIMITS, laps=1, simulator=sim)
    with pytest.raises(
        CommandError,
        match=r"route 'blocked' cannot be driven: .* leading point 3 \(27, 55\) .* blocked by a "
        r"wall or an obstacle",
    ):
        drive(sim, driver)


def test_a_robot_starting_away_from_the_route_first_drives_to_it(world: World) -> None:
    sim = Simulator(world, LIMITS, start=Pose.from_degrees(50.0, 50.0, 180.0))
    driver = LoopDriver(world.route("loop"), LIMITS, laps=1, simulator=sim)
    steps = drive(sim, driver)
    assert driver.laps_done == 1
    # The way to the first point is not a lap: the one lap is a whole tour after it.
    assert len(steps) > 120


def test_the_paper_world_loop_is_drivable(paper_world: World) -> None:
    limits = CommandLimits.for_world(paper_world.size, 4.0, 0.03)
    sim = Simulator(paper_world, limits)
    driver = LoopDriver(paper_world.route("loop"), limits, laps=3, simulator=sim)
    laps = lap_slices(drive(sim, driver))
    assert driver.laps_done == 3
    assert all(85 <= len(lap) <= 160 for lap in laps[1:]), [len(lap) for lap in laps]
    assert not any(d.shortened for lap in laps for d in lap)


# ------------------------------------------------------------------------------ random


def random_drive(world: World, seed: int, steps: int) -> tuple[Simulator, list[StepDone]]:
    sim = Simulator(world, LIMITS)
    driver = RandomDriver(LIMITS, sim, np.random.default_rng(seed), steps=steps)
    return sim, [d for d, _ in drive(sim, driver)]


def test_the_random_driver_never_collides_nor_leaves_the_workspace(world: World) -> None:
    sim, steps = random_drive(world, 11, 2000)
    assert len(steps) == 2000
    xy = np.array([(d.pose.x, d.pose.y) for d in steps])
    r = world.robot.radius
    assert xy.min() > r and xy.max() < world.size - r
    assert not any(sim.collides(d.pose) for d in steps)
    assert sum(d.shortened for d in steps) <= 0.01 * len(steps)
    assert all(LIMITS.contains(d.requested) for d in steps)
    # It explores: the trajectory spans most of the workspace.
    assert np.ptp(xy[:, 0]) > 60.0 and np.ptp(xy[:, 1]) > 60.0
    # It is continuous and moves: no long runs of turning in place.
    moves = np.array([d.executed.move for d in steps])
    assert moves.mean() > 0.3 * LIMITS.max_move


def test_the_random_driver_keeps_moving_in_a_closed_pocket() -> None:
    # A C-shaped wall encloses a 12 x 12 room; its 1-unit gap is too narrow for the robot.
    room = polygon(
        [(40.0, 40.0), (54.0, 40.0), (54.0, 54.0), (47.5, 54.0), (47.5, 53.0), (53.0, 53.0),
         (53.0, 41.0), (41.0, 41.0), (41.0, 53.0), (46.5, 53.0), (46.5, 54.0), (40.0, 54.0)]
    )  # fmt: skip
    world = World("pocket", 100.0, Robot(Pose(47.0, 47.0, 0.0), 1.5), (room,))
    sim = Simulator(world, LIMITS)
    steps = [
        d for d, _ in drive(sim, RandomDriver(LIMITS, sim, np.random.default_rng(2), steps=600))
    ]
    assert not any(sim.collides(d.pose) or d.shortened for d in steps)
    assert all(41.0 < d.pose.x < 53.0 and 41.0 < d.pose.y < 53.0 for d in steps)
    assert sum(d.executed.move for d in steps) > 100.0  # it does not just spin in place


def test_the_random_driver_is_deterministic_for_a_seed(world: World) -> None:
    _, a = random_drive(world, 5, 400)
    _, b = random_drive(world, 5, 400)
    _, c = random_drive(world, 6, 400)
    assert [d.requested for d in a] == [d.requested for d in b]
    assert [d.requested for d in a] != [d.requested for d in c]


# ------------------------------------------------------------------------------ script


def test_a_script_is_read_line_by_line(tmp_path: Path) -> None:
    path = tmp_path / "cmds.txt"
    path.write_text("# a comment\n\n1.5 2.0\n-3.0,0.5   # trailing comment\n 0 , 2.9 \n0\t0\n")
    driver = ScriptDriver(path, LIMITS)
    pose = Pose(50.0, 50.0, 0.0)
    commands = []
    while (command := driver.next_command(pose)) is not None:
        commands.append(command)
    assert commands == [
        Command.from_degrees(1.5, 2.0),
        Command.from_degrees(-3.0, 0.5),
        Command.from_degrees(0.0, 2.9),
        Command(0.0, 0.0),
    ]
    assert driver.laps_done == 0


def test_a_script_drives_the_simulator(world: World) -> None:
    sim = Simulator(world, LIMITS, start=Pose.from_degrees(50.0, 50.0, 0.0))
    driver = ScriptDriver.from_lines(["3 0"] * 30 + ["0 2"], LIMITS, source="turn.txt")
    steps = drive(sim, driver)
    assert len(steps) == 31
    assert sim.pose.heading_deg == pytest.approx(90.0)
    assert sim.pose.y == pytest.approx(52.0)


@pytest.mark.parametrize(
    ("line", "message"),
    [
        ("1.0", r"line 3: '1.0' is not a command 'turn_deg move' \(two numbers\)"),
        ("1.0 2.0 3.0", r"line 3: '1.0 2.0 3.0' is not a command"),
        ("left 2.0", r"line 3: 'left 2.0' is not a command"),
        ("nan 1", r"line 3: 'nan 1' is not a command"),
        ("4.0 1.0", r"line 3: turn 4 deg, move 1 is outside the limits \|turn\| < 4 deg"),
        ("0 3.0", r"line 3: turn 0 deg, move 3 is outside the limits"),
        ("0 -0.5", r"line 3: turn 0 deg, move -0.5 is outside the limits"),
    ],
)
def test_a_bad_script_line_is_named_by_file_and_line(
    tmp_path: Path, line: str, message: str
) -> None:
    path = tmp_path / "bad.txt"
    path.write_text(f"# header\n1.0 1.0\n{line}\n0 1\n")
    with pytest.raises(CommandError, match=rf"command script {re.escape(str(path))}, {message}"):
        ScriptDriver(path, LIMITS)


def test_from_lines_names_its_source_in_errors() -> None:
    with pytest.raises(CommandError, match=r"command script <inline>, line 2: 'x' is not"):
        ScriptDriver.from_lines(["1 1", "x"], LIMITS, source="<inline>")


def test_a_missing_script_is_named(tmp_path: Path) -> None:
    path = tmp_path / "nope.txt"
    with pytest.raises(CommandError, match=rf"command script {re.escape(str(path))} does not"):
        ScriptDriver(path, LIMITS)


def test_the_documented_script_example_is_valid() -> None:
    text = (ROOT / "docs" / "simulator.md").read_text()
    example = re.findall(r"```text\n(.*?)```", text, flags=re.S)[0]
    driver = ScriptDriver.from_lines(example.splitlines(), LIMITS, source="docs")
    assert len(driver.commands) == 7
    python = re.findall(r"```python\n(.*?)```", text, flags=re.S)[0]
    exec(compile(python, "docs/simulator.md", "exec"), {})


# ------------------------------------------------------------------------------ make_driver


def test_make_driver_builds_the_loop_driver_by_default(world: World) -> None:
    sim = Simulator(world, LIMITS)
    driver = make_driver(load_config(), world, sim, LIMITS)
    assert isinstance(driver, LoopDriver)
    assert driver.route.name == "loop" and driver.laps == 10
    assert isinstance(driver, Driver)


def test_make_driver_random_defaults_to_5000_steps_and_follows_the_seed(world: World) -> None:
    config = load_config(None, ["driver.use=random"])
    sim = Simulator(world, LIMITS)
    driver = make_driver(config, world, sim, LIMITS)
    assert isinstance(driver, RandomDriver)
    assert driver.steps == DEFAULT_RANDOM_STEPS == 5000

    def first(seed: int) -> list[Command]:
        cfg = load_config(None, ["driver.use=random", "driver.steps=50", f"seed={seed}"])
        s = Simulator(world, LIMITS)
        return [d.requested for d, _ in drive(s, make_driver(cfg, world, s, LIMITS))]

    assert len(first(3)) == 50
    assert first(3) == first(3)
    assert first(3) != first(4)


def test_make_driver_reads_a_script_relative_to_its_config_file(
    world: World, tmp_path: Path
) -> None:
    (tmp_path / "cmds.txt").write_text("1 1\n2 2\n")
    config_path = tmp_path / "run.toml"
    config_path.write_text('[driver]\nuse = "script"\nscript = "cmds.txt"\n')
    sim = Simulator(world, LIMITS)
    driver = make_driver(load_config(config_path), world, sim, LIMITS)
    assert isinstance(driver, ScriptDriver)
    assert driver.commands == [Command.from_degrees(1, 1), Command.from_degrees(2, 2)]


def test_make_driver_names_a_missing_script(world: World, tmp_path: Path) -> None:
    missing = tmp_path / "missing.txt"
    config = load_config(None, ["driver.use=script", f"driver.script={missing}"])
    with pytest.raises(CommandError, match=rf"{re.escape(str(missing))} does not exist"):
        make_driver(config, world, Simulator(world, LIMITS), LIMITS)


def test_make_driver_refuses_a_script_driver_without_a_script(world: World) -> None:
    config = load_config(None, ["driver.use=script"])
    with pytest.raises(ConfigError, match=r"driver\.script is empty"):
        make_driver(config, world, Simulator(world, LIMITS), LIMITS)


def test_make_driver_names_an_unknown_route(world: World) -> None:
    config = load_config(None, ["driver.route=figure8"])
    with pytest.raises(WorldError, match=r"no route 'figure8'; its routes: 'loop'"):
        make_driver(config, world, Simulator(world, LIMITS), LIMITS)


def test_make_driver_refuses_a_loop_with_nothing_to_drive(world: World) -> None:
    config = load_config(None, ["driver.laps=0"])
    with pytest.raises(ConfigError, match=r"driver\.laps and driver\.steps are both 0"):
        make_driver(config, world, Simulator(world, LIMITS), LIMITS)
