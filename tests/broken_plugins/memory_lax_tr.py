"""Broken memory: its test on reachability accepts any estimate, however far off the limits."""

from __future__ import annotations

import math

from viewatlas.core.contracts import Code, Reachability
from viewatlas.core.hookspecs import hookimpl
from viewatlas.core.registry import Registry
from viewatlas_plugins.kohonen import Kohonen, KohonenOptions


class Broken(Kohonen):
    """The default memory with one defect."""

    def reachable(self, a: Code, b: Code) -> Reachability:
        """Reachable whenever there is an estimate: no limits, no residual."""
        command = self.estimate(a, b)
        return Reachability(command is not None, command, 0.0 if command else math.inf)


@hookimpl
def viewatlas_register_inverse_memory(registry: Registry) -> None:
    """Register the broken memory."""
    registry.add("lax-tr", Broken, options=KohonenOptions)
