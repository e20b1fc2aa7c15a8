"""Run-time contract checks at the slot boundary: what a plugin returns is checked where the
host receives it, and a wrong value ends the command with one sentence naming the plugin and
the rule (the components are in tests/broken_plugins/runtime.py)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from viewatlas.cli import main
from viewatlas.core.boundary import ContractError, Guard
from viewatlas.core.contracts import (
    Candidates,
    CommandLimits,
    ComponentContext,
    LoopFilterContext,
    View,
)
from viewatlas.host import PluginHost
from viewatlas.testing import slot_kit

RUNTIME = "broken_plugins.runtime"
LIMITS = CommandLimits.for_world(100.0, 4.0, 0.03)


@pytest.fixture(scope="module")
def host() -> PluginHost:
    return PluginHost()


def context() -> ComponentContext:
    return ComponentContext(LIMITS, np.random.default_rng(0))


def test_a_sensor_returning_the_wrong_shape_stops_render_with_one_sentence(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    args = [
        "render",
        "--out",
        str(tmp_path),
        "--quiet",
        "--set",
        f"sensor.use={RUNTIME}:ShortSensor",
    ]
    assert main(args) == 2
    err = capsys.readouterr().err.strip()
    assert err == (
        f"viewatlas: error: sensor '{RUNTIME}:ShortSensor' (plugin '{RUNTIME}') broke the Sensor "
        "contract: sense(pose): a View's ranges must be a float64 array of shape (36,), not "
        "float64 of shape (18,) (info.beams = 36)."
    )
    assert not list(tmp_path.glob("*.png"))  # stopped before any drawing


def test_a_heavy_change_test_returning_a_numpy_bool_stops_learn(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    args = ["learn", "--out", str(tmp_path), "--quiet", "--laps", "1"]
    args += ["--set", "training.pairs=60", "--set", "training.held_out=10"]
    args += ["--set", f"heavy_change.use={RUNTIME}:NumpyBoolHeavy"]
    assert main(args) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith(
        f"viewatlas: error: heavy_change '{RUNTIME}:NumpyBoolHeavy' (plugin '{RUNTIME}') broke "
        "the HeavyChangeTest contract: compare"
    )
    assert (
        err.endswith("HeavyChange.heavy must be a bool, not numpy.bool.") and err.count("\n") == 0
    )


def test_an_encoder_returning_float64_descriptors_is_stopped(host: PluginHost) -> None:
    encoder = host.build("view_encoder", f"{RUNTIME}:Float64Encoder", {}, context())
    view = slot_kit("view_encoder").views[0]
    with pytest.raises(ContractError, match=r"descriptors must be a 2-D float32 array, not "):
        encoder.encode(view)


def test_a_filter_returning_positions_out_of_order_is_stopped(host: PluginHost) -> None:
    kit = slot_kit("loop_filters")
    ctx = LoopFilterContext(LIMITS, np.random.default_rng(0))
    loop_filter = host.build("loop_filters", f"{RUNTIME}:ReversedFilter", {}, ctx)
    candidates: Candidates = kit.mixed
    with pytest.raises(ContractError, match=r"positions into the \d+ candidates in increasing"):
        loop_filter.select(kit.current(), 10_000, candidates)
    assert len(loop_filter.select(kit.current(), 10_000, candidates.take([0]))) == 1


def test_a_guard_is_the_component_for_everything_else(host: PluginHost) -> None:
    test = host.build("heavy_change", "levenshtein", {"threshold": 2.0}, context())
    assert isinstance(test, Guard)
    assert test.options.threshold == 2.0  # the component's own attribute
    kit = slot_kit("heavy_change")
    a = kit.codes[0]
    assert test.compare(a, a) == test.component.compare(a, a)
    assert not test.compare_many(a, [a, a])[1].heavy


def test_a_correct_view_passes_and_a_wrong_compass_is_named(host: PluginHost) -> None:
    from viewatlas.world.boundary import view_problem

    view = View(np.ones(4), np.linspace(-1.0, 1.0, 4), 10.0)
    assert view_problem(view, 4, False) is None
    assert "compass must be a float" in str(view_problem(view, 4, True))
    assert "shape (5,)" in str(view_problem(view, 5, False))
