"""Broken: the capability "batch" is misspelt, so the batch check would never run."""

from __future__ import annotations

from broken_plugins.correct import RingOptions, RingSensor
from viewatlas.core.hookspecs import hookimpl
from viewatlas.core.registry import Registry


@hookimpl
def viewatlas_register_sensor(registry: Registry) -> None:
    """Declares "bach" for "batch"."""
    registry.add("typo", RingSensor, options=RingOptions, capabilities=("pose", "bach"))
