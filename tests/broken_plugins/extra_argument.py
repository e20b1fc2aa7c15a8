"""Broken: the hook implementation asks for an argument the spec does not have."""

from __future__ import annotations

from broken_plugins.correct import RingOptions, RingSensor
from viewatlas.core.hookspecs import hookimpl
from viewatlas.core.registry import Registry


@hookimpl
def viewatlas_register_sensor(registry: Registry, world: object) -> None:
    """Wants a world at registration time, which no spec gives."""
    registry.add("extra", RingSensor, options=RingOptions)
