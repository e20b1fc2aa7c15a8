"""Broken: the registration hook's name is misspelt, so it matches no spec."""

from __future__ import annotations

from broken_plugins.correct import RingOptions, RingSensor
from viewatlas.core.hookspecs import hookimpl
from viewatlas.core.registry import Registry


@hookimpl
def viewatlas_register_sensr(registry: Registry) -> None:
    """Misspelt: should be viewatlas_register_sensor."""
    registry.add("misspelt", RingSensor, options=RingOptions)
