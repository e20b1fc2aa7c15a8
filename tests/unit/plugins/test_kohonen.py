"""The inverse memory ``kohonen`` on exact geometry (``docs/memory.md``), its test on
reachability, its model state, and the kit's memory checks (passing the default, rejecting each
broken memory of tests/broken_plugins with its message)."""

from __future__ import annotations

import dataclasses
import importlib
import inspect
import json
import math
import subprocess
import sys

import numpy as np
import pytest

import viewatlas.testing.memory_checks as memory_checks
from viewatlas.core.contracts import (
    ZERO_COMMAND,
    Code,
    Command,
    CommandPair,
    ComponentContext,
    Reachability,
)
from viewatlas.core.errors import ConfigError, UserError
from viewatlas.host import PluginHost
from viewatlas.testing import ConformanceError, check_plugin, registered_implementations
from viewatlas.testing.building import KIT_LIMITS
from viewatlas.testing.checks import slot_checks
from viewatlas.testing.memory_checks import LandmarkField, MemoryKit, exact_pairs
from viewatlas_plugins import kohonen
from viewatlas_plugins.kohonen import Kohonen, KohonenOptions

FIELD = LandmarkField.random(np.random.default_rng(7))
KIT = MemoryKit()
MAX_MOVE = KIT_LIMITS.max_move


def memory(**options: object) -> Kohonen:
    return Kohonen(
        KohonenOptions(**options), ComponentContext(KIT_LIMITS, np.random.default_rng(0))
    )  # type: ignore[arg-type]


def pairs(
    count: int, seed: int, *, heading_offset_deg: float = 0.0, sideways: float = 0.0
) -> list[CommandPair]:
    rng = np.random.default_rng(seed)
    return exact_pairs(
        count, rng, field=FIELD, heading_offset_deg=heading_offset_deg, sideways=sideways
    )


def rms(values: list[float]) -> float:
    return math.sqrt(float(np.mean(np.square(values))))


@pytest.fixture(scope="module")
def trained() -> Kohonen:
    m = memory()
    m.train(pairs(600, 1))
    return m


def errors(m: Kohonen, held: list[CommandPair]) -> tuple[float, float, int]:
    """RMS turn error (degrees), RMS move error (fraction of the largest move), no estimates."""
    turn: list[float] = []
    move: list[float] = []
    for p in held:
        e = m.estimate(p.before, p.after)
        if e is not None:
            turn.append(e.turn - p.command.turn)
            move.append(e.move - p.command.move)
    return math.degrees(rms(turn)), rms(move) / MAX_MOVE, len(held) - len(turn)


def noisy(pair: CommandPair, rng: np.random.Generator, rel: float) -> CommandPair:
    """The pair with 1-beam bearing jitter and relative range noise on both codes."""

    def jitter(code: Code) -> Code:
        d = code.descriptors.astype(np.float64)
        d[:, 0] += rng.normal(0.0, math.radians(0.5), len(code))
        d[:, 1] *= 1.0 + rng.normal(0.0, rel, len(code))
        return Code(code.symbols, d.astype(np.float32), code.fov, code.max_range)

    return CommandPair(jitter(pair.before), pair.command, jitter(pair.after))


# -- estimating ------------------------------------------------------------------------------


def test_estimates_on_held_out_exact_geometry_are_close_to_the_executed_commands(
    trained: Kohonen,
) -> None:
    turn, move, missing = errors(trained, pairs(200, 2))
    assert missing == 0
    assert turn < 0.15
    assert move < 0.03


def test_a_view_against_itself_or_an_equal_view_is_the_zero_command(trained: Kohonen) -> None:
    for p in pairs(20, 3):
        assert trained.estimate(p.before, p.before) == ZERO_COMMAND
        # Another compass reading makes the codes unequal: the memory's own inversion runs.
        other = Code(p.before.symbols, p.before.descriptors.copy(), p.before.fov, 100.0, 1.0)
        estimate = trained.estimate(p.before, other)
        assert estimate is not None
        assert abs(estimate.turn) < 1e-12 and abs(estimate.move) < 1e-12
        answer = trained.reachable(p.before, other)
        assert answer.reachable and answer.residual < 1e-6


def test_the_memory_learns_the_command_from_the_pairs_not_from_geometry() -> None:
    # A robot whose odometry reports half the move and the turn the other way: the memory
    # must learn that convention from its pairs, as an associative memory does.
    relabel = [
        CommandPair(p.before, Command(-p.command.turn, 0.5 * p.command.move), p.after)
        for p in pairs(500, 4)
    ]
    m = memory()
    m.train(relabel)
    for p in pairs(40, 5):
        e = m.estimate(p.before, p.after)
        assert e is not None
        assert e.turn == pytest.approx(-p.command.turn, abs=math.radians(0.3))
        assert e.move == pytest.approx(0.5 * p.command.move, abs=0.1)


