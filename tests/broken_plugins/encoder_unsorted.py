"""Broken: the symbols come in reverse scan order (decreasing bearing)."""

from __future__ import annotations

from broken_plugins.encoder_correct import StepEncoder, StepOptions
from viewatlas.core.contracts import Code, View
from viewatlas.core.hookspecs import hookimpl
from viewatlas.core.registry import Registry


class Broken(StepEncoder):
    """The reference encoder with one defect."""

    def encode(self, view: View) -> Code:
        """Encode ``view``, last singular point first."""
        symbols, rows = self.rows(view)
        return self.finish(view, symbols[::-1], rows[::-1])


@hookimpl
def viewatlas_register_view_encoder(registry: Registry) -> None:
    """Register the broken encoder."""
    registry.add("reversed", Broken, options=StepOptions, capabilities=("deterministic",))
