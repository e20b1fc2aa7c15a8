"""Broken: the descriptors are float64, twice the bytes a stored view needs."""

from __future__ import annotations

from broken_plugins.encoder_correct import StepEncoder, StepOptions
from viewatlas.core.contracts import Code, View
from viewatlas.core.hookspecs import hookimpl
from viewatlas.core.registry import Registry


class Broken(StepEncoder):
    """The reference encoder with one defect."""

    def encode(self, view: View) -> Code:
        """Encode ``view`` with float64 descriptors."""
        symbols, rows = self.rows(view)
        fov = float(view.bearings[-1] - view.bearings[0])
        return Code(symbols, rows, fov, view.max_range, view.compass)  # type: ignore[arg-type]


@hookimpl
def viewatlas_register_view_encoder(registry: Registry) -> None:
    """Register the broken encoder."""
    registry.add("wide", Broken, options=StepOptions, capabilities=("deterministic",))
