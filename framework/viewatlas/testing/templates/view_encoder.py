"""``example-encoder``: a viewatlas view-encoder plugin, as ``viewatlas new-plugin view_encoder``
writes it.

It encodes a view as its range steps: between two neighbouring beams, a step up (``U``: near,
then far in scan order) or down (``D``: far, then near) where the range jumps by more than
``step_abs + step_rel * r`` (``r`` the nearer range), or where one beam returns and the other
does not. Each step's descriptors are its bearing (between the two beams) and its near range.
Replace ``encode`` with your own encoding; ``viewatlas check-plugin example-encoder`` says what
the contract still needs.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from viewatlas.core.contracts import STEP_DOWN, STEP_UP, Code, ComponentContext, View
from viewatlas.core.hookspecs import hookimpl
from viewatlas.core.registry import Registry
from viewatlas.core.validation import NonNegative


@dataclass(frozen=True)
class ExampleEncoderOptions:
    """The options of ``example-encoder`` (the ``[view_encoder]`` table of a config).

    Attributes:
        step_abs: the absolute part of the jump that makes a step, world units.
        step_rel: the part of it relative to the nearer range.
    """

    step_abs: NonNegative = 0.5
    step_rel: NonNegative = 0.1


class ExampleEncoder:
    """Range steps as singular points; see the module's docstring."""

    Options = ExampleEncoderOptions
    capabilities = ("deterministic",)

    def __init__(self, options: ExampleEncoderOptions, context: ComponentContext) -> None:
        self.options = options

    def encode(self, view: View) -> Code:
        """The code of ``view``: its steps in scan order, descriptors ``[bearing, range]``."""
        r, hit = view.ranges, view.returns  # a no-return is inf or max_range: not a return
        a, b = hit[:-1], hit[1:]
        near = np.minimum(r[:-1], r[1:])
        with np.errstate(invalid="ignore"):  # inf - inf where neither beam returns
            jump = (
                a
                & b
                & (np.abs(r[1:] - r[:-1]) > self.options.step_abs + self.options.step_rel * near)
            )
        up = (a & ~b) | (jump & (r[1:] > r[:-1]))
        down = (~a & b) | (jump & (r[1:] < r[:-1]))
        steps = np.flatnonzero(up | down)
        descriptors = np.empty((steps.size, 2), dtype=np.float32)
        descriptors[:, 0] = 0.5 * (view.bearings[steps] + view.bearings[steps + 1])
        descriptors[:, 1] = np.where(up[steps], r[steps], r[steps + 1])
        return Code(
            "".join(STEP_UP if up[i] else STEP_DOWN for i in steps),
            descriptors,
            fov=float(view.bearings[-1] - view.bearings[0]),
            max_range=view.max_range,
            compass=view.compass,
        )


@hookimpl
def viewatlas_register_view_encoder(registry: Registry) -> None:
    """Register ``example-encoder``."""
    registry.add(
        "example-encoder",
        ExampleEncoder,
        options=ExampleEncoderOptions,
        summary="range steps up and down as singular points",
        capabilities=ExampleEncoder.capabilities,
    )
