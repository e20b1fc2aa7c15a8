"""Broken memory: it ignores the views and answers the middle of the command limits."""

from __future__ import annotations

from viewatlas.core.contracts import ZERO_COMMAND, Code, Command
from viewatlas.core.hookspecs import hookimpl
from viewatlas.core.registry import Registry
from viewatlas_plugins.kohonen import Kohonen, KohonenOptions


class Broken(Kohonen):
    """The default memory with one defect."""

    def estimate(self, a: Code, b: Code) -> Command | None:
        """No turn and half the largest move, whatever the views (zero between equal views)."""
        return ZERO_COMMAND if a.equals(b) else Command(0.0, 0.5 * self.max_move)


@hookimpl
def viewatlas_register_inverse_memory(registry: Registry) -> None:
    """Register the broken memory."""
    registry.add("blind", Broken, options=KohonenOptions)
