"""Broken: the registration hook is there, but adds nothing."""

from __future__ import annotations

from viewatlas.hookspecs import hookimpl
from viewatlas.registry import Registry


@hookimpl
def viewatlas_register_sensor(registry: Registry) -> None:
    """Forgets to call registry.add."""
