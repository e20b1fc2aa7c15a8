"""Broken: the hook function is not marked with @hookimpl, so pluggy ignores it."""

from __future__ import annotations

from broken_plugins.correct import RingOptions, RingSensor
from viewatlas.core.registry import Registry


def viewatlas_register_sensor(registry: Registry) -> None:
    """Never called: it lacks @hookimpl."""
    registry.add("unmarked", RingSensor, options=RingOptions)
