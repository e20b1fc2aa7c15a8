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

Every check takes ``(impl_or_factory, options=None)``: a registered implementation or a bare
factory ``factory(options, context)``. The kit builds filters with :func:`make_filter` in the
context :func:`make_context` gives (with the kit's :class:`CountingOracle`), and runs them on
the fixed synthetic candidates of :func:`filter_scenarios`.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from viewatlas.core.contracts import (
    ALPHABET,
    Candidates,
    Code,
    CommandLimits,
    LoopFilter,
    LoopFilterContext,
)
from viewatlas.core.errors import ConfigError, PluginError
from viewatlas.core.registry import Implementation
from viewatlas.core.seeding import rng_for
from viewatlas.host import check_contract
from viewatlas.testing.building import kit_options, source
from viewatlas.testing.checks import ConformanceError, SlotCheck

FilterSource = Implementation | Callable[..., Any]
"""A registered loop-filter implementation, or a bare factory ``factory(options, context)``."""

KIT_LIMITS = CommandLimits.for_world(100.0, 4.0, 0.03)
"""The command limits of the kit's context: the paper's, in a workspace of size 100."""

CURRENT_STEP = 1000
"""The step of the current view in the kit's scenarios; candidates are older."""

CURRENT_HEADING_DEG = 179.0
"""The compass reading of the kit's current view: near +-180, so that wrapping matters."""


# -- the oracle, the context, building filters ------------------------------------------------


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


def make_context(
    *, seed: int = 0, oracle: Callable[[int, int], bool] | None = None
) -> LoopFilterContext:
    """The :class:`LoopFilterContext` the kit builds filters with.

    Args:
        seed: the run's seed; the filter's generator is ``rng_for(seed, "loop_filters")``.
        oracle: the supervisor's oracle; ``None`` for none (use :class:`CountingOracle` for
            the kit's).
    """
    return LoopFilterContext(KIT_LIMITS, rng_for(seed, "loop_filters"), oracle)


def make_filter(
    impl_or_factory: FilterSource,
    options: object = None,
    *,
    seed: int = 0,
    oracle: Callable[[int, int], bool] | None = None,
) -> LoopFilter:
    """Build a loop filter the way a run would, for checking it.

    Args:
        impl_or_factory: a registered implementation, or a bare factory (its ``Options``
            attribute, if any, gives the default options).
        options: an options instance, a mapping of option values, or ``None`` for defaults.
        seed: the seed of the filter's generator.
        oracle: the oracle in the context; a fresh :class:`CountingOracle` when ``None``.

    Raises:
        ConformanceError: the factory raised, or built something that is not a loop filter.
    """
    src = source(impl_or_factory, "loop filter")
    factory, options_type, where = src.factory, src.options, src.where
    opts = kit_options(options_type, options, where)
    context = make_context(seed=seed, oracle=CountingOracle() if oracle is None else oracle)
    try:
        component = factory(opts, context)
    except Exception as exc:
        raise ConformanceError(
            f"{where} does not build: factory(options, context) raised {type(exc).__name__}: "
            f"{exc}; it must build from its default options and a LoopFilterContext."
        ) from None
    try:
        check_contract("loop_filters", where, component)
    except PluginError as exc:
        raise ConformanceError(
            f"{exc} A loop filter needs select(current, current_step, candidates)."
        ) from None
    result: LoopFilter = component
    return result


# -- the kit's candidates ----------------------------------------------------------------------


def kit_code(
    symbols: str,
    compass: float | None,
    *,
    span_deg: float = 120.0,
    range_: float = 10.0,
) -> Code:
    """A code with ``symbols`` spread evenly over ``span_deg`` degrees of bearing (fov 180),
    whose outline is its symbols' points in the robot frame (``x = r cos b, y = r sin b``)."""
    n = len(symbols)
    bearings = np.linspace(-0.5, 0.5, n) * math.radians(span_deg) if n > 1 else np.zeros(n)
    ranges = range_ * (1.0 + 0.25 * np.sin(np.arange(n)))
    descriptors = np.column_stack([bearings, ranges]).astype(np.float32).reshape(n, 2)
    b, r = descriptors[:, 0].astype(np.float64), descriptors[:, 1].astype(np.float64)
    outline = np.column_stack([r * np.cos(b), r * np.sin(b)]).astype(np.float32).reshape(n, 2)
    return Code(symbols, descriptors, math.pi, 100.0, compass, outline)


def kit_candidates(count: int = 64, seed: int = 0, *, compass: bool = True) -> Candidates:
    """Fixed synthetic candidates: varied codes, headings all round the circle, some NaN.

    Every fourth code is too uniform to be reliable (one or two singular points, one letter
    or a narrow bearing span); one candidate in seven has no compass reading. Ids are
    ``10 * position + 3``, steps increase and stay below :data:`CURRENT_STEP`. The arrays are
    writeable, as a learner's may be.
    """
    rng = rng_for(seed, "kit", "loop_filters")
    codes: list[Code] = []
    headings = rng.uniform(-math.pi, math.pi, count)
    headings[::7] = np.nan
    if not compass:
        headings[:] = np.nan
    for i in range(count):
        reading = None if math.isnan(headings[i]) else float(headings[i])
        kind = i % 4
        if kind == 3:
            uniform = ("U", "TT", "UDTO")[(i // 4) % 3]
            span = 5.0 if uniform == "UDTO" else 60.0
            codes.append(kit_code(uniform, reading, span_deg=span))
        else:
            n = int(rng.integers(4, 13))
            symbols = "".join(rng.choice(list(ALPHABET), n))
            codes.append(kit_code(symbols, reading, span_deg=float(rng.uniform(40.0, 170.0))))
    return Candidates(
        ids=np.arange(count, dtype=np.int64) * 10 + 3,
        codes=codes,
        compass=headings.astype(np.float64),
        steps=np.sort(rng.choice(CURRENT_STEP - 1, size=count, replace=False)).astype(np.int64),
    )


def empty_candidates() -> Candidates:
    """A candidate set with no candidate."""
    return Candidates(
        np.empty(0, dtype=np.int64), [], np.empty(0, dtype=np.float64), np.empty(0, dtype=np.int64)
    )


def current_code(*, compass: bool = True, reliable: bool = True) -> Code:
    """The kit's current view: varied (or too uniform), heading :data:`CURRENT_HEADING_DEG`."""
    heading = math.radians(CURRENT_HEADING_DEG) if compass else None
    return kit_code("UDTOUTDO" if reliable else "T", heading, span_deg=140.0)


@dataclass(frozen=True)
class Scenario:
    """One search the kit runs a filter on: ``what`` names it in messages."""

    what: str
    current: Code
    candidates: Candidates
    needs_compass: bool = False


def filter_scenarios() -> list[Scenario]:
    """The searches every filter is run on, in order.

    The mixed candidates with a current view that is varied, then too uniform; a single
    candidate; the mixed candidates with the compass off (current reading ``None``, every
    candidate NaN), which a filter declaring ``"needs-compass"`` is not run on.
    """
    mixed = kit_candidates()
    return [
        Scenario("the 64 mixed candidates", current_code(), mixed, needs_compass=True),
        Scenario(
            "the 64 mixed candidates and a too uniform current view",
            current_code(reliable=False),
            mixed,
            needs_compass=True,
        ),
        Scenario("a single candidate", current_code(), mixed.take([1]), needs_compass=True),
        Scenario(
            "the 64 mixed candidates with the compass off",
            current_code(compass=False),
            kit_candidates(compass=False),
        ),
    ]


# -- running select ----------------------------------------------------------------------------


def _select(
    loop_filter: LoopFilter, current: Code, step: int, candidates: Candidates, what: str
) -> Any:
    try:
        return loop_filter.select(current, step, candidates)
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
        bad = int(positions[outside[0]])
        raise ConformanceError(
            f"select() on {what} returned position {bad}, which is not a candidate (there are "
            f"{n}); return a subset of the positions it was given, range(len(candidates)), "
            f"never new ones."
        )
    steps = np.diff(positions)
    back = np.flatnonzero(steps <= 0)
    if back.size:
        i = int(back[0])
        raise ConformanceError(
            f"select() on {what} returned positions that are not strictly increasing (index "
            f"{i} is {int(positions[i])}, index {i + 1} is {int(positions[i + 1])}); return "
            f"them sorted and without repeats, for example np.flatnonzero(mask)."
        )
    return positions


def _scenarios_for(capabilities: Iterable[str]) -> list[Scenario]:
    needs_compass = "needs-compass" in set(capabilities)
    return [s for s in filter_scenarios() if s.needs_compass or not needs_compass]


def _select_in(loop_filter: LoopFilter, scenario: Scenario) -> Any:
    """``select`` on a scenario; a ConfigError with the compass off gets a hint."""
    try:
        return _select(
            loop_filter, scenario.current, CURRENT_STEP, scenario.candidates, scenario.what
        )
    except ConformanceError as exc:
        if scenario.needs_compass or "raised ConfigError" not in str(exc):
            raise
        raise ConformanceError(
            f"{exc} A filter that needs the compass must declare the capability 'needs-compass'."
        ) from None


# -- the checks --------------------------------------------------------------------------------


def check_filter_builds(impl_or_factory: FilterSource, options: object = None) -> None:
    """Check that the filter builds from its default options and has ``select``.

    Raises:
        ConformanceError: the factory raised, or its result has no callable ``select``.
    """
    make_filter(impl_or_factory, options)


def check_filter_returns_subset(impl_or_factory: FilterSource, options: object = None) -> None:
    """Check that ``select`` returns a subset of its input positions on every kit scenario.

    The result must be a 1-D integer numpy array, strictly increasing, every position in
    ``range(len(candidates))``. A filter that does not declare ``"needs-compass"`` is also
    run with the compass off.

    Raises:
        ConformanceError: a result is not such an array, or ``select`` raised.
    """
    capabilities = source(impl_or_factory, "loop filter").capabilities
    loop_filter = make_filter(impl_or_factory, options)
    for scenario in _scenarios_for(capabilities):
        _positions(_select_in(loop_filter, scenario), len(scenario.candidates), scenario.what)


def check_filter_idempotent(impl_or_factory: FilterSource, options: object = None) -> None:
    """Check that filtering what ``select`` kept keeps all of it again.

    For every kit scenario, ``select`` on ``candidates.take(kept)`` must return
    ``arange(len(kept))``, with the same filter object (as a learner calls it step after step).

    Raises:
        ConformanceError: the second pass drops or reorders candidates the first one kept.
    """
    capabilities = source(impl_or_factory, "loop filter").capabilities
    loop_filter = make_filter(impl_or_factory, options)
    for scenario in _scenarios_for(capabilities):
        first = _positions(
            _select_in(loop_filter, scenario), len(scenario.candidates), scenario.what
        )
        kept = scenario.candidates.take(first)
        again_what = f"the {len(kept)} candidates it kept of {scenario.what}"
        again = _positions(
            _select(loop_filter, scenario.current, CURRENT_STEP, kept, again_what),
            len(kept),
            again_what,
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


def _snapshot(current: Code, candidates: Candidates) -> tuple[Any, ...]:
    codes = list(candidates.codes)
    contents = [
        (c.symbols, c.descriptors.copy(), c.fov, c.max_range, c.compass, _outline(c)) for c in codes
    ]
    arrays = {n: getattr(candidates, n).copy() for n in ("ids", "compass", "steps")}
    head = (current.symbols, current.descriptors.copy(), current.compass, _outline(current))
    return codes, contents, arrays, head


def _outline(code: Code) -> NDArray[np.float32]:
    """A copy of the code's outline (no points when it has none)."""
    if code.outline is None:
        return np.empty((0, 2), dtype=np.float32)
    return np.array(code.outline, copy=True)


def _same(a: NDArray[Any], b: NDArray[Any]) -> bool:
    return a.shape == b.shape and bool(np.array_equal(a, b, equal_nan=a.dtype.kind == "f"))


def check_filter_does_not_mutate(impl_or_factory: FilterSource, options: object = None) -> None:
    """Check that ``select`` changes neither the candidates nor the current code.

    The candidates' arrays are writeable (as a learner's may be): the ids, compass readings and
    steps must be unchanged afterwards, ``codes`` must hold the same code objects in the same
    order, and every code (the current one too) the same symbols, descriptors and outline.

    Raises:
        ConformanceError: something the filter was given changed; the message names it.
    """
    capabilities = source(impl_or_factory, "loop filter").capabilities
    loop_filter = make_filter(impl_or_factory, options)
    for scenario in _scenarios_for(capabilities):
        current, candidates = scenario.current, scenario.candidates
        codes, contents, arrays, head = _snapshot(current, candidates)
        _select_in(loop_filter, scenario)
        fix = "work on a copy (np.subtract(a, b) instead of a -= b, sorted() instead of .sort())"
        for name, before in arrays.items():
            if not _same(before, getattr(candidates, name)):
                raise ConformanceError(
                    f"select() on {scenario.what} changed candidates.{name}; a filter must not "
                    f"change what it is given: {fix}."
                )
        now = list(candidates.codes)
        if len(now) != len(codes) or any(a is not b for a, b in zip(now, codes, strict=True)):
            raise ConformanceError(
                f"select() on {scenario.what} changed candidates.codes (reordered, added or "
                f"removed codes); a filter must not change what it is given: {fix}."
            )
        for i, (code, (symbols, descriptors, fov, max_range, compass, points)) in enumerate(
            zip(now, contents, strict=True)
        ):
            if (
                (code.symbols, code.fov, code.max_range, code.compass)
                != (symbols, fov, max_range, compass)
                or not _same(descriptors, code.descriptors)
                or not _same(points, _outline(code))
            ):
                raise ConformanceError(
                    f"select() on {scenario.what} changed the code of candidate {i}; a filter "
                    f"must not change what it is given: {fix}."
                )
        if (
            current.symbols != head[0]
            or not _same(head[1], current.descriptors)
            or not _same(head[3], _outline(current))
        ):
            raise ConformanceError(
                f"select() on {scenario.what} changed the current code; a filter must not "
                f"change what it is given: {fix}."
            )


def check_filter_handles_empty(impl_or_factory: FilterSource, options: object = None) -> None:
    """Check that ``select`` on no candidates returns an empty integer array.

    Raises:
        ConformanceError: ``select`` raised, or returned something other than no positions.
    """
    loop_filter = make_filter(impl_or_factory, options)
    what = "an empty candidate set"
    _positions(
        _select(loop_filter, current_code(), CURRENT_STEP, empty_candidates(), what), 0, what
    )


def check_filter_needs_compass(impl_or_factory: FilterSource, options: object = None) -> None:
    """Check that a filter declaring ``"needs-compass"`` refuses a view without a reading.

    Given a current code with ``compass=None`` (the compass is off), ``select`` must raise
    :class:`~viewatlas.core.errors.ConfigError` whose message names the compass, so that the run
    stops with one sentence telling the user to turn it on.

    Raises:
        ConformanceError: ``select`` returned, or raised another exception.
    """
    loop_filter = make_filter(impl_or_factory, options)
    candidates = kit_candidates(compass=False)
    try:
        loop_filter.select(current_code(compass=False), CURRENT_STEP, candidates)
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


def _heading_candidates(current_deg: float, offsets_deg: list[float]) -> Candidates:
    headings = [
        math.radians(current_deg + o) if math.isfinite(o) else math.nan for o in offsets_deg
    ]
    codes = [kit_code("UDTOUDTO", None if math.isnan(h) else h, span_deg=150.0) for h in headings]
    n = len(codes)
    return Candidates(
        np.arange(n, dtype=np.int64) * 7 + 1,
        codes,
        np.array(headings, dtype=np.float64),
        np.arange(n, dtype=np.int64) * 5 + 2,
    )


def _wrapped_deg(offset: float) -> float:
    return abs((offset + 180.0) % 360.0 - 180.0)


def check_filter_heading_limit(impl_or_factory: FilterSource, options: object = None) -> None:
    """Check that a ``"heading-filter"`` keeps exactly the candidates within ``limit_deg``.

    With its default ``limit_deg`` and with 45 degrees, and a current heading of 179 degrees:
    candidates whose heading differs (wrapped to [-180, 180]) by at most 0.9 of the limit must
    be kept, those differing by 1.1 of it or more, or with no reading (NaN), dropped. Some
    candidate headings are given past +-180 or shifted by whole turns.

    Raises:
        ConformanceError: the options have no ``limit_deg``, or a candidate is kept or dropped
            wrongly; the message names its heading.
    """
    src = source(impl_or_factory, "loop filter")
    options_type, where = src.options, src.where
    base = kit_options(options_type, options, where)
    default_limit = getattr(base, "limit_deg", None)
    if (
        base is None
        or not dataclasses.is_dataclass(base)
        or isinstance(base, type)
        or not isinstance(default_limit, int | float)
    ):
        raise ConformanceError(
            f"{where} declares 'heading-filter' but its options have no number 'limit_deg'; a "
            f"heading filter's limit is its option limit_deg, in degrees."
        )
    for limit in (float(default_limit), 45.0):
        opts = dataclasses.replace(base, limit_deg=limit)
        loop_filter = make_filter(impl_or_factory, opts)
        inside = [0.0, 0.5 * limit, -0.5 * limit, 0.9 * limit, -0.9 * limit]
        inside += [0.9 * limit + 360.0, -0.5 * limit - 720.0]
        outside = [1.1 * limit, -1.1 * limit, 2.0 * limit, 180.0, -1.1 * limit + 360.0]
        offsets = inside + outside + [math.nan]
        candidates = _heading_candidates(CURRENT_HEADING_DEG, offsets)
        what = f"candidates around a current heading of {CURRENT_HEADING_DEG} deg"
        kept = set(
            _positions(
                _select(loop_filter, current_code(), CURRENT_STEP, candidates, what),
                len(candidates),
                what,
            ).tolist()
        )
        for i, offset in enumerate(offsets):
            heading = CURRENT_HEADING_DEG + offset
            if math.isnan(offset):
                if i in kept:
                    raise ConformanceError(
                        f"with limit_deg = {limit:g}, candidate {i} has no compass reading "
                        f"(NaN) but was kept; drop candidates without a reading."
                    )
                continue
            apart = _wrapped_deg(offset)
            if apart <= 0.9 * limit and i not in kept:
                raise ConformanceError(
                    f"with limit_deg = {limit:g}, candidate {i} at heading {heading:g} deg, "
                    f"{apart:g} deg from the current {CURRENT_HEADING_DEG:g} deg, was dropped; "
                    f"keep candidates within limit_deg, wrapping differences to [-180, 180] "
                    f"degrees."
                )
            if apart >= 1.1 * limit and i in kept:
                raise ConformanceError(
                    f"with limit_deg = {limit:g}, candidate {i} at heading {heading:g} deg, "
                    f"{apart:g} deg from the current {CURRENT_HEADING_DEG:g} deg, was kept; "
                    f"drop candidates whose heading differs by more than limit_deg, wrapping "
                    f"differences to [-180, 180] degrees."
                )


def check_filter_needs_oracle(impl_or_factory: FilterSource, options: object = None) -> None:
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
    src = source(impl_or_factory, "loop filter")
    factory, options_type, where = src.factory, src.options, src.where
    opts = kit_options(options_type, options, where)
    try:
        factory(opts, make_context(oracle=None))
    except ConfigError:
        pass
    except Exception as exc:
        raise ConformanceError(
            f"{where} without an oracle raised {type(exc).__name__}: {exc}; a filter declaring "
            f"'needs-oracle' must raise viewatlas.core.errors.ConfigError when context.oracle is "
            f"None (it cannot run on replayed logs)."
        ) from None
    else:
        raise ConformanceError(
            f"{where} built without an oracle (context.oracle is None) but declares "
            f"'needs-oracle'; raise viewatlas.core.errors.ConfigError saying it needs the "
            f"simulator's oracle."
        )
    oracle = CountingOracle()
    loop_filter = make_filter(impl_or_factory, options, oracle=oracle)
    if not isinstance(getattr(loop_filter, "calls", None), int):
        raise ConformanceError(
            f"{where} declares 'needs-oracle' but has no int attribute 'calls'; count the "
            f"oracle's calls in it (the run reports it)."
        )
    candidates = kit_candidates()
    what = "the 64 mixed candidates"
    kept = _positions(
        _select(loop_filter, current_code(), CURRENT_STEP, candidates, what),
        len(candidates),
        what,
    )
    calls = getattr(loop_filter, "calls", None)
    if oracle.calls == 0:
        raise ConformanceError(
            f"select() on {what} (a doubtful case: many candidates) never called the oracle; a "
            f"filter declaring 'needs-oracle' asks context.oracle(current_step, "
            f"candidate_step)."
        )
    if calls != oracle.calls:
        raise ConformanceError(
            f"select() on {what} called the oracle {oracle.calls} times but its attribute "
            f"'calls' says {calls!r}; count every call (the run reports it)."
        )
    confirmed = oracle.confirmed(CURRENT_STEP)
    for position in kept.tolist():
        step = int(candidates.steps[position])
        if step not in confirmed:
            raise ConformanceError(
                f"select() on {what} kept candidate {position} (step {step}), which the oracle "
                f"did not confirm; keep only candidates the oracle confirms."
            )


# -- the catalogue ---------------------------------------------------------------------------


def _check(
    check: Callable[[FilterSource], None], *, requires: Iterable[str] = (), gate: bool = False
) -> SlotCheck:
    def run(impl: Implementation, world: object) -> None:
        check(impl)

    return SlotCheck("loop_filters", check.__name__, run, requires=frozenset(requires), gate=gate)


CHECKS: tuple[SlotCheck, ...] = (
    _check(check_filter_builds, gate=True),
    _check(check_filter_returns_subset),
    _check(check_filter_idempotent),
    _check(check_filter_does_not_mutate),
    _check(check_filter_handles_empty),
    _check(check_filter_needs_compass, requires=("needs-compass",)),
    _check(check_filter_heading_limit, requires=("heading-filter",)),
    _check(check_filter_needs_oracle, requires=("needs-oracle",)),
)
"""The checks of the ``loop_filters`` slot, in the order they run."""


__all__ = [
    "CHECKS",
    "CURRENT_HEADING_DEG",
    "CURRENT_STEP",
    "KIT_LIMITS",
    "CountingOracle",
    "FilterSource",
    "Scenario",
    "check_filter_builds",
    "check_filter_does_not_mutate",
    "check_filter_handles_empty",
    "check_filter_heading_limit",
    "check_filter_idempotent",
    "check_filter_needs_compass",
    "check_filter_needs_oracle",
    "check_filter_returns_subset",
    "current_code",
    "empty_candidates",
    "filter_scenarios",
    "kit_candidates",
    "kit_code",
    "make_context",
    "make_filter",
]
