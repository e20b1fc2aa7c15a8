"""Broken: the bearings get a jitter from an unseeded generator, different every call."""

from __future__ import annotations

import numpy as np

from broken_plugins.encoder_correct import StepEncoder, StepOptions
from viewatlas.core.contracts import BEARING, Code, View
from viewatlas.core.hookspecs import hookimpl
from viewatlas.core.registry import Registry


class Broken(StepEncoder):
    """The reference encoder with one defect."""

    def encode(self, view: View) -> Code:
        """Encode ``view``, jittering each bearing by about 1e-7 rad."""
        symbols, rows = self.rows(view)
        rows[:, BEARING] += 1e-7 * np.random.default_rng().standard_normal(rows.shape[0])
        return self.finish(view, symbols, rows)


@hookimpl
def viewatlas_register_view_encoder(registry: Registry) -> None:
    """Register the broken encoder."""
    registry.add("jittery", Broken, options=StepOptions, capabilities=("deterministic",))
