"""The learner's logic (paper, Fig. 2) on hand-built flows whose outcome is known in advance.

The components here are small test doubles with exact, known behaviour: a view is a place
letter and a position along a corridor; THC calls a change of letter heavy; TR reaches a view
from an RV of the same place up to 1.5 positions ahead. With them, every neighbourhood, exit,
loop closure and merge of a flow can be worked out by hand.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from places import AheadMemory, DropFirst, LetterChange, PlaceEncoder, view
from viewatlas.core.contracts import (
    Command,
)
from viewatlas.learning.atlas import Atlas, AtlasInvariantError, Link
from viewatlas.learning.learner import Learner, LearnerOptions

STEP = Command(0.0, 1.0)


def make_learner(filters: Sequence[Any] = (), **options: Any) -> Learner:
    return Learner(
        PlaceEncoder(),
        LetterChange(),
        AheadMemory(),
        filters,
        LearnerOptions(check_invariants=True, **options),
    )


def drive(learner: Learner, flow: Sequence[tuple[int, float]]) -> list[str]:
    """Feed a flow of (place, position); return the outcome of each step."""
    first, *rest = flow
    outcomes = [learner.start(view(*first)).outcome]
    outcomes += [learner.process(STEP, view(*v)).outcome for v in rest]
    return outcomes


def corridor(place: int, length: int) -> list[tuple[int, float]]:
    return [(place, float(i)) for i in range(length)]


def test_no_heavy_change_keeps_one_neighbourhood_and_adds_the_previous_view() -> None:
    learner = make_learner()
    # Positions 0, 0.5, ..., 3: RV 0 reaches up to 1.5 ahead; at 2.0 TR fails, so the
    # previous view (1.5, step 3) joins VIEWS and becomes CRV; it reaches 2.5 and 3.0.
    outcomes = drive(learner, [(0, 0.5 * i) for i in range(7)])
    assert outcomes == ["new-neighbourhood", "stay", "stay", "stay", "view-added", "stay", "stay"]
    n = learner.atlas.neighbourhood(0)
    assert len(learner.atlas) == 1 and n.views == [0, 1]
    assert [learner.atlas.views.step_of(v) for v in n.views] == [0, 3]
    assert learner.crv == 1
    # The edge keeps the three commands that led from RV 0 (step 0) to RV 1 (step 3).
    edge = learner.atlas.view_graph.edges[0, 1]
    assert edge["weight"] == 3
    assert edge["commands"] == ((STEP.turn, STEP.move),) * 3


def test_a_heavy_change_introduces_a_linked_neighbourhood() -> None:
    learner = make_learner()
    created: list[Any] = []
    links: list[Any] = []
    learner.neighbourhood_created.connect(created.append)
    learner.link_added.connect(links.append)
    outcomes = drive(learner, corridor(0, 3) + corridor(1, 3))
    assert outcomes[3] == "new-neighbourhood"
    assert [c.neighbourhood for c in created] == [0, 1]
    a, b = learner.atlas.neighbourhood(0), learner.atlas.neighbourhood(1)
    first_b = b.views[0]
    assert learner.atlas.views.step_of(first_b) == 3  # CV itself is B's only RV at first
    assert a.exits == {Link(1, first_b)}
    assert b.entrances == {Link(0, learner.atlas.views.codes.index(learner.atlas.code(1)))}
    assert links[0].source == 0 and links[0].target == 1
    assert learner.cn == 1


def test_returning_to_the_first_place_closes_the_loop_then_exits_are_followed() -> None:
    learner = make_learner()
    closed: list[Any] = []
    learner.loop_closed.connect(closed.append)
    lap = corridor(0, 3) + corridor(1, 3) + corridor(2, 3)
    outcomes = drive(learner, lap + lap + lap)
    # lap 1: A, B, C introduced; back at A: C has no exit to A, the loop closes on A's RV.
    assert outcomes[9] == "loop-closed"
    assert closed[0].neighbourhood == 0 and closed[0].previous == 2
    assert len(learner.atlas) == 3
    # lap 2 and 3 follow exits: no new neighbourhood, no new closure
    assert outcomes[10:].count("new-neighbourhood") == 0
    assert outcomes[12] == "exit" and outcomes[15] == "exit" and outcomes[18] == "exit"
    assert len(closed) == 1
    assert learner.atlas.neighbourhood(2).exits == {Link(0, 0)}


def test_a_place_learnt_twice_is_merged_by_the_loop_surgery() -> None:
    # The filter hides every candidate in the first two searches (B to C, C to A), so coming
    # back to A after C creates a duplicate A' (id 3) instead of closing the loop. Then,
    # entering B from A', the loop closes on B (A' has no exit to it), and B's entrance from A
    # shows no heavy change against A': the surgery merges A' into A.
    learner = make_learner([DropFirst(2)])
    merged: list[Any] = []
    learner.neighbourhoods_merged.connect(merged.append)
    lap = corridor(0, 3) + corridor(1, 3) + corridor(2, 3)
    outcomes = drive(learner, lap + lap)
    assert outcomes[9] == "new-neighbourhood"
    assert outcomes[12] == "loop-closed"
    assert outcomes[15] == "exit"  # B to C through the exit learnt in lap 1
    assert [(m.kept, m.removed) for m in merged] == [(0, 3)]
    atlas = learner.atlas
    assert sorted(atlas.neighbourhoods) == [0, 1, 2]
    a_views = atlas.neighbourhood(0).views
    assert [atlas.views.step_of(v) for v in a_views][:2] == [0, 1] and 9 in [
        atlas.views.step_of(v) for v in a_views
    ]
    # every reference to the deleted id now names the kept one
    assert {e.neighbourhood for e in atlas.neighbourhood(1).entrances} == {0}
    assert len(atlas.neighbourhood(1).entrances) == 2  # from A in lap 1 and from A' in lap 2
    (c_exit,) = atlas.neighbourhood(2).exits
    assert c_exit.neighbourhood == 0 and atlas.views.owner_of(c_exit.view) == 0
    assert learner.cn == 2


def test_a_frozen_lap_freezes_the_atlas_only_for_its_block() -> None:
    learner = make_learner()
    lap = corridor(0, 3) + corridor(1, 3) + corridor(2, 3)
    drive(learner, lap)
    views = len(learner.atlas.views)
    with pytest.raises(RuntimeError, match="stopped"), learner.frozen_atlas():
        assert learner.frozen
        for v in corridor(7, 3):  # a new place: it would be learnt, were the atlas not frozen
            learner.process(STEP, view(*v))
        raise RuntimeError("the lap stopped")
    assert not learner.frozen and len(learner.atlas.views) == views
    for v in corridor(7, 3):  # thawed: it learns the new place
        learner.process(STEP, view(*v))
    assert len(learner.atlas.views) > views


def test_frozen_atlas_localises_without_changing_the_model() -> None:
    learner = make_learner()
    lap = corridor(0, 3) + corridor(1, 3) + corridor(2, 3)
    drive(learner, lap + lap)
    views, neighbourhoods = len(learner.atlas.views), len(learner.atlas)
    learner.freeze()
    outcomes = [learner.process(STEP, view(*v)).outcome for v in lap]
    assert "lost" not in outcomes
    assert (len(learner.atlas.views), len(learner.atlas)) == (views, neighbourhoods)
    # a place never seen: lost, and the model is still unchanged
    assert learner.process(STEP, view(7, 0.0)).outcome == "lost"
    assert learner.crv is None and len(learner.atlas.views) == views


def test_relocalise_searches_the_whole_atlas() -> None:
    learner = make_learner()
    lap = corridor(0, 3) + corridor(1, 3) + corridor(2, 3)
    drive(learner, lap + lap)
    with pytest.raises(RuntimeError, match="frozen"):
        learner.relocalise(view(1, 1.0))
    learner.freeze()
    views = len(learner.atlas.views)
    outcome = learner.relocalise(view(1, 1.0))  # carried to the middle of place 1
    assert outcome.neighbourhood is not None and outcome.view is not None
    assert learner.atlas.code(outcome.view).symbols == "BBB"
    assert learner.code is not None and learner.code.symbols == "BBB"
    # tracking goes on from there
    assert learner.process(STEP, view(1, 2.0)).outcome != "lost"
    assert learner.relocalise(view(7, 0.0)).outcome == "lost"
    assert len(learner.atlas.views) == views


def test_state_round_trip_continues_identically() -> None:
    lap = corridor(0, 3) + corridor(1, 4) + corridor(2, 3)
    whole = make_learner()
    drive(whole, lap + lap + lap)
    first = make_learner()
    drive(first, lap + lap)
    import json

    state = json.loads(json.dumps(first.state()))
    second = make_learner()
    second.load_state(state)
    for v in lap:
        second.process(STEP, view(*v))
    assert json.dumps(second.state(), sort_keys=True) == json.dumps(whole.state(), sort_keys=True)


def test_atlas_check_catches_a_dangling_exit() -> None:
    atlas = Atlas()
    code = PlaceEncoder().encode(view(0, 0.0))
    a, _ = atlas.new_neighbourhood(code, 0)
    b, vb = atlas.new_neighbourhood(code, 1)
    atlas.link(a, 0, b, vb)
    atlas.check()
    atlas.neighbourhood(a).exits.add(Link(b, 99))
    with pytest.raises(AtlasInvariantError, match="refers to RV 99"):
        atlas.check()


@settings(max_examples=60, deadline=None)
@given(
    st.lists(
        st.tuples(st.integers(0, 4), st.integers(0, 6)).map(lambda t: (t[0], float(t[1]))),
        min_size=2,
        max_size=60,
    ),
    st.sampled_from(["previous", "previous+crv", "previous+anchor"]),
    st.booleans(),
)
def test_invariants_hold_after_every_step_of_any_flow(
    flow: list[tuple[int, float]], reference: str, deep: bool
) -> None:
    learner = make_learner([DropFirst(2)], hc_reference=reference, deep_surgery=deep)
    drive(learner, flow)  # check_invariants=True checks after every step
    learner.freeze()
    for v in flow[:5]:
        learner.process(STEP, view(*v))
    learner.atlas.check()
