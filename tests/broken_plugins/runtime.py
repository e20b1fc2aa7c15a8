"""Components that build, have every member of their Protocol, and break the contract only in
what they return at run time; each is selected as ``use = "broken_plugins.runtime:NAME"``.

The host's guards (``viewatlas.core.boundary``, ``viewatlas.world.boundary``) must stop each at
the slot boundary with one sentence naming the component and the rule.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from broken_plugins.correct import RingOptions, RingSensor
from viewatlas.core.contracts import (
    Candidates,
    Code,
    ComponentContext,
    HeavyChange,
    LoopFilterContext,
    View,
)
from viewatlas.world.pose import Pose


class ShortSensor(RingSensor):
    """Its views have half the beams its info declares."""

    Options = RingOptions

    def sense(self, pose: Pose) -> View:
        """A view of half the beams."""
        view = super().sense(pose)
        half = self.info.beams // 2
        return View(view.ranges[:half], view.bearings[:half], view.max_range, "inf", view.compass)


@dataclass(frozen=True)
class NoOptions:
    """No options."""


class Float64Encoder:
    """Its codes have float64 descriptors."""

    Options = NoOptions

    def __init__(self, options: NoOptions, context: ComponentContext) -> None:
        self.options = options

    def encode(self, view: View) -> Code:
        """One symbol at the first bearing, in float64."""
        row = np.array([[view.bearings[0], 1.0]], dtype=np.float64)
        return Code("U", row, float(view.bearings[-1] - view.bearings[0]), view.max_range)


class NumpyBoolHeavy:
    """Its decisions hold a numpy bool."""

    Options = NoOptions

    def __init__(self, options: NoOptions, context: ComponentContext) -> None:
        self.options = options

    def compare(self, a: Code, b: Code) -> HeavyChange:
        """Never heavy, said as a numpy bool."""
        return HeavyChange(np.bool_(False), 0.0)  # type: ignore[arg-type]

    def compare_many(self, a: Code, others: Sequence[Code]) -> list[HeavyChange]:
        """The same for each."""
        return [self.compare(a, b) for b in others]


class ReversedFilter:
    """It keeps every candidate, in decreasing order."""

    Options = NoOptions

    def __init__(self, options: NoOptions, context: LoopFilterContext) -> None:
        self.options = options

    def select(self, current: Code, current_step: int, candidates: Candidates) -> NDArray[np.intp]:
        """Every position, backwards."""
        return np.arange(len(candidates), dtype=np.intp)[::-1].copy()
