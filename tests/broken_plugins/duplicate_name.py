"""Broken: the same sensor name is registered twice."""

from __future__ import annotations

from broken_plugins.correct import RingOptions, RingSensor
from viewatlas.core.hookspecs import hookimpl
from viewatlas.core.registry import Registry


@hookimpl
def viewatlas_register_sensor(registry: Registry) -> None:
    """Registers "twin" twice."""
    registry.add("twin", RingSensor, options=RingOptions)
    registry.add("twin", RingSensor, options=RingOptions)
