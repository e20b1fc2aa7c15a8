"""Broken: the hook implementation gives its argument a default, so pluggy never passes it."""

from __future__ import annotations

from broken_plugins.correct import RingOptions, RingSensor
from viewatlas.core.hookspecs import hookimpl
from viewatlas.core.registry import Registry


@hookimpl
def viewatlas_register_sensor(registry: Registry | None = None) -> None:
    """Registers only when called with a registry."""
    if registry is not None:
        registry.add("defaulted", RingSensor, options=RingOptions)