def test_an_untrained_memory_has_no_estimate_but_a_view_reaches_itself() -> None:
    m = memory()
    p = pairs(1, 6)[0]
    assert m.estimate(p.before, p.after) is None
    assert m.reachable(p.before, p.after) == Reachability(False, None)
    assert m.reachable(p.before, p.before).reachable


def test_estimates_stay_inside_the_command_limits(trained: Kohonen) -> None:
    for p in pairs(60, 8, heading_offset_deg=9.0):
        e = trained.estimate(p.before, p.after)
        if e is not None:
            assert KIT_LIMITS.contains(e)


def test_too_few_shared_objects_give_no_estimate(trained: Kohonen) -> None:
    p = pairs(1, 9)[0]
    one = Code(p.before.symbols[:1], p.before.descriptors[:1].copy(), math.pi, 100.0)
    assert trained.estimate(one, p.after) is None
    empty = Code("", np.empty((0, 2), dtype=np.float32), math.pi, 100.0)
    assert trained.estimate(empty, p.after) is None
    assert trained.reachable(p.before, empty) == Reachability(False, None)
    # Objects of another symbol never match, wherever they are.
    other = Code("X" * len(p.after), p.after.descriptors.copy(), math.pi, 100.0)
    assert trained.estimate(p.before, other) is None


def test_a_wrong_extra_object_does_not_spoil_the_estimate(trained: Kohonen) -> None:
    bad_turn: list[float] = []
    for p in pairs(60, 10):
        d = p.after.descriptors.astype(np.float64)
        # A spurious object of the first object's symbol, 2 degrees beside it and 1 unit nearer.
        extra = d[0] + np.array([math.radians(2.0), -1.0])
        rows = np.vstack([d, extra])
        symbols = p.after.symbols + p.after.symbols[0]
        order = np.argsort(rows[:, 0], kind="stable")
        spoiled = Code(
            "".join(symbols[i] for i in order), rows[order].astype(np.float32), math.pi, 100.0
        )
        e = trained.estimate(p.before, spoiled)
        assert e is not None
        bad_turn.append(e.turn - p.command.turn)
    assert math.degrees(math.sqrt(float(np.mean(np.square(bad_turn))))) < 0.3


def test_a_full_circle_view_matches_objects_across_the_back() -> None:
    field = dataclasses.replace(FIELD, fov=2.0 * math.pi)
    train = exact_pairs(400, np.random.default_rng(11), field=field)
    m = memory()
    m.train(train)
    held = exact_pairs(80, np.random.default_rng(12), field=field)
    behind = [p for p in held if np.any(np.abs(p.before.bearings) > math.radians(175.0))]
    assert behind
    turn, move, missing = errors(m, held)
    assert missing == 0 and turn < 0.15 and move < 0.03


def test_noise_weighs_objects_by_what_the_memory_learned_of_their_scatter() -> None:
    rng = np.random.default_rng(13)
    m = memory()
    m.train([noisy(p, rng, 0.01) for p in pairs(600, 14)])
    turn, move, _ = errors(m, [noisy(p, rng, 0.01) for p in pairs(200, 15)])
    assert turn < 0.5 and move < 0.12


# -- the test on reachability ----------------------------------------------------------------


def acceptance(m: Kohonen, held: list[CommandPair]) -> float:
    return float(np.mean([m.reachable(p.before, p.after).reachable for p in held]))


def test_tr_accepts_one_command_pairs_and_small_sideways_offsets(trained: Kohonen) -> None:
    assert acceptance(trained, pairs(100, 16)) >= 0.95
    assert acceptance(trained, pairs(100, 17, sideways=1.0)) >= 0.9


def test_tr_is_strict_on_heading_and_on_large_sideways_offsets(trained: Kohonen) -> None:
    assert acceptance(trained, pairs(100, 18, heading_offset_deg=14.0)) <= 0.05
    assert acceptance(trained, pairs(100, 19, sideways=3.0)) <= 0.05


def test_tr_answers_carry_the_estimate_residual_and_matches(trained: Kohonen) -> None:
    p = pairs(1, 20)[0]
    answer = trained.reachable(p.before, p.after)
    assert answer.reachable
    assert answer.command is not None
    assert answer.command.turn == pytest.approx(p.command.turn, abs=math.radians(0.3))
    assert 0.0 <= answer.residual <= trained.options.residual_threshold
    assert 2 <= answer.matched <= len(p.before)


