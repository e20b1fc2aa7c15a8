"""Broken filter: the supervisor asks the oracle but never counts the calls."""

from __future__ import annotations

from viewatlas.core.hookspecs import hookimpl
from viewatlas.core.registry import Registry
from viewatlas_plugins.filters import Supervisor, SupervisorOptions


class Broken(Supervisor):
    """The supervisor filter with one defect."""

    def _ask(self, current_step: int, step: int) -> bool:
        return bool(self._oracle(current_step, step))


@hookimpl
def viewatlas_register_loop_filters(registry: Registry) -> None:
    """Register the broken filter."""
    registry.add("uncounted", Broken, options=SupervisorOptions, capabilities=("needs-oracle",))
