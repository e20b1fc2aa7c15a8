"""``example-heavy-change``: a viewatlas heavy-change test (THC), as ``viewatlas new-plugin
heavy_change`` writes it.

It weighs the editorial prescription (EP) of two codes, the Levenshtein edit operations
turning one string of symbols into the other: a singular point that appears or vanishes costs
``min(1, near_range / r)`` at its range ``r`` (near objects cost most, far ones little), and a
replaced one ``replace_weight`` times the larger of its two costs. The score is the sum; a heavy
change is a score above ``threshold``. Replace ``compare`` with your own test;
``viewatlas check-plugin example-heavy-change`` says what the contract still needs.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

from rapidfuzz.distance import Levenshtein

from viewatlas.core.contracts import RANGE, Code, ComponentContext, HeavyChange
from viewatlas.core.hookspecs import hookimpl
from viewatlas.core.registry import Registry
from viewatlas.core.validation import NonNegative, PositiveOption


@dataclass(frozen=True)
class ExampleHeavyChangeOptions:
    """The options of ``example-heavy-change`` (the ``[heavy_change]`` table of a config).

    Attributes:
        threshold: a heavy change is a score above this.
        near_range: a singular point nearer than this costs 1 when it appears or vanishes.
        replace_weight: the share of that cost a replaced symbol costs.
    """

    threshold: NonNegative = 1.5
    near_range: PositiveOption = 10.0
    replace_weight: NonNegative = 0.5


class ExampleHeavyChange:
    """A weighted EP; see the module's docstring."""

    Options = ExampleHeavyChangeOptions
    capabilities = ()

    def __init__(self, options: ExampleHeavyChangeOptions, context: ComponentContext) -> None:
        self.options = options

    def _cost(self, r: float) -> float:
        return min(1.0, self.options.near_range / r) if r > 0 else 1.0

    def compare(self, a: Code, b: Code) -> HeavyChange:
        """The decision on ``a`` and ``b``: never heavy, with score 0 and no edit, for equal
        symbols."""
        ra, rb = a.descriptors[:, RANGE].tolist(), b.descriptors[:, RANGE].tolist()
        costs = []
        prescription = []
        for edit in Levenshtein.editops(a.symbols, b.symbols):
            op, i, j = edit.tag, edit.src_pos, edit.dest_pos
            if op == "delete":
                costs.append(self._cost(ra[i]))
            elif op == "insert":
                costs.append(self._cost(rb[j]))
            else:
                costs.append(
                    self.options.replace_weight * max(self._cost(ra[i]), self._cost(rb[j]))
                )
            prescription.append((op, i, j))
        score = math.fsum(costs)
        return HeavyChange(score > self.options.threshold, score, tuple(prescription))

    def compare_many(self, a: Code, others: Sequence[Code]) -> list[HeavyChange]:
        """The decisions of :meth:`compare` on ``a`` and each of ``others``."""
        return [self.compare(a, b) for b in others]


@hookimpl
def viewatlas_register_heavy_change(registry: Registry) -> None:
    """Register ``example-heavy-change``."""
    registry.add(
        "example-heavy-change",
        ExampleHeavyChange,
        options=ExampleHeavyChangeOptions,
        summary="the editorial prescription weighted by the ranges of what it edits",
        capabilities=ExampleHeavyChange.capabilities,
    )
