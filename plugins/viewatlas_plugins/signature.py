"""The loop filter ``signature``: rotation-invariant retrieval of loop-closure candidates.

Recorded logs have no compass, and the loop-closure search would otherwise test every old RV
with THC and TR. ``signature`` keeps only the ``keep`` candidates whose outline looks most like
the current view's by a signature that does not depend on the robot's heading:

- the histogram of the outline points' ranges (where the robot stands among the walls), and
- the histogram of the distances between pairs of outline points (the shape distribution
  "D2" of Osada et al., 2002: the room's shape, whatever the heading),

both over logarithmic bins from ``min_range`` to the code's max range, each normalised to sum
1, compared by the L1 distance of their concatenation. A turn of the robot changes neither,
only what enters or leaves the field of view.

It is idempotent: the ``keep`` nearest of at most ``keep`` candidates are all of them. A code
without an outline (``view_encoder.outline_points = 0``) keeps nothing and closes no loop.

Each RV's signature is computed once and kept by RV id, so a search costs one gather and one
vectorised distance over the candidates; this relies on an RV id always naming the same code,
which VIEWS guarantees: build one filter per VIEWS.

Example:
    >>> import math
    >>> import numpy as np
    >>> from viewatlas.core.contracts import Candidates, Code, CommandLimits, LoopFilterContext
    >>> def room(width, turn):
    ...     t = np.linspace(-1.5, 1.5, 60) + turn
    ...     r = np.minimum(width / np.abs(np.cos(t)), 6.0 / np.abs(np.sin(t)))
    ...     p = np.column_stack([r * np.cos(t - turn), r * np.sin(t - turn)])
    ...     return Code("", np.empty((0, 2), np.float32), math.pi, 40.0, None,
    ...                 p.astype(np.float32))
    >>> codes = [room(3.0, 0.0), room(9.0, 0.0), room(3.0, 0.3)]
    >>> candidates = Candidates(np.arange(3), codes, np.full(3, np.nan), np.arange(3))
    >>> context = LoopFilterContext(CommandLimits(0.35, 0.5), np.random.default_rng(0))
    >>> Signature(SignatureOptions(keep=2), context).select(room(3.0, 0.1), 10, candidates)
    array([0, 2])
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Annotated, ClassVar

import numpy as np
from numpy.typing import NDArray

from viewatlas.core.contracts import Candidates, Code, LoopFilterContext
from viewatlas.core.hookspecs import hookimpl
from viewatlas.core.registry import Registry
from viewatlas.core.validation import finite, integer, rule, validate_options

_WHERE = "loop_filters 'signature'"
_DENSE_IDS = 1 << 24
"""RV ids below this are cached in a dense array; larger or negative ones are not cached."""


# (a rule is a module constant: an annotation is evaluated in its class's namespace)
_MIN_RANGE = rule("a number above 0", lambda v: finite(v) and 0 < v < 1e9)


@dataclass(frozen=True, slots=True)
class SignatureOptions:
    """The options of ``signature`` (the ``[loop_filters.signature]`` table).

    Attributes:
        keep: how many candidates it keeps, the nearest signatures.
        bins: the bins of each of the two histograms.
        min_range: the first bin starts here (the views' units); the last ends at the code's
            max range.
    """

    keep: Annotated[int, integer(1, 100_000)] = 24
    bins: Annotated[int, integer(1, 100_000)] = 16
    min_range: Annotated[float, _MIN_RANGE] = 0.1


class Signature:
    """Keeps the loop-closure candidates whose rotation-invariant signature is nearest.

    Args:
        options: how many to keep, and the histograms' bins.
        context: the filter's context (unused: the filter is deterministic).

    Raises:
        ConfigError: an option is out of range.
    """

    Options: ClassVar[type] = SignatureOptions
    capabilities: ClassVar[tuple[str, ...]] = ()

    def __init__(self, options: SignatureOptions, context: LoopFilterContext) -> None:
        validate_options(options, _WHERE)
        self.options = options
        self._width = 2 * options.bins
        self._cache = np.full((0, self._width), np.nan, dtype=np.float32)

    def signature(self, code: Code) -> NDArray[np.float32]:
        """The code's signature: the two normalised histograms side by side (NaN without an
        outline of at least two points)."""
        out = np.full(self._width, np.nan, dtype=np.float32)
        if code.outline is None or len(code.outline) < 2:
            return out
        p = np.asarray(code.outline, dtype=np.float64)
        low = math.log(self.options.min_range)
        high = math.log(max(float(code.max_range), self.options.min_range * 2.0))
        edges = np.linspace(low, high, self.options.bins + 1)
        ranges = np.hypot(p[:, 0], p[:, 1])
        i, j = np.triu_indices(len(p), 1)
        pairs = np.hypot(p[i, 0] - p[j, 0], p[i, 1] - p[j, 1])
        for k, values in enumerate((ranges, pairs)):
            logs = np.log(np.clip(values, self.options.min_range, None))
            hist, _ = np.histogram(np.clip(logs, low, high), bins=edges)
            b = self.options.bins
            out[k * b : (k + 1) * b] = hist / max(1, hist.sum())
        return out

    def _signatures(self, candidates: Candidates) -> NDArray[np.float32]:
        ids = np.asarray(candidates.ids)
        codes = candidates.codes
        if int(ids.min()) < 0 or int(ids.max()) >= _DENSE_IDS:
            return np.array([self.signature(c) for c in codes], dtype=np.float32)
        top = int(ids.max()) + 1
        if top > self._cache.shape[0]:
            grown = np.full(
                (max(top, 2 * self._cache.shape[0], 256), self._width), np.nan, dtype=np.float32
            )
            grown[: self._cache.shape[0]] = self._cache
            self._cache = grown
        known = self._cache[ids, 0]
        # NaN in column 0 marks "not computed yet" and "no outline" alike: recomputing the
        # latter is cheap (no points)
        for position in np.flatnonzero(np.isnan(known)).tolist():
            self._cache[ids[position]] = self.signature(codes[position])
        return self._cache[ids]

    def select(self, current: Code, current_step: int, candidates: Candidates) -> NDArray[np.intp]:
        """The positions, in increasing order, of the ``keep`` candidates nearest by
        signature; none when ``current`` has no outline."""
        mine = self.signature(current)
        if not len(candidates) or np.isnan(mine[0]):
            return np.empty(0, dtype=np.intp)
        distance = np.abs(self._signatures(candidates) - mine).sum(axis=1)
        distance[np.isnan(distance)] = np.inf
        finite = np.flatnonzero(np.isfinite(distance))
        if len(finite) > self.options.keep:
            nearest = np.argsort(distance[finite], kind="stable")[: self.options.keep]
            finite = finite[nearest]
        return np.sort(finite).astype(np.intp)


@hookimpl
def viewatlas_register_loop_filters(registry: Registry) -> None:
    """Register the loop filter ``signature``."""
    registry.add(
        "signature",
        Signature,
        options=SignatureOptions,
        summary="keeps the candidates nearest by a rotation-invariant outline signature",
        capabilities=(),
    )


__all__ = ["Signature", "SignatureOptions"]
