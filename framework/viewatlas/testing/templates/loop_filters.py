"""``example-filter``: a viewatlas loop-closure filter, as ``viewatlas new-plugin loop_filters``
writes it.

It keeps the candidate old views whose code has at least ``min_symbols`` singular points:
views with fewer look alike in too many places to close a loop on. Filters apply in the order
``loop_filters.use`` lists them, each to what the one before kept. Replace ``select`` with your
own filter; ``viewatlas check-plugin example-filter`` says what the contract still needs.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Annotated

import numpy as np
from numpy.typing import NDArray

from viewatlas.core.contracts import Candidates, Code, LoopFilterContext
from viewatlas.core.hookspecs import hookimpl
from viewatlas.core.registry import Registry
from viewatlas.core.validation import integer


@dataclass(frozen=True)
class ExampleFilterOptions:
    """The options of ``example-filter`` (its table ``[loop_filters.example-filter]``).

    Attributes:
        min_symbols: the fewest singular points a candidate's code must have.
    """

    min_symbols: Annotated[int, integer(0)] = 4


class ExampleFilter:
    """Keeps the candidates with enough singular points; see the module's docstring."""

    Options = ExampleFilterOptions
    capabilities = ()

    def __init__(self, options: ExampleFilterOptions, context: LoopFilterContext) -> None:
        self.options = options

    def select(self, current: Code, current_step: int, candidates: Candidates) -> NDArray[np.intp]:
        """The positions (into ``candidates``, increasing) of those it keeps."""
        sizes = np.fromiter(
            (len(c) for c in candidates.codes), dtype=np.intp, count=len(candidates)
        )
        return np.flatnonzero(sizes >= self.options.min_symbols)


@hookimpl
def viewatlas_register_loop_filters(registry: Registry) -> None:
    """Register ``example-filter``."""
    registry.add(
        "example-filter",
        ExampleFilter,
        options=ExampleFilterOptions,
        summary="keeps the candidates with at least min_symbols singular points",
        capabilities=ExampleFilter.capabilities,
    )
