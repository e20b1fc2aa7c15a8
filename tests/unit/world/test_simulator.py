"""The simulator: command limits, turning and moving, exact collision shortening, the
``step_done`` signal, reset and the collision tests."""

from __future__ import annotations

import math

import numpy as np
import pytest

from viewatlas.core.contracts import Command, CommandLimits
from viewatlas.core.errors import CommandError, WorldError
from viewatlas.world.events import StepDone
from viewatlas.world.pose import Pose
from viewatlas.world.simulator import SAFETY_MARGIN, Simulator
from viewatlas.world.world import Robot, Route, World

RADIUS = 1.5


def polygon(points: list[tuple[float, float]]) -> np.ndarray:
    array = np.array(points, dtype=np.float64)
    array.flags.writeable = False
    return array


def make_world(start: Pose | None = None) -> World:
    """100 x 100, a square (20..35, 30..45), a triangle and a large block (60..90, 60..90)."""
    return World(
        name="test",
        size=100.0,
        robot=Robot(start or Pose.from_degrees(50.0, 12.0, 90.0), RADIUS),
        obstacles=(
            polygon([(20.0, 30.0), (35.0, 30.0), (35.0, 45.0), (20.0, 45.0)]),
            polygon([(45.0, 30.0), (55.0, 30.0), (50.0, 40.0)]),
            polygon([(60.0, 60.0), (90.0, 60.0), (90.0, 90.0), (60.0, 90.0)]),
        ),
        routes=(Route("loop", ((50.0, 12.0), (85.0, 15.0)), closed=True),),
    )


LIMITS = CommandLimits.for_world(100.0, 4.0, 0.03)
MARGIN = SAFETY_MARGIN * 100.0


@pytest.fixture
def sim() -> Simulator:
    return Simulator(make_world(), LIMITS)


# ------------------------------------------------------------------------------ limits


@pytest.mark.parametrize(
    ("turn_deg", "move"),
    [(4.0, 1.0), (-4.0, 1.0), (5.0, 0.0), (0.0, 3.0), (0.0, 3.5), (0.0, -0.1)],
)
def test_a_command_outside_the_limits_is_rejected_and_changes_nothing(
    sim: Simulator, turn_deg: float, move: float
) -> None:
    before = sim.pose
    with pytest.raises(CommandError, match="outside the limits"):
        sim.apply(Command.from_degrees(turn_deg, move))
    assert sim.pose == before
    assert sim.steps == 0


def test_a_command_that_is_not_finite_is_rejected(sim: Simulator) -> None:
    with pytest.raises(CommandError, match="not finite"):
        sim.apply(Command(math.nan, 1.0))


def test_a_command_just_inside_the_limits_is_executed(sim: Simulator) -> None:
    done = sim.apply(Command.from_degrees(3.999, 2.999))
    assert not done.shortened
    assert sim.steps == 1


# ------------------------------------------------------------------------------ motion


def test_turning_in_place_changes_only_the_heading(sim: Simulator) -> None:
    sim.reset(Pose.from_degrees(50.0, 50.0, 178.0))
    done = sim.apply(Command.from_degrees(3.0, 0.0))
    assert (done.pose.x, done.pose.y) == (50.0, 50.0)
    # 181 degrees wraps to -179.
    assert done.pose.heading_deg == pytest.approx(-179.0)
    sim.apply(Command.from_degrees(-3.5, 0.0))
    assert sim.pose.heading_deg == pytest.approx(177.5)


def test_moving_goes_straight_ahead(sim: Simulator) -> None:
    sim.reset(Pose.from_degrees(50.0, 50.0, 30.0))
    done = sim.apply(Command(0.0, 2.0))
    assert done.pose.x == pytest.approx(50.0 + 2.0 * math.cos(math.radians(30.0)))
    assert done.pose.y == pytest.approx(50.0 + 2.0 * math.sin(math.radians(30.0)))
    assert done.pose.heading_deg == pytest.approx(30.0)
    assert not done.shortened
    assert done.executed == done.requested


def test_the_turn_comes_before_the_move(sim: Simulator) -> None:
    sim.reset(Pose.from_degrees(50.0, 50.0, 0.0))
    done = sim.apply(Command.from_degrees(3.0, 2.5))
    assert done.pose.x == pytest.approx(50.0 + 2.5 * math.cos(math.radians(3.0)))
    assert done.pose.y == pytest.approx(50.0 + 2.5 * math.sin(math.radians(3.0)))


