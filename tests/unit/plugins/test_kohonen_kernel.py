"""The compiled ``kohonen`` kernel gives the very answers of the array version it replaced
(``tests/kohonen_reference.py``): every test on reachability and every estimate, bit for bit,
and the same learned state, on views cast in the shipped worlds from random poses, with and
without range noise, for a half-circle and a full-circle sensor (whose bearings wrap)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from kohonen_reference import ReferenceKohonen
from viewatlas.core.config import load_config
from viewatlas.core.contracts import Code, ComponentContext, ViewEncoder
from viewatlas.core.seeding import rng_for
from viewatlas.host import PluginHost
from viewatlas.runs.session import Session
from viewatlas.runs.training import collect_offset_pairs, collect_pairs
from viewatlas.world.world import load_world
from viewatlas_plugins import kohonen
from viewatlas_plugins.kohonen import Kohonen, KohonenOptions

CASES = [
    ("paper", 0.0, 181, 180.0),
    ("paper", 0.01, 181, 180.0),
    ("blobs", 0.01, 181, 180.0),
    ("maze", 0.0, 181, 180.0),
    ("office", 0.01, 181, 180.0),
    ("paper", 0.01, 360, 360.0),
]
OPTIONS = [{}, {"robust_rounds": 0, "min_matches": 3}, {"robust_rounds": 4}]


def memories(
    world: str, noise: float, beams: int, fov: float
) -> tuple[list[tuple[Kohonen, ReferenceKohonen]], list[tuple[Code, Code]]]:
    """Fast and reference memories trained on the same pairs, and the code pairs to ask."""
    config = load_config(
        None,
        [
            "observers.use=[]",
            f"world={world}",
            f"sensor.noise_rel={noise}",
            f"sensor.beams={beams}",
            f"sensor.fov_deg={fov}",
        ],
    )
    host = PluginHost()
    session = Session(config, host, load_world(config.data["world"]))
    name = config.selected("view_encoder")[0]
    encoder: ViewEncoder = host.build(
        "view_encoder",
        name,
        config.plugin_table("view_encoder", name),
        ComponentContext(session.limits, rng_for(1, "view_encoder", name)),
    )
    train = collect_pairs(session, encoder, 300, rng_for(1, "training"))
    held = collect_pairs(session, encoder, 200, rng_for(2, "held-out"))
    moved = collect_offset_pairs(session, encoder, 100, rng_for(3, "moved"), sideways=1.0)
    context = ComponentContext(session.limits, np.random.default_rng(0))
    built = []
    for options in OPTIONS:
        fast = Kohonen(KohonenOptions(**options), context)  # type: ignore[arg-type]
        reference = ReferenceKohonen(KohonenOptions(**options), context)  # type: ignore[arg-type]
        fast.train(train)
        reference.train(train)
        built.append((fast, reference))
    codes = [p.before for p in held] + [p.after for p in held]
    draws = np.random.default_rng(len(world)).integers(0, len(codes), (200, 2))
    asked = [(p.before, p.after) for p in held + moved] + [(p.after, p.before) for p in held]
    asked += [(codes[i], codes[j]) for i, j in draws]
    return built, asked


@pytest.mark.parametrize(("world", "noise", "beams", "fov"), CASES)
def test_the_kernel_gives_the_reference_answers_bit_for_bit(
    world: str, noise: float, beams: int, fov: float
) -> None:
    if not kohonen.BLAS_BOUND:
        pytest.skip("numpy's OpenBLAS was not found: the kernel sums in its own loops")
    built, asked = memories(world, noise, beams, fov)
    differ = []
    reachable = 0
    for fast, reference in built:
        assert json.dumps(fast.state()) == json.dumps(reference.state())
        for a, b in asked:
            answers = (fast.reachable(a, b), fast.estimate(a, b))
            expected = (reference.reachable(a, b), reference.estimate(a, b))
            reachable += expected[0].reachable
            if repr(answers) != repr(expected):  # repr: bit for bit, NaN and -0.0 included
                differ.append((fast.options, answers, expected))
    assert not differ, f"{len(differ)} answers differ, the first: {differ[0]}"
    assert 0.1 * len(asked) < reachable / len(built) < 0.9 * len(asked)  # both kinds asked


def test_without_numpys_blas_the_loops_give_the_answers_up_to_rounding(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    built, asked = memories("paper", 0.01, 181, 180.0)
    fast, reference = built[0]
    monkeypatch.setattr(kohonen, "_GEMV", 0)
    monkeypatch.setattr(kohonen, "_DOT", 0)
    decided = 0
    for a, b in asked:
        got, expected = fast.reachable(a, b), reference.reachable(a, b)
        decided += got.reachable == expected.reachable
        assert (got.command is None) == (expected.command is None)
        if got.command is not None and expected.command is not None:
            assert got.command.turn == pytest.approx(expected.command.turn, rel=1e-6, abs=1e-12)
            assert got.command.move == pytest.approx(expected.command.move, rel=1e-6, abs=1e-12)
            assert got.residual == pytest.approx(expected.residual, rel=1e-6, abs=1e-12)
    assert decided >= 0.99 * len(asked)
