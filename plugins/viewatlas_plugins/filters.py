"""The loop-closure filters ``uniformity``, ``compass`` and ``supervisor`` (slot ``loop_filters``).

The paper (section 3): a loop closure needs an old view with no heavy change and a positive
test on reachability, but "this condition is not enough to avoid errors completely: similar
views can be perceived as distant states of robot. To reduce the probability of these errors,
too uniform views can be filtered out from the search as unreliable; next, the sensor system of
the robot can be enriched by a virtual compass (a sensor of orientation), which allows filtering
out the candidates with a strongly different orientation than a current robot orientation. As
an ultimate resource, robot can call supervisor for help in doubtful cases."

The learner passes the candidate old reference views through the filters in the order the
configuration lists them (``[loop_filters] use = [...]``); each filter returns the positions of
the candidates it keeps, in increasing order, and filtering what it kept keeps all of it again.
Their options are the tables ``[loop_filters.uniformity]``, ``[loop_filters.compass]`` and
``[loop_filters.supervisor]``.

Every filter runs on the per-step path against up to the whole of VIEWS, so ``uniformity`` and
``compass`` are single numpy passes over the candidates' arrays.

Example:
    >>> import math
    >>> from viewatlas.core.contracts import Candidates, Code, CommandLimits, LoopFilterContext
    >>> def code(symbols, compass):
    ...     bearings = np.linspace(-1.0, 1.0, len(symbols))
    ...     rows = np.column_stack([bearings, np.full(len(symbols), 5.0)]).astype(np.float32)
    ...     return Code(symbols, rows, math.pi, 50.0, compass)
    >>> codes = [code("UDTO", 0.1), code("UD", 0.2), code("UDTO", 2.0)]
    >>> candidates = Candidates(
    ...     np.arange(3), codes, np.array([0.1, 0.2, 2.0]), np.array([3, 7, 9])
    ... )
    >>> context = LoopFilterContext(CommandLimits(0.07, 3.0), np.random.default_rng(0))
    >>> Uniformity(UniformityOptions(), context).select(code("UUDT", 0.0), 10, candidates)
    array([0, 2])
    >>> CompassFilter(CompassOptions(), context).select(code("UUDT", 0.0), 10, candidates)
    array([0, 1])
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Annotated, ClassVar

import numpy as np
from numpy.typing import NDArray

from viewatlas.core.contracts import BEARING, Candidates, Code, LoopFilterContext
from viewatlas.core.errors import ConfigError
from viewatlas.core.hookspecs import hookimpl
from viewatlas.core.registry import Registry
from viewatlas.core.validation import FlagOption, finite, integer, rule, validate_options

_TAU = 2.0 * math.pi

_DENSE_IDS = 1 << 24
"""RV ids below this are cached in a dense array; larger or negative ones are not cached."""


def _none() -> NDArray[np.intp]:
    return np.empty(0, dtype=np.intp)


def _where(name: str) -> str:
    return f"loop_filters {name!r}"


# The rules of the options (module constants: an annotation is evaluated in its class's
# namespace, where a lambda would not see this module's names).
_SPAN = rule("a number of degrees in [0, 360]", lambda v: finite(v) and 0.0 <= v <= 360.0)
_LIMIT = rule("a number of degrees in (0, 180]", lambda v: finite(v) and 0.0 < v <= 180.0)


# -- uniformity ------------------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class UniformityOptions:
    """The options of ``uniformity`` (the ``[loop_filters.uniformity]`` table).

    A code is reliable when it has at least ``min_symbols`` singular points, of at least
    ``min_kinds`` distinct letters, spread over at least ``min_bearing_span_deg`` degrees of
    bearing. Any of them at 0 disables that criterion.

    Attributes:
        min_symbols: the fewest singular points of a reliable code.
        min_kinds: the fewest distinct letters (STEP_UP, STEP_DOWN, ...) of a reliable code.
        min_bearing_span_deg: the narrowest spread of bearings, degrees, of a reliable code.
    """

    min_symbols: Annotated[int, integer(0)] = 3
    min_kinds: Annotated[int, integer(0)] = 2
    min_bearing_span_deg: Annotated[float, _SPAN] = 20.0


def bearing_span(code: Code) -> float:
    """The angle (radians) that the bearings of ``code``'s singular points spread over.

    For a field of view below a full circle it is the largest bearing minus the smallest. For
    a full circle it is the shortest arc holding every bearing (``2 pi`` minus the widest gap
    between neighbouring bearings, the gap across ``+-pi`` included). 0 for fewer than two
    singular points.
    """
    if len(code.symbols) < 2:
        return 0.0
    bearings = np.asarray(code.descriptors[:, BEARING], dtype=np.float64)
    if code.fov < _TAU - 1e-9:
        return float(bearings.max() - bearings.min())
    ordered = np.sort(np.mod(bearings, _TAU))
    widest = max(float(np.diff(ordered).max()), _TAU - float(ordered[-1] - ordered[0]))
    return _TAU - widest


class Uniformity:
    """Drops candidate views too uniform to be reliable for a loop closure.

    A code is unreliable when it has fewer than ``min_symbols`` singular points, fewer than
    ``min_kinds`` distinct letters, or all its singular points within ``min_bearing_span_deg``
    of bearing: such views look alike in too many places. When the current view itself is
    unreliable no candidate is kept.

    Whether a candidate is reliable is computed once per RV id and kept in a dense array, so a
    search costs one gather over the candidates' ids. This relies on an RV id always naming the
    same code, which VIEWS guarantees (its ids are never reused): build one filter per VIEWS.

    Args:
        options: the thresholds.
        context: the filter's context (unused: the filter is deterministic).

    Raises:
        ConfigError: an option is out of range.
    """

    Options: ClassVar[type] = UniformityOptions
    capabilities: ClassVar[tuple[str, ...]] = ()

    def __init__(self, options: UniformityOptions, context: LoopFilterContext) -> None:
        validate_options(options, _where("uniformity"))
        self.options = options
        self._min_span = math.radians(options.min_bearing_span_deg)
        self._cache = np.full(0, -1, dtype=np.int8)  # by RV id: -1 unknown, 0 no, 1 reliable

    def reliable(self, code: Code) -> bool:
        """Whether ``code`` is varied enough to be trusted for a loop closure."""
        symbols = code.symbols
        if len(symbols) < self.options.min_symbols or len(set(symbols)) < self.options.min_kinds:
            return False
        return self._min_span <= 0.0 or bearing_span(code) >= self._min_span

    def select(self, current: Code, current_step: int, candidates: Candidates) -> NDArray[np.intp]:
        """The positions of the reliable candidates; none when ``current`` is unreliable."""
        if not len(candidates) or not self.reliable(current):
            return _none()
        return np.flatnonzero(self._flags(candidates))

    def _flags(self, candidates: Candidates) -> NDArray[np.bool_]:
        ids = np.asarray(candidates.ids)
        codes = candidates.codes
        if int(ids.min()) < 0 or int(ids.max()) >= _DENSE_IDS:
            return np.fromiter((self.reliable(c) for c in codes), dtype=np.bool_, count=len(ids))
        top = int(ids.max()) + 1
        if top > self._cache.shape[0]:
            grown = np.full(max(top, 2 * self._cache.shape[0], 256), -1, dtype=np.int8)
            grown[: self._cache.shape[0]] = self._cache
            self._cache = grown
        flags = self._cache[ids]  # a copy: fancy indexing
        for position in np.flatnonzero(flags < 0).tolist():
            flags[position] = self._cache[ids[position]] = self.reliable(codes[position])
        result: NDArray[np.bool_] = flags > 0
        return result


# -- compass ---------------------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class CompassOptions:
    """The options of ``compass`` (the ``[loop_filters.compass]`` table).

    Attributes:
        limit_deg: the largest difference of compass headings, degrees, between the current
            view and a candidate it keeps.
    """

    limit_deg: Annotated[float, _LIMIT] = 20.0


class CompassFilter:
    """Drops candidates whose compass heading differs from the current one by more than a limit.

    The difference is wrapped to ``[-180, 180]`` degrees, so headings of 179 and -179 degrees
    are 2 degrees apart. Candidates with no compass reading (NaN) are dropped. It needs the
    virtual compass (``compass.enabled = true``): a current view with no reading is a
    configuration error; a NaN reading (a record without a heading) keeps nothing.

    Args:
        options: the limit.
        context: the filter's context (unused: the filter is deterministic).

    Raises:
        ConfigError: the limit is not in ``(0, 180]`` degrees.
    """

    Options: ClassVar[type] = CompassOptions
    capabilities: ClassVar[tuple[str, ...]] = ("needs-compass", "heading-filter")

    def __init__(self, options: CompassOptions, context: LoopFilterContext) -> None:
        validate_options(options, _where("compass"))
        self.options = options
        self._limit = math.radians(options.limit_deg)

    def select(self, current: Code, current_step: int, candidates: Candidates) -> NDArray[np.intp]:
        """The positions of the candidates within ``limit_deg`` of the current heading.

        Raises:
            ConfigError: ``current`` has no compass reading (the compass is off).
        """
        heading = current.compass
        if heading is None:
            raise ConfigError(
                f"{_where('compass')} needs the compass on (compass.enabled = true): the "
                f"current view has no compass reading."
            )
        if not len(candidates) or math.isnan(heading):
            return _none()
        difference = np.subtract(candidates.compass, heading, dtype=np.float64)
        turns = np.multiply(difference, 1.0 / _TAU)
        np.rint(turns, out=turns)
        turns *= _TAU
        difference -= turns  # now in [-pi, pi]; NaN stays NaN and fails the test below
        np.abs(difference, out=difference)
        return np.flatnonzero(difference <= self._limit)


# -- supervisor ------------------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class SupervisorOptions:
    """The options of ``supervisor`` (the ``[loop_filters.supervisor]`` table).

    Attributes:
        max_calls_per_search: the most candidates the supervisor is asked about in one search,
            the first ones in the order given; the others are dropped.
        always_ask: ask about a single candidate too, not only when several remain.
    """

    max_calls_per_search: Annotated[int, integer(1)] = 5
    always_ask: FlagOption = False


class Supervisor:
    """Asks the supervisor (the simulator's oracle) in doubtful cases: the robot's "ultimate
    resource".

    A search is doubtful when more than one candidate reaches this filter (or always, with
    ``always_ask``). Then the first ``max_calls_per_search`` candidates are asked about, one
    oracle call each, and only those the oracle confirms as the same place are kept. A single
    candidate, when not doubtful, is kept without asking. Answers are remembered for the
    current step, so filtering the same candidates again asks nothing new. :attr:`calls`
    counts the oracle's calls over the run (the run's report states it).

    The oracle answers only "same place or not" for two steps of the flow; it is given by the
    simulator side, so the filter cannot run on replayed logs.

    Args:
        options: how many calls a search may make, and when to ask.
        context: the filter's context; ``context.oracle`` is required.

    Raises:
        ConfigError: ``context.oracle`` is ``None``, or an option is out of range.
    """

    Options: ClassVar[type] = SupervisorOptions
    capabilities: ClassVar[tuple[str, ...]] = ("needs-oracle",)

    calls: int
    """How many times the oracle was called, over the run."""

    def __init__(self, options: SupervisorOptions, context: LoopFilterContext) -> None:
        validate_options(options, _where("supervisor"))
        if context.oracle is None:
            raise ConfigError(
                f"{_where('supervisor')} needs the simulator's oracle; it cannot run on "
                f"replayed logs."
            )
        self.options = options
        self._oracle = context.oracle
        self.calls = 0
        self._step: int | None = None
        self._answers: dict[int, bool] = {}  # candidate step -> answer, for self._step

    def select(self, current: Code, current_step: int, candidates: Candidates) -> NDArray[np.intp]:
        """The positions of the candidates the supervisor confirms (or the only one)."""
        n = len(candidates)
        if n == 0 or (n == 1 and not self.options.always_ask):
            return np.arange(n, dtype=np.intp)
        if current_step != self._step:
            self._step, self._answers = current_step, {}
        asked = min(n, self.options.max_calls_per_search)
        steps = candidates.steps[:asked].tolist()
        kept = [i for i, step in enumerate(steps) if self._ask(current_step, int(step))]
        return np.asarray(kept, dtype=np.intp)

    def _ask(self, current_step: int, step: int) -> bool:
        answer = self._answers.get(step)
        if answer is None:
            self.calls += 1
            answer = self._answers[step] = bool(self._oracle(current_step, step))
        return answer


@hookimpl
def viewatlas_register_loop_filters(registry: Registry) -> None:
    """Register ``uniformity``, ``compass`` and ``supervisor``."""
    registry.add(
        "uniformity",
        Uniformity,
        options=UniformityOptions,
        summary="drops candidate views too uniform to be reliable (few or alike singular points)",
    )
    registry.add(
        "compass",
        CompassFilter,
        options=CompassOptions,
        summary="drops candidates whose compass heading differs by more than limit_deg",
        capabilities=CompassFilter.capabilities,
    )
    registry.add(
        "supervisor",
        Supervisor,
        options=SupervisorOptions,
        summary="asks the simulator's oracle in doubtful cases and counts the calls",
        capabilities=Supervisor.capabilities,
    )


__all__ = [
    "CompassFilter",
    "CompassOptions",
    "Supervisor",
    "SupervisorOptions",
    "Uniformity",
    "UniformityOptions",
    "bearing_span",
]