def test_tr_tolerance_does_not_loosen_when_the_data_are_noisy() -> None:
    rng = np.random.default_rng(21)
    m = memory()
    m.train([noisy(p, rng, 0.02) for p in pairs(600, 22)])
    side3 = [noisy(p, rng, 0.02) for p in pairs(100, 23, sideways=3.0)]
    off = [noisy(p, rng, 0.02) for p in pairs(100, 24, heading_offset_deg=14.0)]
    assert acceptance(m, side3) <= 0.1
    assert acceptance(m, off) <= 0.05
    # A threshold tighter than the noise rejects true pairs: it is not rescaled by the noise.
    strict = memory(residual_threshold=0.002)
    strict.train([noisy(p, rng, 0.02) for p in pairs(600, 25)])
    assert acceptance(strict, [noisy(p, rng, 0.02) for p in pairs(100, 26)]) <= 0.1


# -- state, options, registration -------------------------------------------------------------


def test_state_round_trips_through_json_to_the_same_answers(trained: Kohonen) -> None:
    text = json.dumps(trained.state())
    loaded = memory()
    loaded.load_state(json.loads(text))
    for p in pairs(30, 27):
        assert loaded.estimate(p.before, p.after) == trained.estimate(p.before, p.after)
        assert loaded.reachable(p.before, p.after) == trained.reachable(p.before, p.after)


def test_training_twice_on_the_same_pairs_learns_the_same() -> None:
    train = pairs(300, 28)
    a, b = memory(), memory()
    a.train(train)
    b.train(list(reversed(train)))
    assert json.dumps(a.state()) == json.dumps(b.state()) or np.allclose(
        a.state()["memory"], b.state()["memory"], rtol=1e-9, atol=1e-12
    )


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"format": 99}, r"has format 99; this version reads 1"),
        ({"memory": [[1.0]]}, r"has arrays of shapes \(1, 1\)"),
        ({"max_move": 6.0}, r"was learned for command limits .*max_move 6"),
        ({"range_bins": [1.0, 2.0]}, r"has range_bins \[1.0, 2.0\], which differ"),
        ({"sigma": "oops"}, r"is incomplete or malformed"),
    ],
)
def test_loading_a_state_that_does_not_fit_says_why(
    trained: Kohonen, change: dict[str, object], message: str
) -> None:
    state = {**trained.state(), **change}
    fresh = memory()
    with pytest.raises(UserError, match=message):
        fresh.load_state(state)
    with pytest.raises(UserError, match="incomplete or malformed"):
        fresh.load_state({"format": 1})


@pytest.mark.parametrize(
    ("option", "value"),
    [
        ("range_bins", (2.0, 1.0)),
        ("range_bins", (1.0,)),
        ("min_matches", 1),
        ("residual_threshold", 0.0),
        ("sideways_tolerance", -1.0),
        ("min_match_fraction", 1.5),
        ("robust_rounds", -1),
        ("ridge", float("nan")),
    ],
)
def test_an_invalid_option_is_a_config_error_naming_it(option: str, value: object) -> None:
    with pytest.raises(ConfigError, match=rf"inverse_memory 'kohonen': option '{option}'"):
        memory(**{option: value})


def test_the_host_builds_kohonen_from_a_config_table() -> None:
    host = PluginHost()
    impl = host.implementation("inverse_memory", "kohonen")
    assert "deterministic" in impl.capabilities
    context = ComponentContext(KIT_LIMITS, np.random.default_rng(0))
    built = host.build("inverse_memory", "kohonen", {"residual_threshold": 0.05}, context)
    built = built.component  # the host hands it out behind the slot's contract guard
    assert isinstance(built, Kohonen)
    assert built.options.residual_threshold == 0.05
    with pytest.raises(ConfigError, match="unknown option 'threshold'"):
        host.build("inverse_memory", "kohonen", {"threshold": 0.05}, context)


def test_the_memory_stays_on_the_learning_side_of_the_firewall() -> None:
    code = (
        "POSE_SIDE = tuple('viewatlas.' + p for p in ('world', 'truth', 'runs', 'drawing'))\n"
        "import sys\n"
        "import viewatlas_plugins.kohonen\n"
        "print(sorted(m for m in sys.modules if m.startswith(POSE_SIDE)))\n"
    )
    proc = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=60, check=True
    )
    assert proc.stdout.strip() == "[]"


# -- the kit ---------------------------------------------------------------------------------


