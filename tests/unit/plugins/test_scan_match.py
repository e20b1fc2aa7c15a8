"""The inverse memory ``scan-match``: what it learns, its estimates and its test on reachability,
on cause-and-effect pairs of a synthetic room (``rooms.py``)."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from rooms import code, pairs, view_code
from viewatlas.core.contracts import ZERO_COMMAND, CommandLimits, CommandPair, ComponentContext
from viewatlas.core.errors import ConfigError
from viewatlas_plugins.scan_match import STATE_FORMAT, ScanMatch, ScanMatchOptions

LIMITS = CommandLimits(math.radians(10.0), 0.5)
"""Command limits of the size a recorded log's are: 10 degrees, half a metre."""


def memory(**options: object) -> ScanMatch:
    return ScanMatch(
        ScanMatchOptions(**options), ComponentContext(LIMITS, np.random.default_rng(0))
    )  # type: ignore[arg-type]


@pytest.fixture(scope="module")
def trained() -> ScanMatch:
    m = memory()
    m.train(pairs(40, np.random.default_rng(1), LIMITS))
    return m


@pytest.fixture(scope="module")
def held_out() -> list[CommandPair]:
    return pairs(40, np.random.default_rng(2), LIMITS)


def test_training_learns_a_tolerance_that_grows_with_range_noise() -> None:
    learnt = []
    for noise in (0.0, 0.01, 0.03):
        m = memory()
        assert not m.trained
        m.train(pairs(30, np.random.default_rng(3), LIMITS, noise_rel=noise))
        assert m.trained and m.trained_pairs == 30
        learnt.append(m.inlier_distance)
    assert learnt[0] < learnt[1] < learnt[2]
    assert learnt[0] >= ScanMatchOptions().min_inlier_distance


def test_training_without_outlines_says_what_to_set() -> None:
    bare = code(None)
    m = memory()
    with pytest.raises(ConfigError, match="outline_points"):
        m.train([CommandPair(bare, ZERO_COMMAND, bare)])
    assert not m.trained


def test_estimates_of_held_out_pairs_are_close_to_the_executed_commands(
    trained: ScanMatch, held_out: list[CommandPair]
) -> None:
    estimates = [trained.estimate(p.before, p.after) for p in held_out]
    assert all(e is not None for e in estimates)
    turn = [e.turn - p.command.turn for e, p in zip(estimates, held_out, strict=True) if e]
    move = [e.move - p.command.move for e, p in zip(estimates, held_out, strict=True) if e]
    # the limit is 10 degrees; 64 resampled points fit within about a degree or two
    assert math.degrees(float(np.median(np.abs(turn)))) < 1.5
    assert math.degrees(float(np.sqrt(np.mean(np.square(turn))))) < 2.0
    assert float(np.sqrt(np.mean(np.square(move)))) < 0.2 * LIMITS.max_move


def test_a_view_is_reached_from_itself_and_an_equal_copy_by_no_motion(trained: ScanMatch) -> None:
    a = view_code(0.0, 0.0, 0.4)
    copy = view_code(0.0, 0.0, 0.4)
    assert copy is not a and copy.equals(a)
    for other in (a, copy):
        assert trained.estimate(a, other) == ZERO_COMMAND
        answer = trained.reachable(a, other)
        assert answer.reachable and answer.command == ZERO_COMMAND
        assert answer.matched == len(a.outline)  # type: ignore[arg-type]


def test_tr_accepts_one_command_pairs(trained: ScanMatch, held_out: list[CommandPair]) -> None:
    answers = [trained.reachable(p.before, p.after) for p in held_out]
    assert np.mean([a.reachable for a in answers]) >= 0.9
    good = [a for a in answers if a.reachable]
    assert all(a.command is not None and a.matched >= 12 for a in good)
    assert all(abs(a.sideways) <= 0.5 * LIMITS.max_move for a in good)


def test_tr_refuses_a_pair_turned_beyond_the_limits(trained: ScanMatch) -> None:
    beyond = pairs(40, np.random.default_rng(4), LIMITS, extra_turn=math.radians(25.0))
    assert np.mean([trained.reachable(p.before, p.after).reachable for p in beyond]) <= 0.2


def test_tr_refuses_a_move_twice_the_limit(trained: ScanMatch) -> None:
    a = view_code(0.0, 0.0, 0.0)
    far = view_code(2.0 * LIMITS.max_move, 0.0, 0.0)
    answer = trained.reachable(a, far)
    assert not answer.reachable
    near = view_code(0.5 * LIMITS.max_move, 0.0, 0.0)
    close = trained.reachable(a, near)
    assert close.reachable and close.command is not None
    assert 0.0 < close.command.move < LIMITS.max_move


def test_tr_refuses_a_pair_moved_sideways(trained: ScanMatch) -> None:
    aside = pairs(30, np.random.default_rng(5), LIMITS, sideways=1.5 * LIMITS.max_move)
    answers = [trained.reachable(p.before, p.after) for p in aside]
    assert np.mean([a.reachable for a in answers]) <= 0.1
    # the fits do see the sideways step
    sideways = [abs(a.sideways) for a in answers if a.command is not None]
    assert float(np.median(sideways)) > 0.5 * LIMITS.max_move


def test_no_outline_no_estimate(trained: ScanMatch) -> None:
    a = view_code(0.0, 0.0, 0.0)
    sparse = code(np.asarray(a.outline)[:5])
    assert trained.estimate(a, code(None)) is None
    assert trained.estimate(a, sparse) is None  # fewer than min_points
    answer = trained.reachable(a, sparse)
    assert not answer.reachable and answer.command is None and answer.matched == 0


def test_state_round_trips_through_json(trained: ScanMatch, held_out: list[CommandPair]) -> None:
    state = json.loads(json.dumps(trained.state()))
    assert state["format"] == STATE_FORMAT
    loaded = memory()
    loaded.load_state(state)
    assert loaded.trained and loaded.inlier_distance == trained.inlier_distance
    for p in held_out[:10]:
        assert loaded.estimate(p.before, p.after) == trained.estimate(p.before, p.after)
        assert loaded.reachable(p.before, p.after) == trained.reachable(p.before, p.after)
    with pytest.raises(ValueError, match="not a scan-match memory state"):
        loaded.load_state({"format": "viewatlas-kohonen-1"})
    with pytest.raises(ValueError, match="inlier_distance"):
        loaded.load_state({**state, "inlier_distance": -1.0})


def test_invalid_options_name_the_option() -> None:
    with pytest.raises(ConfigError, match="'min_overlap'"):
        memory(min_overlap=1.5)
    with pytest.raises(ConfigError, match="'iterations'"):
        memory(iterations=0)
