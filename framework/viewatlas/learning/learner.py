"""The learner: the paper's logic of transforming the inner model (section 3 and Fig. 2).

For each command the robot executes, the learner reads the current view (CV) and keeps the
self-localisation pair ``{CN, CRV}``. Two tests decide every change of VIEWS and ATLAS: the
test on a heavy change (THC) between the previous view and CV, and the test on reachability
(TR) of CV from reference views, which the inverse memory answers.

- No heavy change: CN stays. If an RV of CN near CRV reaches CV by one command, it becomes
  CRV; otherwise the previous view joins VIEWS and CN and becomes CRV (the command just
  executed reaches CV from it). A view TR cannot judge at all (too few singular points for
  any estimate) first follows the view graph from CRV by the commands executed since
  (``unjudged = "predict"``).
- Heavy change: search CN's exits for an RV with no heavy change to CV that reaches CV; else
  search for a loop closure among the RVs of the other neighbourhoods, passed through the
  loop-closure filters in order; else introduce a new neighbourhood with CV as its only RV and
  link it to CN. A loop closure links CN to the old neighbourhood ON, then tests an RV of CN
  against the RVs of ON's entrances: no heavy change means that entrance's neighbourhood is CN
  under another id, and the two are merged (the simple surgery). The deeper surgery applies
  the same test to the entrances, and the exits, of the merged neighbourhoods.

The learner sees codes, commands and compass readings only: never a pose.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Annotated, Any

import numpy as np
from psygnal import Signal

from viewatlas.core.contracts import (
    Candidates,
    Code,
    Command,
    CommandLimits,
    HeavyChangeTest,
    InverseMemory,
    LoopFilter,
    Reachability,
    View,
    ViewEncoder,
)
from viewatlas.core.geometry import Motion, compose, wrap_angle
from viewatlas.core.validation import NonNegative, integer, one_of, validate_options
from viewatlas.learning.atlas import Atlas, Link
from viewatlas.learning.events import (
    ClosureTested,
    LearnerStepDone,
    LinkAdded,
    Localised,
    LoopClosed,
    NeighbourhoodCreated,
    NeighbourhoodsMerged,
    ViewAdded,
)

HC_REFERENCES = ("previous", "previous+crv", "previous+entry", "previous+anchor")
UNJUDGED = ("join", "predict")
MERGE_TESTS = ("thc", "closure")
EXIT_SEARCHES = ("views", "neighbourhoods")
CLOSURE_SEARCHES = ("heavy-change", "new-view")


@dataclass(frozen=True)
class LearnerOptions:
    """The learner's options (the ``[learner]`` table of the config).

    Attributes:
        hc_reference: what CV is tested for a heavy change against: the previous view only
            (the paper), or also CRV, or also the view through which the robot entered CN
            (``previous+entry``), or also CN's anchor, its first RV (``previous+anchor``): the
            last two keep a neighbourhood local, the anchor also across visits.
        tr_hops: TR tries the RVs of CN within this many view-graph hops of CRV (CRV first).
        tr_wide: when none of those reaches CV, TR also tries CN's other RVs before CV's
            predecessor joins CN as a new RV: a flow that comes back into CN by another way
            (the same turn in place, lap after lap) finds the RVs of its earlier visits.
        unjudged: what happens when TR cannot judge CV at all (no RV tried gives an
            estimate, as for a view with fewer singular points than the memory matches):
            ``"join"`` (the paper: CV's predecessor joins CN as for any view no RV reaches)
            or ``"predict"``: CRV moves on to the RV of CN that an earlier flow reached from
            CRV by the commands executed since CRV (the view graph's recorded commands
            agreeing within ``confirm_tolerance`` of the command limits), and only when there
            is none does the predecessor join. On a frozen atlas, when not even a search of
            the whole atlas places CV, a prediction keeps the location instead of losing it.
            A learner built without the command limits (every run has them) cannot predict,
            and joins.
        loop_candidates: how many of the best non-heavy loop-closure candidates are tried
            with TR, best score first.
        closure_max_score: a loop-closure candidate's THC score must also be at most this
            (a stricter limit than the heavy-change threshold; ``inf``: no extra limit).
        closure_min_matches: TR of a loop closure must match at least this many singular
            points between the two views (0: whatever the memory needs).
        closure_max_turn_deg: TR's estimate of the turn between a loop-closure candidate and
            CV must be at most this (degrees): a closure claims the same place, seen the same
            way, as the compass filter does where there is a compass.
        exit_search: after a heavy change, test the RVs of CN's exits (``"views"``, the
            paper) or every RV of the neighbourhoods CN's exits lead to
            (``"neighbourhoods"``).
        deep_surgery: after a merge, also test the entrances and the exits of the merged
            neighbourhoods against each other, merging those that show the same place.
        merge_test: when two RVs show the same place for the surgery: ``"thc"`` (no heavy
            change, the paper) or ``"closure"`` (also kept by the loop filters and reachable
            by TR one way or the other, as for a loop closure).
        merge_max_score: the surgery's THC score must also be at most this (``inf``: no extra
            limit; set it to ``closure_max_score`` to ask of a merge what a closure needs).
        closure_search: when the learner searches for a loop closure: after a heavy change
            that no exit explains (``"heavy-change"``, the paper), or also whenever VIEWS grows
            without a heavy change (``"new-view"``: the place is new to CN, maybe not to ATLAS).
        closure_confirm: a loop closure found is made only once this many following views
            confirm it (0: at once, the paper). A view confirms when TR reaches it from the
            candidate RV, or from an RV the view graph leads to from it, with a motion that
            agrees with the candidate's first estimate composed with the commands executed
            since (within ``confirm_tolerance`` of the command limits). A view TR places
            elsewhere drops the candidate, and so does travelling two confirmations' spacing
            without an agreeing view. Needs the command limits (``Learner(limits=...)``). A
            candidate still waiting is not part of :meth:`state`.
        confirm_tolerance: the agreement a confirming view needs, as a fraction of the command
            limits (position against the move limit, heading against the turn limit); also
            that of a prediction (``unjudged = "predict"``).
        confirm_spacing: a confirmation counts once the robot has moved this many move limits
            since the previous one.
        check_invariants: check every invariant of the atlas after every step (slow; tests).
    """

    hc_reference: Annotated[str, one_of(HC_REFERENCES)] = "previous+anchor"
    tr_hops: Annotated[int, integer(0, 1000)] = 2
    tr_wide: bool = False
    unjudged: Annotated[str, one_of(UNJUDGED)] = "predict"
    loop_candidates: Annotated[int, integer(1)] = 5
    closure_max_score: float = 1.0
    closure_min_matches: int = 3
    closure_max_turn_deg: float = 180.0
    exit_search: Annotated[str, one_of(EXIT_SEARCHES)] = "neighbourhoods"
    deep_surgery: bool = True
    merge_test: Annotated[str, one_of(MERGE_TESTS)] = "closure"
    merge_max_score: float = math.inf
    closure_search: Annotated[str, one_of(CLOSURE_SEARCHES)] = "heavy-change"
    closure_confirm: Annotated[int, integer(0)] = 0
    confirm_tolerance: NonNegative = 0.25
    confirm_spacing: NonNegative = 0.5
    check_invariants: bool = False

    def __post_init__(self) -> None:
        validate_options(self, "learner", table="learner")


def _after(motion: Motion, command: Command) -> Motion:
    """A motion ``(x, y, heading)`` followed by a command (turn, then move ahead)."""
    turn, move = command.turn, command.move
    return compose(motion, (move * math.cos(turn), move * math.sin(turn), turn))


def _motion_of(commands: Iterable[Command | tuple[float, float]]) -> Motion:
    """The motion ``(x, y, heading)`` of a sequence of commands (or ``(turn, move)`` pairs, as
    the view graph records them), from the origin."""
    motion: Motion = (0.0, 0.0, 0.0)
    for command in commands:
        motion = _after(motion, command if isinstance(command, Command) else Command(*command))
    return motion


def _seen(answer: Reachability) -> tuple[float, float, float]:
    """The motion TR estimated: its command, then its sideways part."""
    assert answer.command is not None
    turn, move = answer.command.turn, answer.command.move
    c, s = math.cos(turn), math.sin(turn)
    return move * c - answer.sideways * s, move * s + answer.sideways * c, turn


@dataclass(slots=True)
class PendingClosure:
    """A loop-closure candidate waiting for the views after it to confirm it.

    It follows the old visit: the prediction of where CV stands, seen from the RV it is
    anchored to, is composed with every command executed, and each view is tested against the
    anchor and the RVs the view graph leads to from it (their motion from the anchor composed
    from the edge's recorded commands). An RV whose TR agrees with its prediction becomes the
    anchor. Never a pose: only views and the commands between them.

    Attributes:
        view: the RV it is anchored to.
        x: where CV stands seen from the anchor: ahead ...
        y: ... to the left ...
        heading: ... and turned by (radians).
        confirmed: how many views have confirmed it so far.
        travel: how far the robot moved since the last confirmation (the commands' moves).
        silent: how far it moved since a view last agreed.
    """

    view: int
    x: float
    y: float
    heading: float
    confirmed: int = 0
    travel: float = 0.0
    silent: float = 0.0

    @classmethod
    def first(cls, view: int, answer: Reachability) -> PendingClosure:
        """The candidate as TR first estimated it."""
        return cls(view, *_seen(answer))

    def after(self, command: Command) -> None:
        """Compose the prediction with an executed command."""
        self.x, self.y, self.heading = _after((self.x, self.y, self.heading), command)
        self.travel += abs(command.move)
        self.silent += abs(command.move)


@dataclass(frozen=True, slots=True)
class StepOutcome:
    """What one step did: ``outcome`` as in :class:`~viewatlas.learning.events.LearnerStepDone`,
    and the self-localisation after it."""

    outcome: str
    heavy_change: bool
    neighbourhood: int | None
    view: int | None


class Learner:
    """Builds VIEWS and ATLAS from a flow of views and commands.

    Signals (psygnal, emitted after the state changed, with frozen payloads from
    :mod:`viewatlas.learning.events`): ``view_added``, ``neighbourhood_created``,
    ``link_added``, ``neighbourhoods_merged``, ``loop_closed``, ``closure_tested``,
    ``localised``, ``step_done``.

    Args:
        encoder: turns views into codes.
        heavy_change: THC.
        memory: the trained inverse memory (TR).
        filters: the loop-closure filters, in the order they apply.
        options: the learner's options.
        reference_test: the THC used against CRV or the anchor (views several commands apart,
            so it may tolerate more motion); by default ``heavy_change``.
        limits: the command limits (``closure_confirm`` needs them).

    Raises:
        ConfigError: ``options.closure_confirm`` is set but no limits are given.
    """

    view_added = Signal(ViewAdded)
    neighbourhood_created = Signal(NeighbourhoodCreated)
    link_added = Signal(LinkAdded)
    neighbourhoods_merged = Signal(NeighbourhoodsMerged)
    loop_closed = Signal(LoopClosed)
    closure_tested = Signal(ClosureTested)
    localised = Signal(Localised)
    step_done = Signal(LearnerStepDone)

    def __init__(
        self,
        encoder: ViewEncoder,
        heavy_change: HeavyChangeTest,
        memory: InverseMemory,
        filters: Sequence[LoopFilter] = (),
        options: LearnerOptions | None = None,
        reference_test: HeavyChangeTest | None = None,
        limits: CommandLimits | None = None,
    ) -> None:
        self.encoder = encoder
        self.thc = heavy_change
        self.reference_thc = reference_test or heavy_change
        self.memory = memory
        self.filters = list(filters)
        self.options = options or LearnerOptions()
        self.limits = limits
        if self.options.closure_confirm and limits is None:
            from viewatlas.core.errors import ConfigError

            raise ConfigError("learner.closure_confirm needs the command limits of the run.")
        self.atlas = Atlas()
        self._pending: PendingClosure | None = None
        self._closure_turn = math.radians(self.options.closure_max_turn_deg)
        self._frozen = False
        self.step = -1
        self.cn: int | None = None
        self.crv: int | None = None
        self._entry_view: int | None = None  # the RV through which the robot entered CN
        self._previous: Code | None = None
        self._previous_view: int | None = None  # the RV id of the previous view, if stored
        self._cv_view: int | None = None  # the RV id of CV, if this step stored it
        self._trail: list[Command] = []  # the commands executed since CRV was last reached
        self._estimates = 0  # TR answers of this step that gave an estimate

    # -- the flow ---------------------------------------------------------------------

    @property
    def started(self) -> bool:
        """Whether the learner has its first view."""
        return self.step >= 0

    def start(self, view: View) -> StepOutcome:
        """Initialise the model with the first view: one neighbourhood holding it."""
        if self.started:
            raise RuntimeError("the learner has already started")
        code = self.encoder.encode(view)
        self.step = 0
        nid, vid = self.atlas.new_neighbourhood(code, 0)
        self._set_location(nid, vid)
        self._previous, self._previous_view = code, vid
        self.neighbourhood_created.emit(NeighbourhoodCreated(nid, vid, 0))
        self.view_added.emit(ViewAdded(vid, nid, 0))
        return self._finish("new-neighbourhood", False)

    def process(self, command: Command, view: View) -> StepOutcome:
        """Process the view ``view`` read after executing ``command``.

        Raises:
            RuntimeError: :meth:`start` was not called first.
        """
        return self.process_code(command, self.encoder.encode(view))

    def process_code(self, command: Command, code: Code) -> StepOutcome:
        """:meth:`process` for a view already encoded (by this learner's encoder).

        Raises:
            RuntimeError: :meth:`start` was not called first.
        """
        if not self.started or self._previous is None:
            raise RuntimeError("call start() with the first view before process()")
        self.step += 1
        self._cv_view = None
        self._estimates = 0
        self._trail.append(command)
        heavy = self._heavy_change(code)
        pending, self._pending = self._pending, None
        if self.frozen:
            outcome = self._localise_frozen(code, heavy)
        elif self.crv is None:
            outcome = self._found_again(code)
        elif not heavy:
            outcome = self._no_heavy_change(code)
        else:
            outcome = self._after_heavy_change(code)
        if pending is not None and outcome != "loop-closed" and not self.frozen:
            outcome = self._confirm(pending, command, code) or outcome
        self._previous, self._previous_view = code, self._cv_view
        return self._finish(outcome, heavy)

    @property
    def frozen(self) -> bool:
        """Whether the atlas is frozen: the learner then only localises, changing nothing."""
        return self._frozen

    def freeze(self) -> None:
        """Freeze the atlas for good (navigation on a learnt model)."""
        self._frozen = True

    @contextmanager
    def frozen_atlas(self) -> Iterator[None]:
        """Freeze the atlas for the ``with`` block (the localisation lap), then let it learn
        again."""
        was, self._frozen = self._frozen, True
        try:
            yield
        finally:
            self._frozen = was

    @property
    def code(self) -> Code | None:
        """The code of the last view processed (CV), or ``None`` before the first."""
        return self._previous

    def relocalise(
        self,
        view: View,
        filters: Sequence[LoopFilter] | None = None,
        min_matches: int | None = None,
    ) -> StepOutcome:
        """Localise a view that does not follow the flow (the robot was carried elsewhere):
        search the whole atlas for the RV that reaches it, as for a loop closure, without
        changing the model. The next :meth:`process` continues from here.

        Args:
            view: the view to localise.
            filters: the loop filters of the search (default: the learner's own).
            min_matches: the singular points TR must match (default:
                ``options.closure_min_matches``).

        Raises:
            RuntimeError: the learner is not frozen, or has no atlas yet.
        """
        if not self.frozen or not self.started:
            raise RuntimeError("relocalise() needs a frozen learner with an atlas")
        self.step += 1
        code = self.encoder.encode(view)
        found = self.search_loop_closure(code, None, filters, min_matches)
        if found is None:
            self.crv = None
            outcome = "lost"
        else:
            self._set_location(self.atlas.views.owner_of(found), found)
            outcome = "loop-closed"
        self._previous, self._previous_view, self._trail = code, None, []
        return self._finish(outcome, False)

    # -- the tests --------------------------------------------------------------------

    def _heavy_change(self, code: Code) -> bool:
        assert self._previous is not None
        if self.thc.compare(self._previous, code).heavy:
            return True
        reference = self.options.hc_reference
        if self.cn is None:
            return False
        if reference == "previous+crv" and self.crv is not None:
            return self.reference_thc.compare(self.atlas.code(self.crv), code).heavy
        if reference == "previous+entry" and self._entry_view is not None:
            return self.reference_thc.compare(self.atlas.code(self._entry_view), code).heavy
        if reference == "previous+anchor":
            anchor = self.atlas.neighbourhood(self.cn).anchor
            return self.reference_thc.compare(self.atlas.code(anchor), code).heavy
        return False

    def _reaching(self, views: Sequence[int], code: Code) -> int | None:
        """The first RV of ``views`` from which TR reaches ``code``, or ``None``."""
        for vid in views:
            answer = self.memory.reachable(self.atlas.code(vid), code)
            self._estimates += answer.command is not None
            if answer.reachable:
                return vid
        return None

    def _predicted(self) -> int | None:
        """For a CV that no RV tried this step gave TR an estimate for (with ``unjudged =
        "predict"``): the view-graph successor of CRV in CN whose recorded commands agree best
        with the commands executed since CRV, within ``confirm_tolerance`` of the limits."""
        if self.options.unjudged != "predict" or self._estimates or self.limits is None:
            return None
        assert self.cn is not None and self.crv is not None
        done = _motion_of(self._trail)
        graph, owner_of = self.atlas.view_graph, self.atlas.views.owner_of
        best, best_error = None, math.inf
        for u in graph.successors(self.crv):
            if owner_of(u) != self.cn:
                continue
            error = self._disagreement(_motion_of(graph.edges[self.crv, u]["commands"]), done)
            if error <= self.options.confirm_tolerance and error < best_error:
                best, best_error = u, error
        return best

    def _disagreement(self, a: Motion, b: Motion) -> float:
        """How far two motions differ, as a fraction of the command limits: the larger of the
        position gap over the move limit and the heading gap over the turn limit."""
        assert self.limits is not None
        return max(
            math.hypot(a[0] - b[0], a[1] - b[1]) / self.limits.max_move,
            abs(wrap_angle(a[2] - b[2])) / self.limits.max_turn,
        )

    def _local_views(self) -> list[int]:
        """The RVs of CN within ``tr_hops`` view-graph hops of CRV, CRV first."""
        assert self.cn is not None and self.crv is not None
        members = set(self.atlas.neighbourhood(self.cn).views)
        order = [self.crv]
        seen = {self.crv}
        frontier = [self.crv]
        graph = self.atlas.view_graph
        for _ in range(self.options.tr_hops):
            nxt: list[int] = []
            for v in frontier:
                for u in (*graph.successors(v), *graph.predecessors(v)):
                    if u not in seen and u in members:
                        seen.add(u)
                        nxt.append(u)
            order.extend(sorted(nxt))
            frontier = nxt
            if not frontier:
                break  # nothing farther: the rest of the hops would find nothing
        return order

    # -- the logic of Fig. 2 ------------------------------------------------------------

    def _no_heavy_change(self, code: Code) -> str:
        assert self.cn is not None and self.crv is not None
        local = self._local_views()
        found = self._reaching(local, code)
        if found is None and self.options.tr_wide:
            near = set(local)
            rest = [v for v in self.atlas.neighbourhood(self.cn).views if v not in near]
            found = self._reaching(rest, code)
        if found is None:
            found = self._predicted()
        if found is not None:
            self._move_crv(found)
            return "stay"
        if self._previous_view is not None:
            # The previous view is already an RV: the command just executed reaches CV from it.
            self._move_crv(self._previous_view, previous=True)
            return "stay"
        assert self._previous is not None
        vid = self.atlas.add_view(self.cn, self._previous, self.step - 1)
        self._move_crv(vid, previous=True)
        self.view_added.emit(ViewAdded(vid, self.cn, self.step - 1))
        if self.options.closure_search == "new-view" and self._loop_closure(code):
            return "loop-closed"
        return "view-added"

    def _after_heavy_change(self, code: Code) -> str:
        assert self.cn is not None and self.crv is not None
        # 1. the exits of CN (their RVs, or every RV of the neighbourhoods they lead to)
        exits = sorted(self.atlas.neighbourhood(self.cn).exits)
        if self.options.exit_search == "neighbourhoods":
            targets = sorted({e.neighbourhood for e in exits})
            exits = [Link(t, v) for t in targets for v in self.atlas.neighbourhood(t).views]
        if exits:
            decisions = self.thc.compare_many(code, [self.atlas.code(e.view) for e in exits])
            for link, decision in zip(exits, decisions, strict=True):
                if decision.heavy:
                    continue
                if self.memory.reachable(self.atlas.code(link.view), code).reachable:
                    self._enter(link.neighbourhood, code)
                    return "exit"
        # 2. a loop closure with an old neighbourhood (made now, or once confirmed)
        if self._loop_closure(code):
            return "loop-closed"
        # 3. a new neighbourhood
        previous_cn, previous_crv = self.cn, self.crv
        nid, vid = self._introduce(code)
        self._link(previous_cn, previous_crv, nid, vid)
        self.atlas.record_transition(previous_crv, vid, self._trail)
        self._set_location(nid, vid)
        return "new-neighbourhood"

    def _found_again(self, code: Code) -> str:
        """Learning resumes while the robot is lost (a frozen lap ended without a location):
        a loop closure anywhere in the atlas, else a new neighbourhood with CV, unlinked."""
        found = self.search_loop_closure(code, exclude=None)
        if found is not None:
            self._set_location(self.atlas.views.owner_of(found), found)
            return "loop-closed"
        self._set_location(*self._introduce(code))
        return "new-neighbourhood"

    def _introduce(self, code: Code) -> tuple[int, int]:
        """A new neighbourhood with CV as its only RV (the neighbourhood's id, CV's id)."""
        nid, vid = self.atlas.new_neighbourhood(code, self.step)
        self._cv_view = vid
        self.neighbourhood_created.emit(NeighbourhoodCreated(nid, vid, self.step))
        self.view_added.emit(ViewAdded(vid, nid, self.step))
        return nid, vid

    def _loop_closure(self, code: Code) -> bool:
        """Search for a loop closure of CV outside CN: close it now and return ``True``, or,
        with ``closure_confirm``, keep the candidate for the next views to confirm."""
        found = self._closure_candidate(code, exclude=self.cn)
        if found is None:
            return False
        closure, answer = found
        if not self.options.closure_confirm:
            self._close_loop(closure, code)
            return True
        self._pending = PendingClosure.first(closure, answer)  # accepted: it has a command
        return False

    def _confirm(self, pending: PendingClosure, command: Command, code: Code) -> str | None:
        """Test the view after a pending closure; make the closure once enough views agree.

        A confirmation counts once the robot has moved ``confirm_spacing`` move limits since
        the last one, so that the views confirming a closure are not all the same view.
        Returns ``"loop-closed"`` when this view completes the confirmation, else ``None``
        (the candidate waits for the next view, or was dropped).
        """
        assert self.limits is not None
        limits, o = self.limits, self.options
        if pending.view >= len(self.atlas.views):
            return None
        pending.after(command)
        graph = self.atlas.view_graph
        tries = [(pending.view, (pending.x, pending.y, pending.heading))]
        for u in sorted(graph.successors(pending.view)) if pending.view in graph else ():
            # where the old visit went from the anchor, by the edge's recorded commands
            ux, uy, uh = _motion_of(graph.edges[pending.view, u]["commands"])
            c, s = math.cos(uh), math.sin(uh)
            dx, dy = pending.x - ux, pending.y - uy
            tries.append((u, (c * dx + s * dy, -s * dx + c * dy, pending.heading - uh)))
        contradicted = False
        for view, (px, py, ph) in tries:
            answer = self.memory.reachable(self.atlas.code(view), code)
            if not answer.reachable or answer.command is None:
                continue
            sx, sy, sh = _seen(answer)
            if self._disagreement((sx, sy, sh), (px, py, ph)) <= o.confirm_tolerance:
                pending.view, pending.x, pending.y, pending.heading = view, sx, sy, sh
                pending.silent = 0.0
                break
            contradicted = True
        else:
            # a view TR places elsewhere drops the candidate; one it cannot place waits, but
            # not for longer than two confirmations' travel
            if contradicted or pending.silent > 2.0 * o.confirm_spacing * limits.max_move:
                return None
            self._pending = pending
            return None
        if pending.travel >= o.confirm_spacing * limits.max_move:
            pending.confirmed += 1
            pending.travel = 0.0
        if pending.confirmed < o.closure_confirm:
            self._pending = pending
            return None
        if self.atlas.views.owner_of(pending.view) == self.cn:
            return None  # the flow reached the candidate's neighbourhood by itself
        self._close_loop(pending.view, code)
        return "loop-closed"

    def _enter(self, nid: int, code: Code) -> None:
        """Make ``nid`` CN; TR inside it decides CRV, or CV joins it and becomes CRV."""
        previous_crv = self.crv
        members = self.atlas.neighbourhood(nid).views
        found = self._reaching(members, code)
        if found is None:
            found = self._cv_view = self.atlas.add_view(nid, code, self.step)
            self.view_added.emit(ViewAdded(found, nid, self.step))
        if previous_crv is not None:
            self.atlas.record_transition(previous_crv, found, self._trail)
        self._set_location(nid, found)

    def search_loop_closure(
        self,
        code: Code,
        exclude: int | None,
        filters: Sequence[LoopFilter] | None = None,
        min_matches: int | None = None,
    ) -> int | None:
        """An old RV, outside neighbourhood ``exclude``, that closes a loop with CV, kept by
        ``filters`` (default: the learner's loop filters) and matched by TR on at least
        ``min_matches`` singular points (default: ``options.closure_min_matches``)."""
        found = self._closure_candidate(code, exclude, filters, min_matches)
        return None if found is None else found[0]

    def _closure_candidate(
        self,
        code: Code,
        exclude: int | None,
        filters: Sequence[LoopFilter] | None = None,
        min_matches: int | None = None,
    ) -> tuple[int, Reachability] | None:
        """:meth:`search_loop_closure`, with TR's answer for the RV found."""
        owner = self.atlas.views.owner
        candidates = self.atlas.views.candidates(owner != (-1 if exclude is None else exclude))
        for loop_filter in self.filters if filters is None else filters:
            if not len(candidates):
                return None
            candidates = candidates.take(loop_filter.select(code, self.step, candidates))
        if not len(candidates):
            return None
        decisions = self.thc.compare_many(code, candidates.codes)
        limit = self.options.closure_max_score
        scores = np.array(
            [d.score if not d.heavy and d.score <= limit else np.inf for d in decisions]
        )
        order = np.argsort(scores, kind="stable")[: self.options.loop_candidates]
        least = self.options.closure_min_matches if min_matches is None else min_matches
        report = len(self.closure_tested) > 0
        for position in order:
            if not np.isfinite(scores[position]):
                break
            vid = int(candidates.ids[position])
            answer = self.memory.reachable(self.atlas.code(vid), code)
            # every test but the final threshold on the matched points
            eligible = (
                answer.reachable
                and answer.command is not None
                and abs(answer.command.turn) <= self._closure_turn
            )
            accepted = eligible and answer.matched >= least
            if report:
                self.closure_tested.emit(
                    ClosureTested(
                        self.step,
                        vid,
                        self.atlas.views.owner_of(vid),
                        float(decisions[position].score),
                        answer.reachable,
                        eligible,
                        answer.matched,
                        answer.residual,
                        accepted,
                    )
                )
            if accepted:
                return vid, answer
        return None

    def _close_loop(self, old_view: int, code: Code) -> None:
        assert self.cn is not None and self.crv is not None
        on = self.atlas.views.owner_of(old_view)
        previous_cn, previous_crv = self.cn, self.crv
        self._link(previous_cn, previous_crv, on, old_view)
        self.atlas.record_transition(previous_crv, old_view, self._trail)
        self.loop_closed.emit(LoopClosed(old_view, on, previous_cn, self.step))
        # The simple surgery: is CN one of ON's entrances under another id?
        self._surgery(previous_cn, previous_crv, on)
        self._set_location(self.atlas.views.owner_of(old_view), old_view)

    def _surgery(self, cn: int, crv: int, on: int) -> int:
        """Merge CN with the neighbourhood of an entrance of ON whose view shows the same
        place as CRV; with deep surgery, continue over entrances and exits."""
        entrances = [
            e for e in sorted(self.atlas.neighbourhood(on).entrances) if e.neighbourhood != cn
        ]
        same = self._same_place(crv, [e.view for e in entrances])
        for entrance, ok in zip(entrances, same, strict=True):
            if not ok or entrance.neighbourhood not in self.atlas:
                continue
            cn = self._merge(entrance.neighbourhood, cn, crv, entrance.view)
            if self.options.deep_surgery:
                cn = self._deep_surgery(cn)
            break
        return cn

    def _deep_surgery(self, nid: int) -> int:
        """Merge neighbourhoods that enter (or are exits of) ``nid`` through views that show
        the same place: they are one place under two ids."""
        changed = True
        while changed and nid in self.atlas:
            changed = False
            n = self.atlas.neighbourhood(nid)
            for group in (sorted(n.entrances), sorted(n.exits)):
                pair = self._equivalent_pair(group)
                if pair is not None:
                    a, b = pair
                    kept = self._merge(a.neighbourhood, b.neighbourhood, a.view, b.view)
                    nid = kept if nid in (a.neighbourhood, b.neighbourhood) else nid
                    changed = True
                    break
        return nid

    def _equivalent_pair(self, links: Sequence[Link]) -> tuple[Link, Link] | None:
        for i, a in enumerate(links):
            others = [b for b in links[i + 1 :] if b.neighbourhood != a.neighbourhood]
            same = self._same_place(a.view, [b.view for b in others])
            for b, ok in zip(others, same, strict=True):
                if ok:
                    return a, b
        return None

    def _same_place(self, view: int, others: Sequence[int]) -> list[bool]:
        """Whether each RV of ``others`` shows the same place as RV ``view``.

        The paper's surgery asks only for no heavy change. With ``merge_test = "closure"``
        a merge needs what a loop closure needs: the loop-closure filters keep the pair and
        TR reaches one view from the other (either way), since one wrong merge folds the atlas.
        """
        if not others:
            return []
        code = self.atlas.code(view)
        codes = [self.atlas.code(o) for o in others]
        limit = self.options.merge_max_score
        same = [not d.heavy and d.score <= limit for d in self.thc.compare_many(code, codes)]
        if self.options.merge_test == "thc" or not any(same):
            return same
        views = self.atlas.views
        ids = np.asarray(others, dtype=np.int64)
        candidates = Candidates(ids, codes, views.compass[ids], views.steps[ids])
        keep = np.arange(len(ids), dtype=np.intp)
        for loop_filter in self.filters:
            if not len(keep):
                break
            keep = keep[loop_filter.select(code, views.step_of(view), candidates.take(keep))]
        kept = set(keep.tolist())
        return [
            ok
            and i in kept
            and (
                self.memory.reachable(code, codes[i]).reachable
                or self.memory.reachable(codes[i], code).reachable
            )
            for i, ok in enumerate(same)
        ]

    def _merge(self, a: int, b: int, evidence_a: int, evidence_b: int) -> int:
        """Merge the younger of ``a`` and ``b`` into the older; return the one kept."""
        kept, removed = (a, b) if a < b else (b, a)
        ev_kept, ev_removed = (evidence_a, evidence_b) if a < b else (evidence_b, evidence_a)
        self.atlas.merge(kept, removed)
        if self.cn == removed:
            self.cn = kept
        self.neighbourhoods_merged.emit(
            NeighbourhoodsMerged(kept, removed, ev_kept, ev_removed, self.step)
        )
        return kept

    def _link(self, source: int, source_view: int, target: int, target_view: int) -> None:
        if self.atlas.link(source, source_view, target, target_view):
            self.link_added.emit(LinkAdded(source, source_view, target, target_view, self.step))

    # -- localisation -----------------------------------------------------------------

    def _localise_frozen(self, code: Code, heavy: bool) -> str:
        """Track {CN, CRV} without changing the model; ``lost`` when nothing reaches CV."""
        if self.cn is not None and self.crv is not None:
            found = self._reaching(self._local_views(), code)
            if found is not None:
                self._move_crv(found)
                return "stay"
            n = self.atlas.neighbourhood(self.cn)
            found = self._reaching(n.views, code)
            if found is not None:
                self._move_crv(found)
                return "stay"
            for link in sorted(n.exits):
                if self._reaching([link.view], code) is not None:
                    self._set_location(link.neighbourhood, link.view)
                    return "exit"
        found_view = self.search_loop_closure(code, exclude=None)
        if found_view is not None:
            self._set_location(self.atlas.views.owner_of(found_view), found_view)
            return "loop-closed"
        # Nothing shows where CV is: follow the view graph when TR could not judge CV at all.
        found = None if self.crv is None else self._predicted()
        if found is not None:
            self._move_crv(found)
            return "stay"
        self.crv = None
        return "lost"

    def _move_crv(self, vid: int, *, previous: bool = False) -> None:
        """CRV becomes ``vid``: an RV that reaches CV, or (``previous``) the previous view's RV,
        one command behind CV. The view graph records the commands from the old CRV to it."""
        if vid == self.crv:
            return
        trail = self._trail[:-1] if previous else self._trail
        if self.crv is not None and not self.frozen:
            self.atlas.record_transition(self.crv, vid, trail)
        self._trail = self._trail[-1:] if previous else []
        self.crv = vid

    def _set_location(self, nid: int, vid: int) -> None:
        """The robot is in neighbourhood ``nid`` at RV ``vid``, having just entered it."""
        self.cn, self.crv = nid, vid
        self._entry_view = vid
        self._trail = []

    def _finish(self, outcome: str, heavy: bool) -> StepOutcome:
        if self.options.check_invariants:
            self.check()
        lost = outcome == "lost"
        cn = None if lost else self.cn
        crv = None if lost else self.crv
        self.localised.emit(Localised(cn, crv, self.step))
        self.step_done.emit(LearnerStepDone(self.step, heavy, outcome))
        return StepOutcome(outcome, heavy, cn, crv)

    # -- state ------------------------------------------------------------------------

    def check(self) -> None:
        """Check the atlas's invariants and that CN and CRV exist, CRV in CN.

        Raises:
            AtlasInvariantError: naming the broken invariant.
        """
        from viewatlas.learning.atlas import AtlasInvariantError

        self.atlas.check()
        if self.cn is None or self.cn not in self.atlas:
            raise AtlasInvariantError(f"CN {self.cn} is not a neighbourhood of ATLAS")
        if self.crv is not None and self.atlas.views.owner_of(self.crv) != self.cn:
            raise AtlasInvariantError(f"CRV {self.crv} is not an RV of CN {self.cn}")
        if self._entry_view is not None and self._entry_view >= len(self.atlas.views):
            raise AtlasInvariantError("the entry view is not in VIEWS")

    def state(self) -> dict[str, Any]:
        """The learner's whole state (VIEWS, ATLAS, localisation) as JSON-compatible data."""
        previous = self._previous
        return {
            "atlas": self.atlas.to_dict(),
            "step": self.step,
            "cn": self.cn,
            "crv": self.crv,
            "entry_view": self._entry_view,
            "previous_view": self._previous_view,
            "trail": [[c.turn, c.move] for c in self._trail],
            "previous": None if previous is None else previous.to_dict(),
        }

    def load_state(self, state: dict[str, Any]) -> None:
        """Restore what :meth:`state` returned.

        Raises:
            KeyError, TypeError, ValueError: ``state`` is not such a description.
        """
        self.atlas = Atlas.from_dict(state["atlas"])
        self.step = int(state["step"])
        self.cn = None if state["cn"] is None else int(state["cn"])
        self.crv = None if state["crv"] is None else int(state["crv"])
        self._entry_view = None if state["entry_view"] is None else int(state["entry_view"])
        pv = state["previous_view"]
        self._previous_view = None if pv is None else int(pv)
        self._trail = [Command(float(t), float(m)) for t, m in state.get("trail", [])]
        p = state["previous"]
        self._previous = None if p is None else Code.from_dict(p)
