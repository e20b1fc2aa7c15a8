"""Broken: it declares "deterministic" (noise-free) but adds seeded noise by default."""

from __future__ import annotations

from broken_plugins.correct import RingOptions, RingSensor
from viewatlas.core.hookspecs import hookimpl
from viewatlas.core.registry import Registry


@hookimpl
def viewatlas_register_sensor(registry: Registry) -> None:
    """Register the noisy sensor with a false "deterministic"."""
    registry.add(
        "noisy", RingSensor, options=RingOptions, capabilities=("pose", "batch", "deterministic")
    )
