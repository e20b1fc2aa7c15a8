"""Broken memory: its test on reachability wants object shifts matched exactly."""

from __future__ import annotations

from viewatlas.core.contracts import Code, Reachability
from viewatlas.core.hookspecs import hookimpl
from viewatlas.core.registry import Registry
from viewatlas_plugins.kohonen import Kohonen, KohonenOptions


class Broken(Kohonen):
    """The default memory with one defect."""

    def reachable(self, a: Code, b: Code) -> Reachability:
        """The default TR, but a residual of 1e-4 radians is already too much."""
        answer = super().reachable(a, b)
        if answer.reachable and answer.residual > 1e-4:
            return Reachability(False, answer.command, answer.residual, answer.matched)
        return answer


@hookimpl
def viewatlas_register_inverse_memory(registry: Registry) -> None:
    """Register the broken memory."""
    registry.add("strict-tr", Broken, options=KohonenOptions)