def test_steps_count_the_commands_executed(sim: Simulator) -> None:
    for _ in range(5):
        sim.apply(Command(0.01, 0.5))
    assert sim.steps == 5


# ------------------------------------------------------------------------------ collisions


def test_a_head_on_move_into_a_wall_stops_just_before_contact(sim: Simulator) -> None:
    sim.reset(Pose.from_degrees(50.0, 4.0, -90.0))
    assert sim.free_distance() == pytest.approx(4.0 - RADIUS, abs=1e-9)
    done = sim.apply(Command(0.0, 2.9))
    assert done.shortened
    assert done.requested.move == 2.9
    assert abs(done.executed.move - (2.5 - MARGIN)) < 1e-6
    assert done.executed.turn == 0.0
    assert abs(sim.pose.y - (RADIUS + MARGIN)) < 1e-6
    assert not sim.collides(sim.pose)
    # open3d agrees, in single precision, that the disc has just not touched the wall.
    assert sim.clearance(np.array([[sim.pose.x, sim.pose.y]]))[0] == pytest.approx(
        RADIUS + MARGIN, abs=1e-5
    )
    # Pushing on is shortened to nothing; the pose does not change.
    again = sim.apply(Command(0.0, 1.0))
    assert again.shortened and again.executed.move == 0.0
    assert again.pose.y == pytest.approx(sim.pose.y)


def test_a_move_into_an_obstacle_corner_stops_at_the_exact_contact(sim: Simulator) -> None:
    # Moving along +x at y = 29, the disc first touches the square's corner (20, 30).
    sim.reset(Pose.from_degrees(16.0, 29.0, 0.0))
    contact = 4.0 - math.sqrt(RADIUS**2 - 1.0**2)
    assert abs(sim.free_distance() - contact) < 1e-9
    done = sim.apply(Command(0.0, 2.9))
    assert done.shortened
    assert abs(done.executed.move - contact) < MARGIN + 1e-6
    assert not sim.collides(sim.pose)


def test_a_move_that_stops_short_of_contact_is_not_shortened(sim: Simulator) -> None:
    sim.reset(Pose.from_degrees(50.0, 5.0, -90.0))
    done = sim.apply(Command(0.0, 2.9))  # 3.5 free
    assert not done.shortened
    assert done.pose.y == pytest.approx(2.1)


@pytest.mark.parametrize(
    "pose",
    [
        Pose.from_degrees(5.0, RADIUS + 1e-3, 0.0),  # along the bottom wall
        Pose.from_degrees(RADIUS + 1e-3, 50.0, 90.0),  # along the left wall
        Pose.from_degrees(18.0, 45.0 + RADIUS + 1e-3, 0.0),  # along the square's top edge
        Pose.from_degrees(35.0 + RADIUS + 1e-3, 25.0, 90.0),  # along the square's right edge
    ],
    ids=["bottom-wall", "left-wall", "square-top", "square-right"],
)
def test_a_grazing_move_parallel_to_an_edge_is_not_shortened(sim: Simulator, pose: Pose) -> None:
    sim.reset(pose)
    for _ in range(8):
        done = sim.apply(Command(0.0, 2.9))
        assert not done.shortened
    assert sim.pose.distance_to(pose) == pytest.approx(8 * 2.9)


def test_a_disc_touching_a_wall_can_move_away_from_it_but_not_into_it(sim: Simulator) -> None:
    touching = Pose.from_degrees(10.0, RADIUS + 0.5 * MARGIN, -90.0)
    assert sim.free_distance(touching) < MARGIN
    away = Pose.from_degrees(10.0, RADIUS + 0.5 * MARGIN, 90.0)
    assert sim.free_distance(away) == pytest.approx(100.0 - 2 * RADIUS, abs=1e-3)


