"""Broken filter: the compass filter registered without declaring 'needs-compass'."""

from __future__ import annotations

from viewatlas.core.hookspecs import hookimpl
from viewatlas.core.registry import Registry
from viewatlas_plugins.filters import CompassFilter, CompassOptions


@hookimpl
def viewatlas_register_loop_filters(registry: Registry) -> None:
    """Register the compass filter with no capabilities."""
    registry.add("undeclared", CompassFilter, options=CompassOptions)
