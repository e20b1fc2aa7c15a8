"""The one shape of the kit: every slot check is ``check_x(impl, kit)`` with the slot's kit,
kits are made from their slot's name, and the heavy-change kit assumes no encoder's columns."""

from __future__ import annotations

import inspect
import subprocess
import sys
from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np
import pytest

from viewatlas.core.contracts import BEARING, RANGE, Code, ComponentContext, View
from viewatlas.core.hookspecs import hookimpl
from viewatlas.core.registry import Registry
from viewatlas.core.slots import SLOTS
from viewatlas.testing import (
    SLOT_CHECKS,
    ConformanceError,
    Kit,
    check_plugin,
    slot_check,
    slot_checks,
    slot_kit,
)
from viewatlas.testing.heavy_change_checks import HeavyChangeKit
from viewatlas.world.world import World
from viewatlas_plugins import levenshtein
from viewatlas_plugins.levenshtein import Levenshtein, LevenshteinOptions


@pytest.mark.parametrize("slot", SLOTS)
def test_every_check_of_a_slot_takes_the_implementation_and_the_slot_kit(slot: str) -> None:
    kit = slot_kit(slot)
    assert isinstance(kit, Kit) and kit.slot == slot
    checks = slot_checks(slot)
    assert checks, f"the {slot} slot has no checks"
    for check in checks:
        assert list(inspect.signature(check.run).parameters) == ["impl", "kit"], check.name
        assert check.name == check.run.__name__ and check.slot == slot


def test_an_unknown_slot_has_no_kit() -> None:
    with pytest.raises(ValueError, match="no slot named 'sensors'; the slots are: sensor, "):
        slot_kit("sensors")


@pytest.fixture
def own_check() -> Iterator[None]:
    """A check of one's own on the heavy-change slot, removed afterwards."""

    @slot_check("heavy_change")
    def check_heavy_change_scores_below_ten(impl: object, kit: HeavyChangeKit) -> None:
        test = kit.build(impl)
        for a in kit.codes:
            for b in kit.codes:
                if test.compare(a, b).score >= 10.0:
                    raise ConformanceError(
                        f"{a.symbols!r} against {b.symbols!r} scores 10 or more."
                    )

    yield
    SLOT_CHECKS["heavy_change"].clear()


@pytest.mark.usefixtures("own_check")
def test_a_check_of_ones_own_runs_with_the_declared_ones_and_reports_its_message() -> None:
    report = check_plugin(levenshtein)
    assert report.result("check_heavy_change_scores_below_ten").status == "passed"

    class Harsh(Levenshtein):
        def compare(self, a: Code, b: Code):  # type: ignore[no-untyped-def]
            result = super().compare(a, b)
            return type(result)(result.heavy, result.score + 10.0 * (a.symbols != b.symbols), ())

    class Plugin:
        @hookimpl
        def viewatlas_register_heavy_change(self, registry: Registry) -> None:
            registry.add("harsh", Harsh, options=LevenshteinOptions)

    result = check_plugin(Plugin()).result("check_heavy_change_scores_below_ten")
    assert result.status == "failed" and result.message.endswith("scores 10 or more.")


@dataclass(frozen=True)
class _BareOptions:
    pass


class BareEncoder:
    """An encoder of another layout: a symbol per return that ends a run of returns, with only
    the bearing and range columns."""

    Options = _BareOptions

    def __init__(self, options: _BareOptions, context: ComponentContext) -> None:
        del options, context

    def encode(self, view: View) -> Code:
        ret = np.asarray(view.ranges) < view.max_range
        ends = np.flatnonzero(ret & ~np.append(ret[1:], False))
        rows = np.zeros((ends.size, 2), dtype=np.float32)
        rows[:, BEARING] = np.asarray(view.bearings)[ends]
        rows[:, RANGE] = np.asarray(view.ranges)[ends]
        fov = float(view.bearings[-1] - view.bearings[0]) if view.beams else 0.0
        return Code("E" * ends.size, rows, fov, float(view.max_range), view.compass)


def test_the_heavy_change_kit_checks_a_test_on_the_codes_of_the_encoder_it_is_given() -> None:
    kit = HeavyChangeKit(encoder=BareEncoder, encoder_options=None)
    assert {c.descriptors.shape[1] for c in kit.codes} == {2}
    assert {s for c in kit.codes for s in c.symbols} == {"E"}
    report = check_plugin(levenshtein, kits={"heavy_change": kit})
    assert report.contract_ok, report.failed
    assert {r.subject for r in report} == {
        "viewatlas_plugins.levenshtein",
        "heavy_change:levenshtein",
    }


def test_the_heavy_change_kit_gives_fresh_codes_of_a_flow_and_of_near_and_far_blocks() -> None:
    kit = HeavyChangeKit()
    first, again = kit.codes, kit.codes
    assert first[0] is not again[0] and first[0].symbols == again[0].symbols
    assert all(c.outline is not None for c in first)  # the default encoder keeps outlines
    empty, near, far = kit.blocks
    assert empty.symbols == "" and near.symbols == far.symbols != ""
    assert float(near.descriptors[:, RANGE].max()) == pytest.approx(5.0, abs=0.5)
    assert float(far.descriptors[:, RANGE].min()) == pytest.approx(120.0, abs=1.0)
    assert len(kit.perturbed(7, seed=1)) == 7


def test_a_kit_whose_encoder_fails_on_a_sample_says_so() -> None:
    class Fails(BareEncoder):
        def encode(self, view: View) -> Code:
            if not np.isfinite(view.ranges).any():
                raise ValueError("nothing in sight")
            return super().encode(view)

    kit = HeavyChangeKit(encoder=Fails, encoder_options=None)
    with pytest.raises(ConformanceError, match=r"fails on sample view 5 \(ValueError: nothing"):
        kit.codes  # noqa: B018


def test_the_shipped_paper_views_are_those_the_ray_caster_gives(paper_world: World) -> None:
    from importlib import resources

    from viewatlas.testing.heavy_change_checks import PAPER_SAMPLES, cast_samples

    shipped = resources.files("viewatlas.testing").joinpath(PAPER_SAMPLES)
    with shipped.open("rb") as stream, np.load(stream) as arrays:
        fresh = cast_samples(paper_world)
        for name in ("flow", "nearby"):
            assert arrays[name].shape == fresh[name].shape
            np.testing.assert_allclose(arrays[name], fresh[name], rtol=1e-5)
    # a kit given the world casts the same views itself
    assert [c.symbols for c in HeavyChangeKit(world=paper_world).codes] == [
        c.symbols for c in HeavyChangeKit().codes
    ]


def test_checking_a_heavy_change_test_loads_no_ray_caster() -> None:
    code = (
        "import sys\n"
        "from viewatlas.testing import check_plugin\n"
        "assert check_plugin('levenshtein').ok\n"
        "print(sorted(m for m in ('open3d', 'matplotlib') if m in sys.modules))\n"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == "[]"