def test_free_distance_is_exact_against_the_collision_test() -> None:
    world = make_world()
    sim = Simulator(world, LIMITS)
    rng = np.random.default_rng(7)
    checked = 0
    while checked < 60:
        x, y = rng.uniform(2.0, 98.0, size=2)
        pose = Pose(float(x), float(y), float(rng.uniform(-math.pi, math.pi)))
        if sim.collides(pose):
            continue
        free = sim.free_distance(pose)
        ux, uy = math.cos(pose.heading), math.sin(pose.heading)
        before = Pose(x + (free - 1e-6) * ux, y + (free - 1e-6) * uy, pose.heading)
        after = Pose(x + (free + 1e-6) * ux, y + (free + 1e-6) * uy, pose.heading)
        assert not sim.collides(before), pose
        assert sim.collides(after), pose
        checked += 1


# ------------------------------------------------------------------------------ the signal


def test_step_done_is_emitted_after_the_pose_changed(sim: Simulator) -> None:
    received: list[tuple[StepDone, Pose, int]] = []

    def receiver(done: StepDone) -> None:
        received.append((done, sim.pose, sim.steps))

    sim.step_done.connect(receiver)
    sim.reset(Pose.from_degrees(50.0, 4.0, -90.0))
    first = sim.apply(Command(0.0, 1.0))
    second = sim.apply(Command(0.0, 2.9))
    assert [r[0] for r in received] == [first, second]
    payload, pose_at_emit, steps_at_emit = received[1]
    assert payload.step == 1 and steps_at_emit == 2
    assert pose_at_emit == payload.pose  # the pose had changed when the signal came
    assert payload.before == first.pose
    assert payload.shortened and payload.executed.move < payload.requested.move
    assert received[0][0].step == 0 and not received[0][0].shortened


# ------------------------------------------------------------------------------ reset, collides


def test_reset_goes_back_to_the_world_start_and_zeroes_the_steps(sim: Simulator) -> None:
    start = sim.pose
    assert start == Pose.from_degrees(50.0, 12.0, 90.0)
    sim.apply(Command(0.05, 2.0))
    sim.reset()
    assert sim.pose == start
    assert sim.steps == 0
    other = Pose.from_degrees(10.0, 10.0, 45.0)
    sim.reset(other)
    assert sim.pose == other


def test_the_start_can_be_given(sim: Simulator) -> None:
    start = Pose.from_degrees(10.0, 80.0, -30.0)
    assert Simulator(make_world(), LIMITS, start=start).pose == start


@pytest.mark.parametrize(
    ("pose", "why"),
    [
        (Pose.from_degrees(75.0, 75.0, 0.0), "inside an obstacle"),
        (Pose.from_degrees(20.0, 29.0, 0.0), "overlapping a corner"),
        (Pose.from_degrees(50.0, 1.0, 0.0), "overlapping a wall"),
        (Pose.from_degrees(-5.0, 50.0, 0.0), "outside the workspace"),
    ],
    ids=lambda v: v if isinstance(v, str) else "",
)
def test_a_colliding_pose_is_refused(sim: Simulator, pose: Pose, why: str) -> None:
    assert sim.collides(pose), why
    with pytest.raises(WorldError, match=r"puts the robot \(radius 1.5\) into a wall or an obst"):
        sim.reset(pose)
    assert sim.pose == Pose.from_degrees(50.0, 12.0, 90.0)


def test_a_colliding_start_pose_is_refused() -> None:
    with pytest.raises(WorldError, match=r"start pose \(75, 75, 0 deg\)"):
        Simulator(make_world(Pose.from_degrees(75.0, 75.0, 0.0)), LIMITS)


def test_collides_is_false_just_outside_the_radius(sim: Simulator) -> None:
    assert not sim.collides(Pose.from_degrees(50.0, RADIUS + 1e-9, 0.0))
    assert sim.collides(Pose.from_degrees(50.0, RADIUS - 1e-9, 0.0))
    assert not sim.collides(Pose.from_degrees(50.0, 50.0, 0.0))


def test_clearance_is_the_distance_to_the_nearest_edge(sim: Simulator) -> None:
    points = np.array([[50.0, 10.0], [10.0, 50.0], [27.5, 25.0], [75.0, 55.0]])
    assert np.allclose(sim.clearance(points), [10.0, 10.0, 5.0, 5.0], atol=1e-4)


def test_the_paper_world_start_is_free(paper_world: World) -> None:
    limits = CommandLimits.for_world(paper_world.size, 4.0, 0.03)
    sim = Simulator(paper_world, limits)
    assert not sim.collides(sim.pose)
    assert sim.free_distance() > 0.0
