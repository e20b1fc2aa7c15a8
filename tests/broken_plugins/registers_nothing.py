"""Broken: the registration hook is there, but adds nothing."""

from __future__ import annotations

from viewatlas.core.hookspecs import hookimpl
from viewatlas.core.registry import Registry


@hookimpl
def viewatlas_register_sensor(registry: Registry) -> None:
    """Forgets to call registry.add."""
