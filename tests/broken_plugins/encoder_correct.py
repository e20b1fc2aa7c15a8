"""A correct view encoder, small enough to read: the encoder checks pass it.

It finds steps only (jumps of more than 10 % of the near range between neighbouring beams,
no-returns read as the max range) and gives each a descriptor row ``[bearing, near range]``.
The ``encoder_*`` modules beside it each break one rule of the contract.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from viewatlas.core.contracts import STEP_DOWN, STEP_UP, Code, ComponentContext, View
from viewatlas.core.hookspecs import hookimpl
from viewatlas.core.registry import Registry


@dataclass(frozen=True)
class StepOptions:
    """Options of the reference encoder."""

    jump: float = 0.1


class StepEncoder:
    """Steps between neighbouring beams, in scan order."""

    def __init__(self, options: StepOptions, context: ComponentContext) -> None:
        self.options = options
        self.rng = context.rng

    def ranges(self, view: View) -> NDArray[np.float64]:
        """The view's ranges with no-returns at the max range (a new array)."""
        return np.where(view.returns, view.ranges, view.max_range)

    def rows(self, view: View) -> tuple[str, NDArray[np.float64]]:
        """The symbols and float64 descriptor rows of ``view``."""
        r = self.ranges(view)
        near = np.minimum(r[:-1], r[1:])
        some = view.returns[:-1] | view.returns[1:]
        jump = some & (np.abs(np.diff(r)) > self.options.jump * near)
        at = np.flatnonzero(jump)
        bearings = 0.5 * (view.bearings[at] + view.bearings[at + 1])
        symbols = "".join(STEP_UP if r[i + 1] > r[i] else STEP_DOWN for i in at.tolist())
        return symbols, np.column_stack([bearings, near[at]])

    def finish(self, view: View, symbols: str, rows: NDArray[np.float64]) -> Code:
        """The code, as the contract wants it."""
        fov = float(view.bearings[-1] - view.bearings[0])
        return Code(symbols, rows.astype(np.float32), fov, view.max_range, view.compass)

    def encode(self, view: View) -> Code:
        """Encode ``view``."""
        symbols, rows = self.rows(view)
        return self.finish(view, symbols, rows)


@hookimpl
def viewatlas_register_view_encoder(registry: Registry) -> None:
    """Register the reference encoder."""
    registry.add("steps", StepEncoder, options=StepOptions, capabilities=("deterministic",))
