"""The heavy-change test ``overlap``: the weighted share of each view's outline the other
leaves unexplained, on views of a synthetic room (``rooms.py``)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from rooms import ROOM, code, outline, pairs, view_code
from viewatlas.core.contracts import CommandLimits, ComponentContext, HeavyChange
from viewatlas.core.errors import ConfigError
from viewatlas_plugins.overlap import Overlap, OverlapOptions

LIMITS = CommandLimits(math.radians(10.0), 0.5)
PANEL = np.vstack([ROOM, [[1.2, -2.0, 1.2, 2.0]]])
"""The room with a 4-unit panel standing 1.2 units ahead of the origin, across the view."""


def overlap(**options: object) -> Overlap:
    return Overlap(OverlapOptions(**options), ComponentContext(LIMITS, np.random.default_rng(0)))  # type: ignore[arg-type]


def test_views_one_small_motion_apart_are_not_a_heavy_change() -> None:
    thc = overlap()
    flow = pairs(30, np.random.default_rng(7), LIMITS)
    results = [thc.compare(p.before, p.after) for p in flow]
    assert not any(r.heavy for r in results)
    assert float(np.median([r.score for r in results])) < 0.1
    noisy = pairs(20, np.random.default_rng(8), LIMITS, noise_rel=0.01)
    assert not any(thc.compare(p.before, p.after).heavy for p in noisy)


def test_a_near_wall_appearing_or_vanishing_is_a_heavy_change() -> None:
    thc = overlap()
    before = view_code(0.0, 0.0, 0.0)
    after = view_code(0.0, 0.0, 0.0, PANEL)
    appears, vanishes = thc.compare(before, after), thc.compare(after, before)
    assert appears.heavy and vanishes.heavy
    assert appears.score > 0.5 and vanishes.score > 0.5
    assert appears.prescription == ()  # this test edits no string
    # ... also when the robot moved a little meanwhile
    assert thc.compare(before, view_code(0.2, 0.0, math.radians(3.0), PANEL)).heavy


def test_near_unexplained_points_cost_more_than_far_ones() -> None:
    thc = overlap(near_range=4.0, range_power=1.0)
    walls = outline(0.0, 0.0, 0.0)
    bearings = np.radians(np.linspace(-20.0, 20.0, 12))
    scores = []
    for r in (2.0, 8.0, 16.0, 32.0):
        extra = np.column_stack([r * np.cos(bearings), r * np.sin(bearings)])
        scores.append(thc.compare(code(walls), code(np.vstack([walls, extra]))).score)
    assert scores == sorted(scores, reverse=True) and scores[0] > 2.5 * scores[-2]
    # the weight is near_range / r beyond near_range: 8 units away, half the full cost
    assert scores[1] == pytest.approx(0.5 * scores[0], rel=0.15)


def test_what_leaves_the_field_of_view_costs_nothing() -> None:
    thc = overlap()
    turned = thc.compare(view_code(0.0, 0.0, 0.0), view_code(0.0, 0.0, math.radians(9.0)))
    assert not turned.heavy and turned.score < 0.05


def test_equal_codes_are_never_a_heavy_change() -> None:
    thc = overlap()
    a = view_code(1.0, 1.0, 2.0)
    same = view_code(1.0, 1.0, 2.0)
    assert thc.compare(a, a) == HeavyChange(False, 0.0, ())
    assert thc.compare(a, same) == HeavyChange(False, 0.0, ())


def test_too_few_points_leave_every_point_unexplained() -> None:
    thc = overlap()
    a = view_code(0.0, 0.0, 0.0)
    few = code(np.asarray(a.outline)[:5])
    result = thc.compare(a, few)
    assert result.heavy and result.score > 0.5


def test_compare_many_gives_the_decisions_of_compare() -> None:
    thc = overlap()
    a = view_code(0.0, 0.0, 0.0)
    others = [view_code(0.1 * k, 0.0, 0.05 * k) for k in range(4)] + [view_code(0, 0, 0, PANEL)]
    assert thc.compare_many(a, others) == [thc.compare(a, b) for b in others]
    assert thc.compare_many(a, []) == []


def test_the_decision_is_a_threshold_on_the_score() -> None:
    before, after = view_code(0.0, 0.0, 0.0), view_code(0.0, 0.0, 0.0, PANEL)
    score = overlap().compare(before, after).score
    assert overlap(threshold=score + 0.01).compare(before, after).heavy is False
    assert overlap(threshold=score - 0.01).compare(before, after).heavy is True


def test_invalid_options_name_the_option() -> None:
    with pytest.raises(ConfigError, match="'threshold'"):
        overlap(threshold=1.0)
    with pytest.raises(ConfigError, match="'min_points'"):
        overlap(min_points=0)
    with pytest.raises(ConfigError, match="motion_commands"):
        overlap(motion_commands=0.0)


def test_a_view_with_nothing_in_sight_is_compared_when_the_encoder_keeps_outlines() -> None:
    # An encoder that keeps outlines gives a view with no return an empty outline, not None
    # (which means "this encoder keeps none" and stops the run with a ConfigError).
    from viewatlas.core.contracts import View
    from viewatlas_plugins.singular_points import SingularPoints, SingularPointsOptions

    context = ComponentContext(LIMITS, np.random.default_rng(0))
    encoder = SingularPoints(SingularPointsOptions(outline_points=96), context)
    bearings = np.linspace(-math.pi / 2, math.pi / 2, 181)
    blank = encoder.encode(View(np.full(181, np.inf), bearings, 20.0))
    assert blank.outline is not None and blank.outline.shape == (0, 2)
    wall = encoder.encode(View(np.full(181, 5.0), bearings, 20.0))
    assert overlap().compare(blank, wall).heavy
    assert overlap().compare(blank, blank) == HeavyChange(False, 0.0, ())
