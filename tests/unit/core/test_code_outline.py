"""A code's outline: ``singular-points`` keeps it with ``outline_points``, and codes, the atlas
and the learner's state carry it through ``to_dict`` / ``from_dict`` and JSON."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from rooms import cast
from viewatlas.core.contracts import Code, CommandLimits, ComponentContext, View
from viewatlas.core.errors import ConfigError
from viewatlas.learning.atlas import Atlas
from viewatlas_plugins.singular_points import SingularPoints, SingularPointsOptions

CONTEXT = ComponentContext(CommandLimits(math.radians(4.0), 3.0), np.random.default_rng(0))


def encoder(**options: object) -> SingularPoints:
    return SingularPoints(SingularPointsOptions(**options), CONTEXT)  # type: ignore[arg-type]


def room_view(heading: float = 0.0) -> View:
    bearings, ranges = cast(0.0, 0.0, heading)
    return View(ranges, bearings, 40.0, 0.5)


def coded(outline: bool) -> Code:
    points = np.array([[1.0, 0.5], [2.25, -1.0], [3.0, 0.0]], dtype=np.float32)
    return Code(
        "UDT",
        np.arange(21, dtype=np.float32).reshape(3, 7) / 7.0,
        math.pi,
        40.0,
        0.25,
        points if outline else None,
    )


@pytest.mark.parametrize("outline", [True, False], ids=["outline", "no-outline"])
def test_code_round_trips_through_to_dict_and_json(outline: bool) -> None:
    code = coded(outline)
    data = json.loads(json.dumps(code.to_dict()))
    assert ("outline" in data) is outline
    again = Code.from_dict(data)
    assert again.equals(code)
    assert again.descriptors.dtype == np.float32 and not again.descriptors.flags.writeable
    if outline:
        assert again.outline is not None and again.outline.shape == (3, 2)
        assert again.outline.dtype == np.float32 and not again.outline.flags.writeable
    else:
        assert again.outline is None


def test_an_empty_code_and_an_empty_outline_round_trip() -> None:
    empty = Code("", np.empty((0, 7), np.float32), math.pi, 40.0, None, np.empty((0, 2), "f4"))
    again = Code.from_dict(json.loads(json.dumps(empty.to_dict())))
    assert again.equals(empty) and again.outline is not None and again.outline.shape == (0, 2)


def test_the_outline_takes_part_in_equality() -> None:
    with_outline, without = coded(True), coded(False)
    assert not with_outline.equals(without) and not without.equals(with_outline)
    moved = Code(
        with_outline.symbols,
        with_outline.descriptors,
        with_outline.fov,
        with_outline.max_range,
        with_outline.compass,
        np.asarray(with_outline.outline) + np.float32(0.01),
    )
    assert not with_outline.equals(moved)


def test_an_atlas_with_outlines_round_trips() -> None:
    atlas = Atlas()
    first, second = coded(True), coded(False)
    nid, v0 = atlas.new_neighbourhood(first, 0)
    v1 = atlas.add_view(nid, second, 7)
    other, v2 = atlas.new_neighbourhood(coded(True), 9)
    atlas.link(nid, v1, other, v2)
    again = Atlas.from_dict(json.loads(json.dumps(atlas.to_dict())))
    assert again.to_dict() == atlas.to_dict()
    assert again.code(v0).equals(first) and again.code(v1).equals(second)
    assert again.code(v0).outline is not None and again.code(v1).outline is None
    assert again.views.step_of(v1) == 7 and again.views.owner_of(v2) == other


def test_singular_points_keeps_no_outline_by_default() -> None:
    assert encoder().encode(room_view()).outline is None


def test_singular_points_keeps_up_to_outline_points_returns_evenly_by_beam() -> None:
    view = room_view(0.4)
    code = encoder(outline_points=64).encode(view)
    assert code.outline is not None and code.outline.shape == (64, 2)
    assert code.outline.dtype == np.float32 and not code.outline.flags.writeable
    # the points are returns in the robot frame: their ranges and bearings are the view's
    r = np.hypot(code.outline[:, 0], code.outline[:, 1])
    b = np.arctan2(code.outline[:, 1], code.outline[:, 0])
    beam = np.searchsorted(view.bearings, b - 1e-6)
    assert np.allclose(view.bearings[beam], b, atol=1e-5)
    assert np.allclose(view.ranges[beam], r, rtol=1e-5)
    assert beam[0] == 0 and beam[-1] == len(view.bearings) - 1  # from the first return ...
    assert np.ptp(np.diff(beam)) <= 1  # ... evenly by beam
    # fewer returns than asked: all of them, never a no-return beam
    ranges = view.ranges.copy()
    ranges[::2] = math.inf
    sparse = View(ranges, view.bearings, view.max_range, view.compass)
    code = encoder(outline_points=1000).encode(sparse)
    assert code.outline is not None and len(code.outline) == np.isfinite(ranges).sum()
    # the singular points do not depend on it
    assert encoder(outline_points=64).encode(view).symbols == encoder().encode(view).symbols


@pytest.mark.parametrize("value", [-1, 1.5, True, 70_000])
def test_outline_points_must_be_a_small_integer(value: object) -> None:
    with pytest.raises(ConfigError, match="'outline_points'"):
        encoder(outline_points=value)
