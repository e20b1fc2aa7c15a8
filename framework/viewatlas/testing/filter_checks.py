"""Conformance checks of the ``loop_filters`` slot (:class:`viewatlas.core.contracts.LoopFilter`).

A loop-closure filter gets the current view's code, its step and the candidate old reference
views (:class:`~viewatlas.core.contracts.Candidates`) and returns the positions of those it keeps.
It must return a subset of the positions it was given (integers, strictly increasing, in
range), be idempotent (filtering what it kept keeps all of it), leave the candidates and the
current code unchanged, and handle an empty candidate set. Capabilities it declares add checks:

* ``"needs-compass"``: it needs the virtual compass; given a current view with no compass
  reading (``Code.compass is None``) it raises :class:`~viewatlas.core.errors.ConfigError` saying
  so. A filter that does not declare it must work with the compass off.
* ``"heading-filter"``: its option ``limit_deg`` is a limit in degrees; it keeps exactly the
  candidates whose compass heading is within the limit of the current one (differences wrapped
  to [-180, 180] degrees) and drops those without a reading.
* ``"needs-oracle"``: it asks the supervisor (``context.oracle``) and counts its calls in the
  attribute ``calls``; without an oracle its factory raises ``ConfigError``. It asks when
  several candidates remain, and keeps only candidates the oracle confirmed.

Every check is ``check_filter_*(impl, kit)`` with a :class:`FilterKit`: it builds the filter
in a :class:`~viewatlas.core.contracts.LoopFilterContext` holding a fresh
:class:`CountingOracle`, and gives the fixed synthetic searches it is run on
(:attr:`FilterKit.scenarios`).
"""

from __future__ import annotations

import dataclasses
import functools
import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np
from numpy.typing import NDArray

from viewatlas.core.contracts import ALPHABET, Candidates, Code, LoopFilterContext
from viewatlas.core.errors import ConfigError
from viewatlas.core.seeding import rng_for
from viewatlas.testing.building import KIT_LIMITS, build, kit_options, source
from viewatlas.testing.checks import ConformanceError, SlotCheck
from viewatlas.testing.kit import Checked, Kit
from viewatlas.testing.samples import copy_code

CANDIDATES = 64
"""How many candidates the kit's mixed candidate set holds."""
CURRENT_STEP = 1000
"""The step of the current view in the kit's scenarios; candidates are older."""
CURRENT_HEADING_DEG = 179.0
"""The compass reading of the kit's current view: near +-180, so that wrapping matters."""
_MIXED = f"the {CANDIDATES} mixed candidates"


class CountingOracle:
    """The kit's stand-in for the simulator's supervisor: deterministic, and it counts.

    ``oracle(current_step, candidate_step)`` answers "same place" when the candidate's step is
    not a multiple of 3. Every call is logged in :attr:`asked` and counted in :attr:`calls`.
    """

    def __init__(self) -> None:
        self.calls = 0
        self.asked: list[tuple[int, int, bool]] = []

    def __call__(self, current_step: int, candidate_step: int) -> bool:
        """Answer whether the states at the two steps are the same place."""
        answer = int(candidate_step) % 3 != 0
        self.calls += 1
        self.asked.append((int(current_step), int(candidate_step), answer))
        return answer

    def confirmed(self, current_step: int) -> set[int]:
        """The candidate steps confirmed for ``current_step`` so far."""
        return {step for cur, step, yes in self.asked if yes and cur == current_step}


@dataclass(frozen=True)
class Scenario:
    """One search the kit runs a filter on: ``what`` names it in messages."""

    what: str
    current: Code
    candidates: Candidates
    needs_compass: bool = False


