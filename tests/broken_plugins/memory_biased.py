"""Broken memory: its estimate has a constant term, so a view against itself is not zero."""

from __future__ import annotations

from viewatlas.core.contracts import Code, Command
from viewatlas.core.hookspecs import hookimpl
from viewatlas.core.registry import Registry
from viewatlas_plugins.kohonen import Kohonen, KohonenOptions


class Broken(Kohonen):
    """The default memory with one defect."""

    def estimate(self, a: Code, b: Code) -> Command | None:
        """The estimate plus a small constant: about the training pairs' bias, but not zero
        between a view and itself."""
        command = super().estimate(a, b)
        return None if command is None else Command(command.turn + 0.002, command.move + 0.03)


@hookimpl
def viewatlas_register_inverse_memory(registry: Registry) -> None:
    """Register the broken memory."""
    registry.add("biased", Broken, options=KohonenOptions)
