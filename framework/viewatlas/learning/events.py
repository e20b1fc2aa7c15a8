"""Payloads of the learner's signals (psygnal, Qt style), emitted after the state changed.

Every payload is frozen; receivers must not change it. ``step`` is the index of the view in the
flow (0 for the first view, ``k`` for the view read after the k-th command), which is how the
simulator side, and only it, maps an event to a true pose.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True, slots=True)
class ViewAdded:
    """A view joined VIEWS as reference view ``view`` of neighbourhood ``neighbourhood``.

    ``step`` is the step of the flow at which that view was read (the previous view, when the
    previous view is the one added).
    """

    view: int
    neighbourhood: int
    step: int


@dataclass(frozen=True, slots=True)
class NeighbourhoodCreated:
    """A new neighbourhood was introduced into ATLAS with ``view`` as its only RV."""

    neighbourhood: int
    view: int
    step: int


@dataclass(frozen=True, slots=True)
class LinkAdded:
    """A link: an exit of ``source`` to ``{target, target_view}`` and an entrance of ``target``
    from ``{source, source_view}``."""

    source: int
    source_view: int
    target: int
    target_view: int
    step: int


@dataclass(frozen=True, slots=True)
class NeighbourhoodsMerged:
    """Neighbourhood ``removed`` was merged into ``kept``; every reference to ``removed`` now
    names ``kept``. ``evidence`` and ``evidence_other`` are the two RVs whose views showed no
    heavy change (one of each neighbourhood)."""

    kept: int
    removed: int
    evidence: int
    evidence_other: int
    step: int


@dataclass(frozen=True, slots=True)
class LoopClosed:
    """The current view (at ``step``) closed a loop with old RV ``view`` of ``neighbourhood``;
    ``previous`` was the current neighbourhood before the closure."""

    view: int
    neighbourhood: int
    previous: int
    step: int


@dataclass(frozen=True, slots=True)
class ClosureTested:
    """A loop-closure candidate was tested against the current view (at ``step``).

    Every candidate that the loop filters kept, that THC found no heavy change with (within
    ``learner.closure_max_score``) and whose score ranked it among the
    ``learner.loop_candidates`` best is reported, accepted or not, in the order tried.

    Attributes:
        step: the step of the flow (the current view).
        view: the candidate old RV.
        neighbourhood: its neighbourhood.
        score: THC's score of the pair (the weighted editorial prescription).
        reachable: TR's decision.
        eligible: whether it passed every test of a closure but the final threshold on the
            matched points (TR reaches it, within ``learner.closure_max_turn_deg``).
        matched: how many singular points (or outline points) TR matched.
        residual: TR's residual (``inf`` without an estimate).
        accepted: whether the learner accepted this candidate: the closure was made with it
            or, with ``learner.closure_confirm``, it became the candidate the following views
            must confirm (which they may not).
    """

    step: int
    view: int
    neighbourhood: int
    score: float
    reachable: bool
    eligible: bool
    matched: int
    residual: float
    accepted: bool


@dataclass(frozen=True, slots=True)
class Localised:
    """Self-localisation after a step: ``{CN, CRV}``, or ``None`` for both when the learner
    cannot localise (only when the atlas is frozen)."""

    neighbourhood: int | None
    view: int | None
    step: int


@dataclass(frozen=True, slots=True)
class LearnerStepDone:
    """The learner finished processing the view at ``step``.

    Attributes:
        step: the step of the flow.
        heavy_change: whether THC found a heavy change.
        outcome: what happened, one of ``"stay"`` (CRV reaches CV), ``"view-added"``,
            ``"exit"`` (CN changed through an exit), ``"loop-closed"``, ``"new-neighbourhood"``,
            ``"lost"`` (frozen atlas, no localisation).
    """

    step: int
    heavy_change: bool
    outcome: str
