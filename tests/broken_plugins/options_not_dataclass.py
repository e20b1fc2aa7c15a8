"""Broken: the options type is a plain class, not a dataclass."""

from __future__ import annotations

from broken_plugins.correct import RingSensor
from viewatlas.core.hookspecs import hookimpl
from viewatlas.core.registry import Registry


class PlainOptions:
    """Looks like options, but is not a dataclass."""

    beams = 36


@hookimpl
def viewatlas_register_sensor(registry: Registry) -> None:
    """Registers with a plain class as options."""
    registry.add("plain-options", RingSensor, options=PlainOptions)