def test_the_kit_passes_kohonen() -> None:
    report = check_plugin(kohonen)
    assert report.ok, report.failed
    names = {r.check for r in report.passed}
    assert {c.name for c in slot_checks("inverse_memory")} <= names


# module of tests/broken_plugins -> {the check that must fail: a pattern of the message}
BROKEN: dict[str, tuple[str, str]] = {
    "memory_unseeded": (
        "check_memory_deterministic",
        r"two memories built with seed 0 and trained on the same pairs estimate differently on "
        r"held-out pair \d+: .*draw every random number from context.rng",
    ),
    "memory_biased": (
        "check_memory_zero_command",
        r"the estimate of held-out code 0 \(\d+ objects\) against itself is \(turn 0.114592 "
        r"deg, move 0.03\), not the zero command",
    ),
    "memory_blind": (
        "check_memory_held_out_accuracy",
        r"on the kit's held-out exact pairs the RMS errors are [\d.]+ deg of turn and [\d.]+ of "
        r"the largest move \(at most 1.0 deg and 0.25\)",
    ),
    "memory_lossy_state": (
        "check_memory_state_round_trip",
        r"after state\(\), json.dumps, json.loads and load_state\(\) the memory estimates "
        r"held-out pair \d+ as .* instead of .*; state\(\) must hold all that was learned",
    ),
    "memory_numpy_state": (
        "check_memory_state_round_trip",
        r"state\(\) is not JSON-compatible \(Object of type ndarray is not JSON serializable\)",
    ),
    "memory_shuffles": (
        "check_memory_does_not_mutate",
        r"train\(\) reordered or changed the list of pairs it was given",
    ),
    "memory_lax_tr": (
        "check_memory_reachability",
        r"the test on reachability accepts \d+% of the kit's pairs turned 20 deg beyond one "
        r"command \(at most 20%\)",
    ),
    "memory_strict_tr": (
        "check_memory_reachability",
        r"the test on reachability accepts only \d+% of the kit's held-out one-command pairs "
        r"\(at least 50%\)",
    ),
}


@pytest.mark.parametrize("module", sorted(BROKEN))
def test_each_broken_memory_fails_its_check_with_the_message(module: str) -> None:
    (impl,) = list(
        registered_implementations(importlib.import_module(f"broken_plugins.{module}"))[
            "inverse_memory"
        ]
    )
    check, pattern = BROKEN[module]
    with pytest.raises(ConformanceError, match=pattern):
        getattr(memory_checks, check)(impl, KIT)


def test_the_kit_report_fails_only_the_broken_check() -> None:
    report = check_plugin(importlib.import_module("broken_plugins.memory_shuffles"))
    assert [r.check for r in report.failed] == ["check_memory_does_not_mutate"]
    assert len(report.passed) == len(slot_checks("inverse_memory")) - 1 + 2


def test_plain_checks_take_a_bare_factory_with_its_options() -> None:
    memory_checks.check_memory_zero_command(Kohonen, MemoryKit(KohonenOptions(robust_rounds=0)))
    with pytest.raises(ConformanceError, match="unknown option 'min_match'"):
        memory_checks.check_memory_builds(Kohonen, MemoryKit({"min_match": 3}))
    with pytest.raises(ConformanceError, match="does not build: factory"):
        memory_checks.check_memory_builds(Kohonen, MemoryKit(KohonenOptions(min_matches=0)))


def test_the_kit_gives_the_same_pairs_as_fresh_copies_every_time() -> None:
    first, second = KIT.training, KIT.training
    assert len(first) == memory_checks.TRAINING_PAIRS
    assert first is not second and first[0] is not second[0]
    assert first[0].before is not second[0].before
    assert all(
        a.before.equals(b.before) and a.command == b.command and a.after.equals(b.after)
        for a, b in zip(first, second, strict=True)
    )
    np.random.default_rng(0).shuffle(first)  # what memory_shuffles does to the list it is given
    assert all(a.before.equals(b.before) for a, b in zip(KIT.training, second, strict=True))
    assert not any(p.before.equals(q.before) for p in KIT.held_out[:5] for q in second[:5])


def test_every_memory_check_is_documented_and_registered() -> None:
    names = [c.name for c in slot_checks("inverse_memory")]
    public = [
        n
        for n, f in inspect.getmembers(memory_checks, inspect.isfunction)
        if n.startswith("check_") and f.__module__ == memory_checks.__name__
    ]
    assert sorted(names) == sorted(public)
    assert all(getattr(memory_checks, n).__doc__ for n in names)
