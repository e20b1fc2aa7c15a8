"""The inverse memory's training stage on the simulator side: cause-and-effect pairs drawn in
a world, and the memory's error and test on reachability measured on held-out pairs."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
import pytest

from viewatlas.core.config import load_config
from viewatlas.core.contracts import (
    Code,
    Command,
    CommandLimits,
    CommandPair,
    ComponentContext,
    Reachability,
    ViewEncoder,
)
from viewatlas.core.geometry import wrap_angle
from viewatlas.core.seeding import rng_for
from viewatlas.host import PluginHost
from viewatlas.runs.session import Session
from viewatlas.runs.training import (
    collect_offset_pairs,
    collect_pairs,
    draw_motions,
    memory_error,
)
from viewatlas.world.pose import Pose
from viewatlas.world.simulator import Simulator
from viewatlas.world.world import World
from viewatlas_plugins.kohonen import Kohonen, KohonenOptions


@pytest.fixture(scope="module")
def host() -> PluginHost:
    return PluginHost()


@pytest.fixture(scope="module")
def session(host: PluginHost, paper_world: World) -> Session:
    return Session(load_config(None, ["observers.use=[]"]), host, paper_world)


@pytest.fixture(scope="module")
def encoder(host: PluginHost, session: Session) -> ViewEncoder:
    context = ComponentContext(session.limits, rng_for(1, "view_encoder"))
    built: ViewEncoder = host.build("view_encoder", "singular-points", {}, context)
    return built


def same(a: Sequence[CommandPair], b: Sequence[CommandPair]) -> bool:
    return len(a) == len(b) and all(
        p.command == q.command and p.before.equals(q.before) and p.after.equals(q.after)
        for p, q in zip(a, b, strict=True)
    )


def test_pairs_are_encoded_views_around_commands_within_the_limits(
    session: Session, encoder: ViewEncoder
) -> None:
    pose, steps = session.pose, session.simulator.steps
    pairs = collect_pairs(session, encoder, 40, rng_for(1, "training"))
    assert len(pairs) == 40
    assert all(session.limits.contains(p.command) for p in pairs)
    assert all(isinstance(p.before, Code) and isinstance(p.after, Code) for p in pairs)
    # The commands are spread over the limits, not a few fixed ones.
    turns = np.array([p.command.turn for p in pairs])
    moves = np.array([p.command.move for p in pairs])
    assert (
        turns.min() < -0.5 * session.limits.max_turn < 0.5 * session.limits.max_turn < turns.max()
    )
    assert (
        moves.min() < 0.25 * session.limits.max_move < 0.75 * session.limits.max_move < moves.max()
    )
    # The run's own robot did not move.
    assert session.pose == pose and session.simulator.steps == steps


def test_pairs_are_the_same_for_the_same_seed(
    host: PluginHost, paper_world: World, encoder: ViewEncoder
) -> None:
    # The sensor's noise and the compass draw from the session's generators: a fresh session
    # of the same seed gives the same pairs.
    config = load_config(None, ["observers.use=[]", "sensor.noise_rel=0.01"])
    a = collect_pairs(Session(config, host, paper_world), encoder, 15, rng_for(3, "training"))
    b = collect_pairs(Session(config, host, paper_world), encoder, 15, rng_for(3, "training"))
    c = collect_pairs(Session(config, host, paper_world), encoder, 15, rng_for(4, "training"))
    assert same(a, b)
    assert not same(a, c)
    session = Session(config, host, paper_world)
    assert collect_pairs(session, encoder, 0, rng_for(3, "training")) == []
    with pytest.raises(ValueError, match="count"):
        collect_pairs(session, encoder, -1, rng_for(3, "training"))


def test_only_unshortened_commands_from_free_poses_are_kept(box_world: World) -> None:
    # Moves of up to 3 units in a 10 x 10 box: many would hit a wall and be shortened.
    limits = CommandLimits.for_world(box_world.size, 4.0, 0.3)
    simulator = Simulator(box_world, limits)
    motions = draw_motions(simulator, np.random.default_rng(0), batch=400)
    assert 50 < len(motions.commands) < 400
    for start, command, end in zip(motions.starts, motions.commands, motions.ends, strict=True):
        heading = start[2] + command.turn
        assert end[0] == pytest.approx(start[0] + command.move * math.cos(heading), abs=1e-9)
        assert end[1] == pytest.approx(start[1] + command.move * math.sin(heading), abs=1e-9)
        assert not simulator.collides(Pose(*start))
        assert not simulator.collides(Pose(*end))


def test_offset_ends_are_sideways_or_turned_from_the_pose_reached(box_world: World) -> None:
    limits = CommandLimits.for_world(box_world.size, 4.0, 0.03)
    simulator = Simulator(box_world, limits)
    motions = draw_motions(simulator, np.random.default_rng(1), batch=200, sideways=1.0)
    motions_turned = draw_motions(simulator, np.random.default_rng(1), batch=200, heading_deg=14)
    for start, command, end in zip(motions.starts, motions.commands, motions.ends, strict=True):
        heading = start[2] + command.turn
        reached = np.array(
            [
                start[0] + command.move * math.cos(heading),
                start[1] + command.move * math.sin(heading),
            ]
        )
        offset = end[:2] - reached
        assert np.hypot(*offset) == pytest.approx(1.0)
        assert abs(offset @ [math.cos(heading), math.sin(heading)]) < 1e-9  # sideways only
        assert end[2] == pytest.approx(heading)
    for start, command, end in zip(
        motions_turned.starts, motions_turned.commands, motions_turned.ends, strict=True
    ):
        off = abs(wrap_angle(end[2] - start[2] - command.turn))
        assert math.degrees(off) == pytest.approx(14.0)
    with pytest.raises(ValueError, match="sideways"):
        collect_offset_pairs(None, None, 1, np.random.default_rng(0), sideways=-1.0)  # type: ignore[arg-type]


class ConstantMemory:
    """A memory that answers one fixed command, or nothing for codes of one symbol."""

    def __init__(self, command: Command) -> None:
        self.command = command

    def train(self, pairs: Sequence[CommandPair]) -> None:
        """Learn nothing."""

    def estimate(self, a: Code, b: Code) -> Command | None:
        """The fixed command, or None for a one-symbol code."""
        return None if len(a) == 1 else self.command

    def reachable(self, a: Code, b: Code) -> Reachability:
        """Never reachable."""
        return Reachability(False, None)

    def state(self) -> dict[str, Any]:
        """Nothing learned."""
        return {}

    def load_state(self, state: Mapping[str, Any]) -> None:
        """Nothing to restore."""


def code(n: int) -> Code:
    return Code("U" * n, np.zeros((n, 2), dtype=np.float32), math.pi, 100.0)


def test_memory_error_is_the_rms_error_of_turn_in_degrees_and_move_in_largest_moves() -> None:
    limits = CommandLimits(math.radians(4.0), 3.0)
    pairs = [
        CommandPair(code(3), Command(math.radians(1.0), 1.0), code(3)),
        CommandPair(code(3), Command(math.radians(-1.0), 2.5), code(3)),
        CommandPair(code(1), Command(0.0, 0.0), code(1)),  # no estimate
    ]
    error = memory_error(ConstantMemory(Command(0.0, 1.75)), pairs, limits)
    assert error.rmse_turn_deg == pytest.approx(1.0)
    assert error.rmse_move == pytest.approx(0.75 / 3.0)
    assert error.no_estimate_fraction == pytest.approx(1 / 3)
    assert error.count == 3
    nothing = memory_error(ConstantMemory(Command(0.0, 1.0)), pairs[2:], limits)
    assert math.isnan(nothing.rmse_turn_deg) and nothing.no_estimate_fraction == 1.0


def test_kohonen_trained_in_the_paper_world_estimates_and_tests_reachability(
    session: Session, encoder: ViewEncoder
) -> None:
    memory = Kohonen(KohonenOptions(), session_context(session))
    memory.train(collect_pairs(session, encoder, 600, rng_for(1, "training")))
    held = collect_pairs(session, encoder, 150, rng_for(1, "held-out"))
    error = memory_error(memory, held, session.limits)
    assert error.count == 150
    assert error.rmse_turn_deg < 0.6
    assert error.rmse_move < 0.15
    assert error.no_estimate_fraction < 0.3

    def accepted(pairs: Sequence[CommandPair]) -> float:
        answers = [memory.reachable(p.before, p.after) for p in pairs]
        estimated = [a for a in answers if a.command is not None]
        return sum(a.reachable for a in estimated) / len(estimated)

    rng = rng_for(1, "offsets")
    assert accepted(held) >= 0.85
    assert accepted(collect_offset_pairs(session, encoder, 100, rng, sideways=1.0)) >= 0.8
    assert accepted(collect_offset_pairs(session, encoder, 100, rng, sideways=3.0)) <= 0.1
    assert accepted(collect_offset_pairs(session, encoder, 100, rng, heading_deg=14.0)) <= 0.1


def session_context(session: Session) -> Any:
    from viewatlas.core.contracts import ComponentContext

    return ComponentContext(session.limits, rng_for(session.config.seed, "inverse_memory"))