# -- the kit -----------------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class FilterKit(Kit):
    """Builds loop filters, and the fixed synthetic searches they are run on.

    The candidates' arrays are writeable, as a learner's may be; so every access gives fresh
    copies (new arrays, a new list of new codes), and a filter that changes what it is given
    cannot change what the next check is given.
    """

    slot: ClassVar[str] = "loop_filters"
    needs: ClassVar[str] = "A loop filter needs select(current, current_step, candidates)."

    def context(
        self, seed: int, oracle: Callable[[int, int], bool] | None = None
    ) -> LoopFilterContext:
        """The context the kit builds filters with: the kit's command limits, the generator
        ``rng_for(seed, "loop_filters")`` and ``oracle`` (a fresh :class:`CountingOracle`
        when ``None``)."""
        return LoopFilterContext(
            KIT_LIMITS, rng_for(seed, self.slot), CountingOracle() if oracle is None else oracle
        )

    @property
    def mixed(self) -> Candidates:
        """:data:`CANDIDATES` fixed candidates: varied codes, headings all round the circle.

        Every fourth code is too uniform to be reliable (one or two singular points, one letter
        or a narrow bearing span); one candidate in seven has no compass reading (NaN). Ids are
        ``10 * position + 3``, steps increase and stay below :data:`CURRENT_STEP`.
        """
        return _fresh(self._mixed, compass=True)

    @property
    def no_compass(self) -> Candidates:
        """The :attr:`mixed` candidates with the compass off: no reading at all."""
        return _fresh(self._mixed, compass=False)

    @property
    def empty(self) -> Candidates:
        """A candidate set with no candidate."""
        return Candidates(np.empty(0, np.int64), [], np.empty(0, np.float64), np.empty(0, np.int64))

    def current(self, *, compass: bool = True, reliable: bool = True) -> Code:
        """The current view: varied (or too uniform), heading :data:`CURRENT_HEADING_DEG`
        (or no reading)."""
        heading = math.radians(CURRENT_HEADING_DEG) if compass else None
        return _code("UDTOUTDO" if reliable else "T", heading, span_deg=140.0)

    @property
    def scenarios(self) -> list[Scenario]:
        """The searches every filter is run on, in order.

        The mixed candidates with a current view that is varied, then too uniform; a single
        candidate; the mixed candidates with the compass off (current reading ``None``, every
        candidate NaN), which a filter declaring ``"needs-compass"`` is not run on.
        """
        return [
            Scenario(_MIXED, self.current(), self.mixed, needs_compass=True),
            Scenario(
                f"{_MIXED} and a too uniform current view",
                self.current(reliable=False),
                self.mixed,
                needs_compass=True,
            ),
            Scenario(
                "a single candidate", self.current(), self.mixed.take([1]), needs_compass=True
            ),
            Scenario(
                f"{_MIXED} with the compass off", self.current(compass=False), self.no_compass
            ),
        ]

    @functools.cached_property
    def _mixed(self) -> Candidates:
        rng = rng_for(0, "kit", "loop_filters")
        codes: list[Code] = []
        headings = rng.uniform(-math.pi, math.pi, CANDIDATES)
        headings[::7] = np.nan
        for i in range(CANDIDATES):
            reading = None if math.isnan(headings[i]) else float(headings[i])
            if i % 4 == 3:
                uniform = ("U", "TT", "UDTO")[(i // 4) % 3]
                codes.append(_code(uniform, reading, span_deg=5.0 if uniform == "UDTO" else 60.0))
            else:
                symbols = "".join(rng.choice(list(ALPHABET), int(rng.integers(4, 13))))
                codes.append(_code(symbols, reading, span_deg=float(rng.uniform(40.0, 170.0))))
        steps = np.sort(rng.choice(CURRENT_STEP - 1, size=CANDIDATES, replace=False))
        ids = np.arange(CANDIDATES, dtype=np.int64) * 10 + 3
        return Candidates(ids, codes, headings, steps.astype(np.int64))


def _code(symbols: str, compass: float | None, *, span_deg: float = 120.0) -> Code:
    """A code with ``symbols`` spread evenly over ``span_deg`` degrees of bearing (fov 180),
    whose outline is its symbols' points in the robot frame (``x = r cos b, y = r sin b``)."""
    n = len(symbols)
    bearings = np.linspace(-0.5, 0.5, n) * math.radians(span_deg) if n > 1 else np.zeros(n)
    ranges = 10.0 * (1.0 + 0.25 * np.sin(np.arange(n)))
    descriptors = np.column_stack([bearings, ranges]).astype(np.float32).reshape(n, 2)
    b, r = descriptors[:, 0].astype(np.float64), descriptors[:, 1].astype(np.float64)
    outline = np.column_stack([r * np.cos(b), r * np.sin(b)]).astype(np.float32).reshape(n, 2)
    return Code(symbols, descriptors, math.pi, 100.0, compass, outline)


def _fresh(candidates: Candidates, *, compass: bool) -> Candidates:
    """A copy of ``candidates`` with new arrays and new codes; with ``compass`` off, no
    candidate has a reading."""
    codes = [copy_code(c, compass=compass) for c in candidates.codes]
    readings = candidates.compass.copy() if compass else np.full(len(candidates), np.nan)
    return Candidates(candidates.ids.copy(), codes, readings, candidates.steps.copy())


# -- running select ----------------------------------------------------------------------------


def _select(loop_filter: Any, current: Code, candidates: Candidates, what: str) -> Any:
    try:
        return loop_filter.select(current, CURRENT_STEP, candidates)
    except ConformanceError:
        raise
    except Exception as exc:
        raise ConformanceError(
            f"select() on {what} raised {type(exc).__name__}: {str(exc).rstrip('.')}; a filter "
            f"must handle any candidates it is given."
        ) from None


def _positions(result: Any, n: int, what: str) -> NDArray[np.intp]:
    """Check that ``result`` is a subset of ``range(n)`` as increasing integer positions."""
    if not isinstance(result, np.ndarray):
        raise ConformanceError(
            f"select() on {what} returned a {type(result).__name__}; return a 1-D numpy array "
            f"of positions into the candidates (np.intp)."
        )
    if result.ndim != 1 or result.dtype.kind not in "iu":
        raise ConformanceError(
            f"select() on {what} returned an array of dtype {result.dtype} and shape "
            f"{result.shape}; return a 1-D array of integer positions (np.intp), for example "
            f"np.flatnonzero(mask)."
        )
    positions = result.astype(np.intp)
    outside = np.flatnonzero((positions < 0) | (positions >= n))
    if outside.size:
        raise ConformanceError(
            f"select() on {what} returned position {int(positions[outside[0]])}, which is not a "
            f"candidate (there are {n}); return a subset of the positions it was given, "
            f"range(len(candidates)), never new ones."
        )
    back = np.flatnonzero(np.diff(positions) <= 0)
    if back.size:
        i = int(back[0])
        raise ConformanceError(
            f"select() on {what} returned positions that are not strictly increasing (index "
            f"{i} is {int(positions[i])}, index {i + 1} is {int(positions[i + 1])}); return "
            f"them sorted and without repeats, for example np.flatnonzero(mask)."
        )
    return positions


def _kept(loop_filter: Any, current: Code, candidates: Candidates, what: str) -> NDArray[np.intp]:
    """The positions ``select`` keeps, checked by :func:`_positions`."""
    return _positions(_select(loop_filter, current, candidates, what), len(candidates), what)


def _scenarios(impl: Checked, kit: FilterKit) -> list[Scenario]:
    """The kit's scenarios, but those with the compass off for a filter that needs it."""
    needs_compass = "needs-compass" in source(impl, kit.slot).capabilities
    return [s for s in kit.scenarios if s.needs_compass or not needs_compass]


def _select_in(loop_filter: Any, scenario: Scenario) -> Any:
    """``select`` on a scenario; a ConfigError with the compass off gets a hint."""
    try:
        return _select(loop_filter, scenario.current, scenario.candidates, scenario.what)
    except ConformanceError as exc:
        if scenario.needs_compass or "raised ConfigError" not in str(exc):
            raise
        raise ConformanceError(
            f"{exc} A filter that needs the compass must declare the capability 'needs-compass'."
        ) from None


# -- the checks --------------------------------------------------------------------------------


def check_filter_builds(impl: Checked, kit: FilterKit) -> None:
    """Check that the filter builds from the kit's options and has ``select``.

    Raises:
        ConformanceError: the factory raised, or its result has no callable ``select``.
    """
    kit.build(impl)


def check_filter_returns_subset(impl: Checked, kit: FilterKit) -> None:
    """Check that ``select`` returns a subset of its input positions on every kit scenario.

    The result must be a 1-D integer numpy array, strictly increasing, every position in
    ``range(len(candidates))``. A filter that does not declare ``"needs-compass"`` is also
    run with the compass off.

    Raises:
        ConformanceError: a result is not such an array, or ``select`` raised.
    """
    loop_filter = kit.build(impl)
    for scenario in _scenarios(impl, kit):
        _positions(_select_in(loop_filter, scenario), len(scenario.candidates), scenario.what)


def check_filter_idempotent(impl: Checked, kit: FilterKit) -> None:
    """Check that filtering what ``select`` kept keeps all of it again.

    For every kit scenario, ``select`` on ``candidates.take(kept)`` must return
    ``arange(len(kept))``, with the same filter object (as a learner calls it step after step).

    Raises:
        ConformanceError: the second pass drops or reorders candidates the first one kept.
    """
    loop_filter = kit.build(impl)
    for scenario in _scenarios(impl, kit):
        first = _positions(
            _select_in(loop_filter, scenario), len(scenario.candidates), scenario.what
        )
        kept = scenario.candidates.take(first)
        again = _kept(
            loop_filter,
            scenario.current,
            kept,
            f"the {len(kept)} candidates it kept of {scenario.what}",
        )
        if not np.array_equal(again, np.arange(len(kept))):
            dropped = sorted(set(range(len(kept))) - set(again.tolist()))
            raise ConformanceError(
                f"select() is not idempotent: on {scenario.what} it kept {len(kept)}, and on "
                f"those it kept only {len(again)} (it dropped the ids "
                f"{kept.ids[dropped][:8].tolist()}); a filter must keep every candidate it "
                f"kept before, so decide from each candidate and the current view, not from "
                f"the size or order of the set."
            )


def check_filter_does_not_mutate(impl: Checked, kit: FilterKit) -> None:
    """Check that ``select`` changes neither the candidates nor the current code.

    The candidates' arrays are writeable (as a learner's may be): the ids, compass readings and
    steps must be unchanged afterwards, ``codes`` must hold the same code objects in the same
    order, and every code (the current one too) the same symbols, descriptors and outline.

    Raises:
        ConformanceError: something the filter was given changed; the message names it.
    """
    loop_filter = kit.build(impl)
    # the kit gives fresh copies: a second set of scenarios is what the first one was given
    for scenario, then in zip(_scenarios(impl, kit), _scenarios(impl, kit), strict=True):
        codes = list(scenario.candidates.codes)
        _select_in(loop_filter, scenario)
        changed = _change(scenario, then, codes)
        if changed:
            raise ConformanceError(
                f"select() on {scenario.what} changed {changed}; a filter must not change what "
                f"it is given: work on a copy (np.subtract(a, b) instead of a -= b, sorted() "
                f"instead of .sort())."
            )


def _change(scenario: Scenario, then: Scenario, codes: list[Code]) -> str | None:
    """What ``select`` changed of the scenario, which was ``then`` and held ``codes``."""
    given = scenario.candidates
    for name in ("ids", "compass", "steps"):
        if not np.array_equal(getattr(given, name), getattr(then.candidates, name), equal_nan=True):
            return f"candidates.{name}"
    now = list(given.codes)
    if len(now) != len(codes) or any(a is not b for a, b in zip(now, codes, strict=True)):
        return "candidates.codes (reordered, added or removed codes)"
    for i, (a, b) in enumerate(zip(now, then.candidates.codes, strict=True)):
        if not a.equals(b):
            return f"the code of candidate {i}"
    return None if scenario.current.equals(then.current) else "the current code"


def check_filter_handles_empty(impl: Checked, kit: FilterKit) -> None:
    """Check that ``select`` on no candidates returns an empty integer array.

    Raises:
        ConformanceError: ``select`` raised, or returned something other than no positions.
    """
    _kept(kit.build(impl), kit.current(), kit.empty, "an empty candidate set")


def check_filter_needs_compass(impl: Checked, kit: FilterKit) -> None:
    """Check that a filter declaring ``"needs-compass"`` refuses a view without a reading.

    Given a current code with ``compass=None`` (the compass is off), ``select`` must raise
    :class:`~viewatlas.core.errors.ConfigError` whose message names the compass, so that the run
    stops with one sentence telling the user to turn it on.

    Raises:
        ConformanceError: ``select`` returned, or raised another exception.
    """
    loop_filter = kit.build(impl)
    try:
        loop_filter.select(kit.current(compass=False), CURRENT_STEP, kit.no_compass)
    except ConfigError as exc:
        if "compass" not in str(exc).lower():
            raise ConformanceError(
                f"select() on a current view without compass raised ConfigError({exc!s}), "
                f"which does not mention the compass; say that the filter needs the compass "
                f"on (compass.enabled = true)."
            ) from None
        return
    except Exception as exc:
        raise ConformanceError(
            f"select() on a current view without compass raised {type(exc).__name__}: {exc}; "
            f"a filter declaring 'needs-compass' must raise viewatlas.core.errors.ConfigError "
            f"saying it needs the compass on (compass.enabled = true)."
        ) from None
    raise ConformanceError(
        "select() accepted a current view without compass reading (compass=None), but the "
        "filter declares 'needs-compass'; raise viewatlas.core.errors.ConfigError saying it needs "
        "the compass on (compass.enabled = true)."
    )


def check_filter_heading_limit(impl: Checked, kit: FilterKit) -> None:
    """Check that a ``"heading-filter"`` keeps exactly the candidates within ``limit_deg``.

    With its default ``limit_deg`` and with 45 degrees, and a current heading of 179 degrees:
    candidates whose heading differs (wrapped to [-180, 180]) by at most 0.9 of the limit must
    be kept, those differing by 1.1 of it or more, or with no reading (NaN), dropped. Some
    candidate headings are given past +-180 or shifted by whole turns.

    Raises:
        ConformanceError: the options have no ``limit_deg``, or a candidate is kept or dropped
            wrongly; the message names its heading.
    """
    src = source(impl, kit.slot)
    base = kit_options(src.options, kit.options, src.where)
    default_limit = getattr(base, "limit_deg", None)
    if (
        not dataclasses.is_dataclass(base)
        or isinstance(base, type)
        or not isinstance(default_limit, int | float)
    ):
        raise ConformanceError(
            f"{src.where} declares 'heading-filter' but its options have no number 'limit_deg'; "
            f"a heading filter's limit is its option limit_deg, in degrees."
        )
    for limit in (float(default_limit), 45.0):
        loop_filter = kit.build(impl, options=dataclasses.replace(base, limit_deg=limit))
        inside = [0.0, 0.5 * limit, -0.5 * limit, 0.9 * limit, -0.9 * limit]
        inside += [0.9 * limit + 360.0, -0.5 * limit - 720.0]
        outside = [1.1 * limit, -1.1 * limit, 2.0 * limit, 180.0, -1.1 * limit + 360.0]
        offsets = [*inside, *outside, math.nan]
        headings = [math.radians(CURRENT_HEADING_DEG + o) for o in offsets]
        candidates = Candidates(
            np.arange(len(offsets), dtype=np.int64) * 7 + 1,
            [_code("UDTOUDTO", None if math.isnan(h) else h, span_deg=150.0) for h in headings],
            np.array(headings, dtype=np.float64),
            np.arange(len(offsets), dtype=np.int64) * 5 + 2,
        )
        what = f"candidates around a current heading of {CURRENT_HEADING_DEG} deg"
        kept = set(_kept(loop_filter, kit.current(), candidates, what).tolist())
        for i, offset in enumerate(offsets):
            if math.isnan(offset):
                if i in kept:
                    raise ConformanceError(
                        f"with limit_deg = {limit:g}, candidate {i} has no compass reading "
                        f"(NaN) but was kept; drop candidates without a reading."
                    )
                continue
            apart = abs((offset + 180.0) % 360.0 - 180.0)
            where = (
                f"with limit_deg = {limit:g}, candidate {i} at heading "
                f"{CURRENT_HEADING_DEG + offset:g} deg, {apart:g} deg from the current "
                f"{CURRENT_HEADING_DEG:g} deg"
            )
            wrapping = "wrapping differences to [-180, 180] degrees"
            if apart <= 0.9 * limit and i not in kept:
                raise ConformanceError(
                    f"{where}, was dropped; keep candidates within limit_deg, {wrapping}."
                )
            if apart >= 1.1 * limit and i in kept:
                raise ConformanceError(
                    f"{where}, was kept; drop candidates whose heading differs by more than "
                    f"limit_deg, {wrapping}."
                )


def check_filter_needs_oracle(impl: Checked, kit: FilterKit) -> None:
    """Check that a filter declaring ``"needs-oracle"`` asks the oracle and counts its calls.

    Without an oracle (``context.oracle is None``) its factory must raise
    :class:`~viewatlas.core.errors.ConfigError`. With the kit's :class:`CountingOracle`, on the
    mixed candidates (a doubtful case: many remain) it must call the oracle at least once, its
    attribute ``calls`` must equal the oracle's own count, and every candidate it keeps must
    be one the oracle confirmed.

    Raises:
        ConformanceError: the factory builds without an oracle, or the calls are not asked,
            not counted, or their answers not followed.
    """
    src = source(impl, kit.slot)
    try:
        src.factory(
            kit_options(src.options, kit.options, src.where),
            dataclasses.replace(kit.context(kit.seed), oracle=None),
        )
    except ConfigError:
        pass
    except Exception as exc:
        raise ConformanceError(
            f"{src.where} without an oracle raised {type(exc).__name__}: {exc}; a filter "
            f"declaring 'needs-oracle' must raise viewatlas.core.errors.ConfigError when "
            f"context.oracle is None (it cannot run on replayed logs)."
        ) from None
    else:
        raise ConformanceError(
            f"{src.where} built without an oracle (context.oracle is None) but declares "
            f"'needs-oracle'; raise viewatlas.core.errors.ConfigError saying it needs the "
            f"simulator's oracle."
        )
    oracle = CountingOracle()
    loop_filter = build(impl, kit.slot, kit.context(kit.seed, oracle), kit.options, needs=kit.needs)
    if not isinstance(getattr(loop_filter, "calls", None), int):
        raise ConformanceError(
            f"{src.where} declares 'needs-oracle' but has no int attribute 'calls'; count the "
            f"oracle's calls in it (the run reports it)."
        )
    candidates = kit.mixed
    kept = _kept(loop_filter, kit.current(), candidates, _MIXED)
    if oracle.calls == 0:
        raise ConformanceError(
            f"select() on {_MIXED} (a doubtful case: many candidates) never called the oracle; a "
            f"filter declaring 'needs-oracle' asks context.oracle(current_step, "
            f"candidate_step)."
        )
    if loop_filter.calls != oracle.calls:
        raise ConformanceError(
            f"select() on {_MIXED} called the oracle {oracle.calls} times but its attribute "
            f"'calls' says {loop_filter.calls!r}; count every call (the run reports it)."
        )
    confirmed = oracle.confirmed(CURRENT_STEP)
    for position in kept.tolist():
        step = int(candidates.steps[position])
        if step not in confirmed:
            raise ConformanceError(
                f"select() on {_MIXED} kept candidate {position} (step {step}), which the oracle "
                f"did not confirm; keep only candidates the oracle confirms."
            )


# -- the catalogue -----------------------------------------------------------------------------

KIT = FilterKit
"""The kit the ``loop_filters`` checks take."""

CHECKS: tuple[SlotCheck, ...] = tuple(
    SlotCheck.of("loop_filters", check, **how)
    for check, how in (
        (check_filter_builds, {"gate": True}),
        (check_filter_returns_subset, {}),
        (check_filter_idempotent, {}),
        (check_filter_does_not_mutate, {}),
        (check_filter_handles_empty, {}),
        (check_filter_needs_compass, {"requires": ("needs-compass",)}),
        (check_filter_heading_limit, {"requires": ("heading-filter",)}),
        (check_filter_needs_oracle, {"requires": ("needs-oracle",)}),
    )
)
"""The checks of the ``loop_filters`` slot, in the order they run."""


__all__ = [
    "CANDIDATES",
    "CHECKS",
    "CURRENT_HEADING_DEG",
    "CURRENT_STEP",
    "KIT",
    "CountingOracle",
    "FilterKit",
    "Scenario",
    "check_filter_builds",
    "check_filter_does_not_mutate",
    "check_filter_handles_empty",
    "check_filter_heading_limit",
    "check_filter_idempotent",
    "check_filter_needs_compass",
    "check_filter_needs_oracle",
    "check_filter_returns_subset",
]
