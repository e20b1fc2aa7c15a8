"""The learner's loop-closure options: ``closure_search``, ``closure_confirm`` (with
``confirm_tolerance`` and ``confirm_spacing``), ``closure_max_turn_deg``, ``merge_max_score``
and the ``closure_tested`` signal.

Two kinds of test:

- **Real components on a synthetic room.** The recorded-log components (encoder
  ``singular-points`` keeping the outline, THC ``overlap``, memory ``scan-match``, filter
  ``signature``) drive a learner along views ray cast in a small rectilinear room with boxes:
  out along a line, turn round, back, turn round at the start and out again, so that the last
  stretch revisits the start area seen the same way. The true poses judge the closures.
- **Test doubles whose answers are worked out by hand**, for the confirmation and the merge
  limit: a code carries the place's letter and where the view stands in the place (its
  "apparent" pose); TR reaches a view of the same letter by the motion between the two.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from numpy.typing import NDArray

from places import DropFirst
from rooms import cast
from viewatlas.core.contracts import (
    Code,
    Command,
    CommandLimits,
    CommandPair,
    ComponentContext,
    HeavyChange,
    LoopFilterContext,
    Reachability,
    View,
)
from viewatlas.core.errors import ConfigError
from viewatlas.learning.events import ClosureTested, LoopClosed, NeighbourhoodsMerged
from viewatlas.learning.learner import Learner, LearnerOptions, PendingClosure, StepOutcome
from viewatlas_plugins.overlap import Overlap, OverlapOptions
from viewatlas_plugins.scan_match import ScanMatch, ScanMatchOptions
from viewatlas_plugins.signature import Signature, SignatureOptions
from viewatlas_plugins.singular_points import SingularPoints, SingularPointsOptions

# -- a synthetic room, ray cast -------------------------------------------------------------

LIMITS = CommandLimits(math.radians(20.0), 0.5)
"""The command limits of a recorded log (``laser-logs``' floor): 20 degrees, half a metre."""

ROOM = [(0, 0), (12, 0), (12, 5), (10, 5), (10, 8), (3, 8), (3, 6), (0, 6)]
"""The room's corners: a 12 x 8 rectangle with two corners cut."""
BOXES = [(6.0, 3.5, 7.0, 4.5), (11.0, 0.6, 11.4, 1.0)]
"""Two boxes, ``x0, y0, x1, y1``: one in the middle, a small one in a far corner, so that the
corners the robot turns round in do not look alike."""

BEARINGS = np.linspace(-math.pi / 2.0, math.pi / 2.0, 181)
"""181 beams over 180 degrees."""
MAX_RANGE = 40.0


def _walls() -> NDArray[np.float64]:
    """Every wall as a segment ``x0, y0, x1, y1``: the room's outline, then the boxes'."""
    boxes = [[(x0, y0), (x1, y0), (x1, y1), (x0, y1)] for x0, y0, x1, y1 in BOXES]
    segments = []
    for polygon in (ROOM, *boxes):
        for i, (ax, ay) in enumerate(polygon):
            bx, by = polygon[(i + 1) % len(polygon)]
            segments.append((ax, ay, bx, by))
    return np.array(segments, dtype=np.float64)


WALLS = _walls()


def ranges(x: float, y: float, heading: float) -> NDArray[np.float64]:
    """The range along every beam from a pose to the nearest wall (``inf``: none in range)."""
    return cast(x, y, heading, WALLS, beams=len(BEARINGS), max_range=MAX_RANGE)[1]


def room_view(pose: tuple[float, float, float]) -> View:
    return View(ranges(*pose), BEARINGS.copy(), MAX_RANGE)


START = (2.0, 2.0, 0.0)
OUT = 24
"""Commands of each straight stretch out and back."""
AHEAD = Command(0.0, 0.35)


def turn_round(move: float) -> list[Command]:
    """Half a turn to the left, on a small arc (a move of ``move`` after each 18 degrees)."""
    return [Command(math.radians(18.0), move)] * 10


COMMANDS = (
    [AHEAD] * OUT
    + turn_round(0.1)  # at the far end
    + [AHEAD] * OUT  # back along the same line, seeing the other half of the room
    + turn_round(0.08)  # at the start, on a slightly smaller arc: near the start, not on it
    + [AHEAD] * 12  # out again: the start area seen the same way as at first
)
BACK_HOME = 2 * OUT + 10
"""The step at which the robot has come back to the start and begins to turn round there."""


def poses() -> list[tuple[float, float, float]]:
    """The true pose at every step: each command turns, then moves ahead."""
    x, y, h = START
    out = [(x, y, h)]
    for c in COMMANDS:
        h += c.turn
        x, y = x + c.move * math.cos(h), y + c.move * math.sin(h)
        out.append((x, y, h))
    return out


POSES = poses()


def same_place(a: int, b: int) -> bool:
    """The supervisor: the robot's poses at steps ``a`` and ``b`` are within 1 m and 30 deg."""
    (xa, ya, ha), (xb, yb, hb) = POSES[a], POSES[b]
    turn = abs((hb - ha + math.pi) % (2.0 * math.pi) - math.pi)
    return math.hypot(xb - xa, yb - ya) <= 1.0 and turn <= math.radians(30.0)


# -- the learner of the recorded-log components, and a run of it ------------------------------


@dataclass
class Components:
    encoder: SingularPoints
    heavy_change: Overlap
    anchor_test: Overlap
    memory: ScanMatch
    codes: list[Code]


def build_components() -> Components:
    """The components, the codes of the route's views, and the memory trained on its pairs."""

    def context() -> ComponentContext:
        return ComponentContext(LIMITS, np.random.default_rng(0))

    encoder = SingularPoints(SingularPointsOptions(outline_points=96), context())
    codes = [encoder.encode(room_view(p)) for p in POSES]
    memory = ScanMatch(
        ScanMatchOptions(sideways_fraction=1.0), ComponentContext(LIMITS, np.random.default_rng(0))
    )
    memory.train([CommandPair(codes[k], c, codes[k + 1]) for k, c in enumerate(COMMANDS)])
    return Components(
        encoder,
        Overlap(OverlapOptions(), context()),
        # as laser-logs' [heavy_change.anchor]: CV against CN's first RV, a few metres apart
        Overlap(OverlapOptions(motion_commands=6.0, turn_step_deg=20.0), context()),
        memory,
        codes,
    )


@pytest.fixture(scope="module")
def components() -> Components:
    return build_components()


RECORDED = {"closure_max_score": 0.06, "merge_max_score": 0.06, "closure_max_turn_deg": 20.0}
"""The learner options of ``laser-logs`` that do not depend on the test."""


@dataclass
class Run:
    learner: Learner
    outcomes: list[StepOutcome]
    closed: list[LoopClosed] = field(default_factory=list)
    tested: list[ClosureTested] = field(default_factory=list)

    @property
    def accepted(self) -> list[ClosureTested]:
        return [t for t in self.tested if t.accepted]

    def step_of(self, view: int) -> int:
        return self.learner.atlas.views.step_of(view)


_runs: dict[tuple[tuple[str, Any], ...], Run] = {}


def run(components: Components, **options: Any) -> Run:
    """Drive a learner with the options of ``laser-logs`` and ``options`` over the room's
    route; runs are kept, by their options, for the tests that look at the same one."""
    key = tuple(sorted(options.items()))
    if key in _runs:
        return _runs[key]
    c = components
    signature = Signature(SignatureOptions(), LoopFilterContext(LIMITS, np.random.default_rng(0)))
    learner = Learner(
        c.encoder,
        c.heavy_change,
        c.memory,
        [signature],
        LearnerOptions(check_invariants=True, **{**RECORDED, **options}),
        c.anchor_test,
        LIMITS,
    )
    result = Run(learner, [])
    learner.loop_closed.connect(result.closed.append)
    learner.closure_tested.connect(result.tested.append)
    result.outcomes.append(learner.start(room_view(POSES[0])))
    for command, code in zip(COMMANDS, c.codes[1:], strict=True):
        result.outcomes.append(learner.process_code(command, code))
    _runs[key] = result
    return result


# -- closure_search ---------------------------------------------------------------------------


def test_the_route_revisits_the_start_seen_the_same_way() -> None:
    # the premise of the tests below: the last stretch passes the start area again
    assert any(same_place(k, j) for k in range(BACK_HOME + 10, len(POSES)) for j in range(5))
    assert not any(same_place(k, j) for k in range(OUT + 10, BACK_HOME) for j in range(5))


def test_new_view_search_closes_the_loop_on_the_way_back(components: Components) -> None:
    paper = run(components)
    new_view = run(components, closure_search="new-view")
    home = [e for e in new_view.closed if e.step >= BACK_HOME]
    assert home, "no loop closure on the way back with closure_search = 'new-view'"
    # every closure claims the place the robot really is at
    for r in (paper, new_view):
        for e in r.closed:
            assert same_place(e.step, r.step_of(e.view)), (e, POSES[e.step])
    # the paper's search runs only after a heavy change; "new-view" also when VIEWS grows
    # without one, which is where it finds a closure the paper's search does not look for
    assert all(paper.outcomes[e.step].heavy_change for e in paper.closed)
    assert any(not new_view.outcomes[e.step].heavy_change for e in new_view.closed)
    assert all(paper.outcomes[t.step].heavy_change for t in paper.tested)
    assert any(not new_view.outcomes[t.step].heavy_change for t in new_view.tested)
    # it searches at every step the paper does, so it never closes the loop later
    if paper.closed:
        assert new_view.closed[0].step <= paper.closed[0].step


def test_closure_tested_reports_every_candidate_and_accepts_the_one_closed(
    components: Components,
) -> None:
    r = run(components, closure_search="new-view")
    assert r.tested and any(not t.accepted for t in r.tested)
    # without confirmation, the accepted candidate is the closure, at the same step
    assert [(t.step, t.view, t.neighbourhood) for t in r.accepted] == [
        (e.step, e.view, e.neighbourhood) for e in r.closed
    ]
    for step in sorted({t.step for t in r.tested}):
        tried = [t for t in r.tested if t.step == step]
        # best score first, within closure_max_score, none of them in CN before the step
        scores = [t.score for t in tried]
        assert scores == sorted(scores) and max(scores) <= RECORDED["closure_max_score"]
        assert all(t.neighbourhood != r.outcomes[step - 1].neighbourhood for t in tried)
        # the search stops at the first accepted candidate
        assert not any(t.accepted for t in tried[:-1])
        for t in tried:
            if t.accepted:
                assert t.reachable and t.matched >= LearnerOptions().closure_min_matches


def test_an_unknown_closure_search_is_a_config_error() -> None:
    assert LearnerOptions().closure_search == "heavy-change"
    with pytest.raises(ConfigError, match="closure_search must be one of heavy-change, new-view"):
        LearnerOptions(closure_search="always")


# -- closure_max_turn_deg ---------------------------------------------------------------------


def test_no_closure_is_accepted_with_a_zero_turn_limit(components: Components) -> None:
    r = run(components, closure_search="new-view", closure_max_turn_deg=0.0)
    assert r.closed == [] and r.accepted == []
    assert all(o.outcome != "loop-closed" for o in r.outcomes)
    # candidates were still tried, and TR reached some of them on enough points: only the
    # turn limit refused them
    least = LearnerOptions().closure_min_matches
    assert any(t.reachable and t.matched >= least for t in r.tested)


# -- closure_confirm --------------------------------------------------------------------------


def test_a_confirmed_closure_comes_after_the_views_that_confirm_it(
    components: Components,
) -> None:
    r = run(components, closure_search="new-view", closure_confirm=2)
    assert r.closed, "no closure confirmed"
    for e in r.closed:
        assert same_place(e.step, r.step_of(e.view))
        # a candidate was accepted at least two views earlier: two views confirmed it
        assert any(t.step <= e.step - 2 for t in r.accepted), (e, r.accepted)
    # without confirmation the same route closes the loop at the step the candidate is found
    at_once = run(components, closure_search="new-view")
    assert at_once.closed and at_once.closed[0].step < r.closed[0].step
    assert {(t.step, t.view) for t in at_once.accepted} == {
        (e.step, e.view) for e in at_once.closed
    }


def test_closure_confirm_needs_the_command_limits(components: Components) -> None:
    c = components
    options = LearnerOptions(closure_confirm=2)
    with pytest.raises(ConfigError, match="closure_confirm needs the command limits"):
        Learner(c.encoder, c.heavy_change, c.memory, (), options)
    assert Learner(c.encoder, c.heavy_change, c.memory, (), options, limits=LIMITS).limits == (
        LIMITS
    )
    # no confirmation, no limits needed (the paper's learner)
    assert Learner(c.encoder, c.heavy_change, c.memory).limits is None


@pytest.mark.parametrize(
    "options",
    [
        {"closure_confirm": -1},
        {"confirm_tolerance": -0.1},
        {"confirm_spacing": -0.5},
        {"confirm_tolerance": math.nan},
    ],
)
def test_negative_confirmation_options_are_config_errors(options: dict[str, Any]) -> None:
    (name,) = options
    with pytest.raises(
        ConfigError, match=rf"^learner\.{name} must be (an integer >= 0|>= 0|a finite)"
    ):
        LearnerOptions(**options)


def test_the_defaults_keep_the_papers_behaviour() -> None:
    o = LearnerOptions()
    assert (o.closure_search, o.closure_confirm) == ("heavy-change", 0)
    assert o.closure_max_turn_deg == 180.0 and o.merge_max_score == math.inf


def test_the_cli_names_a_bad_closure_option(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from viewatlas.cli import main

    for setting, word in (
        ("learner.closure_search=sometimes", "closure_search"),
        ("learner.closure_confirm=-2", "closure_confirm"),
    ):
        assert main(["learn", "--quiet", "--set", setting, "--out", str(tmp_path / "o")]) == 2
        err = capsys.readouterr().err
        assert word in err and "Traceback" not in err


# -- PendingClosure: the prediction, composed by hand --------------------------------------------


def test_pending_closure_first_reads_tr_estimate_with_its_sideways_part() -> None:
    # TR: turn 90 degrees, move 1 ahead, 0.5 to the left of the final heading
    answer = Reachability(True, Command(math.pi / 2.0, 1.0), 0.01, 9, sideways=0.5)
    pending = PendingClosure.first(7, answer)
    assert pending.view == 7
    # the move goes along the new heading (+y), the sideways part to its left (-x)
    assert (pending.x, pending.y, pending.heading) == pytest.approx((-0.5, 1.0, math.pi / 2.0))
    assert (pending.confirmed, pending.travel, pending.silent) == (0, 0.0, 0.0)


def test_pending_closure_after_turns_then_moves_ahead() -> None:
    pending = PendingClosure.first(3, Reachability(True, Command(0.0, 0.3), 0.0, 9))
    assert (pending.x, pending.y, pending.heading) == pytest.approx((0.3, 0.0, 0.0))
    pending.after(Command(math.pi / 2.0, 0.2))  # turn left a quarter, then 0.2 ahead: +y
    assert (pending.x, pending.y, pending.heading) == pytest.approx((0.3, 0.2, math.pi / 2.0))
    pending.after(Command(-math.pi / 4.0, math.sqrt(2.0)))  # 45 degrees right, then ahead
    assert (pending.x, pending.y, pending.heading) == pytest.approx((1.3, 1.2, math.pi / 4.0))
    assert pending.travel == pytest.approx(0.2 + math.sqrt(2.0))
    assert pending.silent == pytest.approx(pending.travel)
    assert pending.view == 3 and pending.confirmed == 0


# -- test doubles: the confirmation and the merge limit, by hand --------------------------------

HAND_LIMITS = CommandLimits(math.radians(20.0), 1.0)
HALF = Command(0.0, 0.5)


def code(place: str, x: float, y: float = 0.0, heading: float = 0.0) -> Code:
    """A view of place ``place``, standing at ``x, y, heading`` in it (carried in the outline,
    which only the doubles read)."""
    where = np.array([[x, y], [heading, 0.0]], dtype=np.float32)
    return Code(place * 3, np.zeros((3, 2), dtype=np.float32), 1.0, 100.0, None, where)


class Letters:
    """THC: a change of place letter is heavy; views of one place score ``score``."""

    def __init__(self, score: float = 0.0) -> None:
        self.score = score

    def compare(self, a: Code, b: Code) -> HeavyChange:
        heavy = a.symbols != b.symbols
        return HeavyChange(heavy, 1.0 if heavy else self.score)

    def compare_many(self, a: Code, others: Sequence[Code]) -> list[HeavyChange]:
        return [self.compare(a, b) for b in others]


class Motion:
    """TR: a view of the same place is reached by the motion between where the two stand, when
    one command (within the limits, at most half a move limit sideways) does it."""

    def train(self, pairs: Sequence[CommandPair]) -> None:
        pass

    def reachable(self, a: Code, b: Code) -> Reachability:
        if a.symbols != b.symbols:
            return Reachability(False, None)
        assert a.outline is not None and b.outline is not None
        (ax, ay), (ah, _) = a.outline.tolist()
        (bx, by), (bh, _) = b.outline.tolist()
        c, s = math.cos(ah), math.sin(ah)
        fx, fy = c * (bx - ax) + s * (by - ay), -s * (bx - ax) + c * (by - ay)
        turn = bh - ah
        move = fx * math.cos(turn) + fy * math.sin(turn)
        sideways = -fx * math.sin(turn) + fy * math.cos(turn)
        ok = (
            abs(turn) < HAND_LIMITS.max_turn
            and 0.0 <= move < HAND_LIMITS.max_move
            and abs(sideways) <= 0.5 * HAND_LIMITS.max_move
        )
        return Reachability(ok, Command(turn, move), 0.0, 5, sideways)

    def estimate(self, a: Code, b: Code) -> Command | None:
        return self.reachable(a, b).command

    def state(self) -> dict[str, Any]:
        return {}

    def load_state(self, state: Any) -> None:
        pass


@dataclass
class HandRun:
    steps: list[StepOutcome]
    learner: Learner
    closed: list[LoopClosed]
    tested: list[ClosureTested]
    merged: list[NeighbourhoodsMerged]

    @property
    def outcomes(self) -> list[str]:
        return [s.outcome for s in self.steps]


@dataclass
class _Once:
    code: Code

    def encode(self, view: View) -> Code:
        return self.code


def hand_run(
    flow: Sequence[Code], filters: Sequence[Any] = (), score: float = 0.0, **options: Any
) -> HandRun:
    learner = Learner(
        _Once(flow[0]),  # start() encodes a view: the first code; the rest come as codes
        Letters(score),
        Motion(),
        filters,
        LearnerOptions(check_invariants=True, **options),
        limits=HAND_LIMITS,
    )
    r = HandRun([], learner, [], [], [])
    learner.loop_closed.connect(r.closed.append)
    learner.closure_tested.connect(r.tested.append)
    learner.neighbourhoods_merged.connect(r.merged.append)
    r.steps.append(learner.start(View(np.zeros(2), np.array([-0.5, 0.5]), 100.0)))
    r.steps += [learner.process_code(HALF, c) for c in flow[1:]]
    return r


FIRST_VISIT = [code("A", 0.5 * k) for k in range(5)] + [code("B", 0.5 * k) for k in range(3)]
"""Place A from 0 to 2 (RVs at 0, 0.5, 1 and 1.5), then place B (steps 5 to 7)."""


def test_without_confirmation_the_closure_is_made_at_once() -> None:
    back = [code("A", 0.1 + 0.5 * k) for k in range(4)]  # back in A, 0.1 further on
    r = hand_run(FIRST_VISIT + back)
    assert r.outcomes[8] == "loop-closed"
    assert [(e.step, e.view) for e in r.closed] == [(8, 0)]


def test_views_that_agree_with_the_prediction_confirm_the_closure() -> None:
    # Back in A at 0.1, 0.6, 1.1: TR from RV 0 (at 0) estimates 0.1 ahead; the next command
    # moves 0.5, so the next view should stand 0.6 ahead of RV 0, and it does; the one after
    # is beyond RV 0's reach, but RV 1 (at 0.5, where the view graph leads from RV 0) places
    # it 0.6 ahead, as predicted. Two views confirm: the closure is made at step 10, on RV 1.
    back = [code("A", 0.1 + 0.5 * k) for k in range(4)]
    r = hand_run(FIRST_VISIT + back, closure_confirm=2)
    assert [(t.step, t.view, t.accepted) for t in r.tested] == [(8, 0, True)]
    assert r.outcomes[8] == "new-neighbourhood"  # the closure waits
    assert r.outcomes[9] == "stay"
    assert r.outcomes[10] == "loop-closed"
    assert [(e.step, e.view, e.neighbourhood) for e in r.closed] == [(10, 1, 0)]
    assert (r.steps[10].neighbourhood, r.steps[10].view) == (0, 1)  # localised on RV 1

    one = hand_run(FIRST_VISIT + back, closure_confirm=1)
    assert [(e.step, e.view) for e in one.closed] == [(9, 0)]


def test_a_view_placed_elsewhere_drops_the_candidate() -> None:
    # Back in "A" at 0.1, then the view after a move of 0.5 ahead stands 0.4 to the left
    # as well: TR reaches it, but not where the commands say. The candidate is dropped, and
    # with no further heavy change the learner never searches again: no closure.
    back = [code("A", 0.1), code("A", 0.6, 0.4), code("A", 1.1, 0.4), code("A", 1.6, 0.4)]
    r = hand_run(FIRST_VISIT + back, closure_confirm=2)
    assert [(t.step, t.accepted) for t in r.tested] == [(8, True)]
    assert r.closed == [] and "loop-closed" not in r.outcomes
    assert len(r.learner.atlas) == 3  # A, B and the place, as a new neighbourhood

    # the same views with a tolerance of a move limit agree well enough
    loose = hand_run(FIRST_VISIT + back, closure_confirm=2, confirm_tolerance=1.0)
    assert [e.step for e in loose.closed] == [10]


def test_a_view_tr_cannot_place_waits() -> None:
    # the first view after the candidate is out of every RV's reach (0.9 to the side): it
    # neither confirms nor drops; the two after it confirm
    back = [code("A", 0.1), code("A", 0.6, 0.9), code("A", 1.1), code("A", 1.6), code("A", 2.1)]
    r = hand_run(FIRST_VISIT + back, closure_confirm=2)
    assert [e.step for e in r.closed] == [11]


def test_confirmations_count_only_once_the_robot_has_moved_enough() -> None:
    # confirm_spacing 0.75 move limits: each 0.5 move alone is not enough; the second view
    # confirms once (0.5 + 0.5 >= 0.75), the fourth a second time
    back = [code("A", 0.1 + 0.5 * k) for k in range(5)]
    r = hand_run(FIRST_VISIT + back, closure_confirm=2, confirm_spacing=0.75)
    assert [e.step for e in r.closed] == [12]


@pytest.mark.parametrize(("limit_deg", "closed"), [(5.0, False), (15.0, True)])
def test_a_candidate_turned_beyond_closure_max_turn_deg_is_refused(
    limit_deg: float, closed: bool
) -> None:
    # back in A turned 10 degrees: TR reaches it from RV 0 with a turn of 10 degrees
    turned = math.radians(10.0)
    back = [code("A", 0.1, 0.0, turned), code("A", 0.6, 0.0, turned)]
    r = hand_run(FIRST_VISIT + back, closure_max_turn_deg=limit_deg)
    first = r.tested[0]
    assert (first.step, first.view, first.reachable) == (8, 0, True)
    assert first.accepted is closed
    assert bool(r.closed) is closed
    if not closed:  # RV 0, which TR reaches, was refused for its turn, and nothing else fits
        assert not any(t.accepted for t in r.tested)
        assert r.outcomes[8] == "new-neighbourhood"


# -- merge_max_score ----------------------------------------------------------------------------


LAP = [code(place, 0.5 * k) for place in "ABC" for k in range(3)]


@pytest.mark.parametrize(("limit", "merges"), [(math.inf, 1), (0.3, 1), (0.29, 0)])
def test_a_merge_needs_a_thc_score_within_merge_max_score(limit: float, merges: int) -> None:
    # The filter hides every candidate in the first two searches, so coming back to A after C
    # makes a duplicate A' instead of closing the loop; entering B from A' closes the loop on
    # B, and the surgery finds B's entrance from A showing A' again: the same place, merged,
    # when THC's score (0.3 for any two views of one place) is within merge_max_score.
    r = hand_run(LAP + LAP, [DropFirst(2)], score=0.3, merge_max_score=limit)
    assert r.outcomes[9] == "new-neighbourhood" and r.outcomes[12] == "loop-closed"
    assert len(r.merged) == merges
    assert len(r.learner.atlas) == 4 - merges
    if merges:
        assert (r.merged[0].kept, r.merged[0].removed) == (0, 3)
