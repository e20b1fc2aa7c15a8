"""Broken: the sensor's factory raises, so nothing else about it can be checked."""

from __future__ import annotations

from broken_plugins.correct import RingOptions
from viewatlas.core.hookspecs import hookimpl
from viewatlas.core.registry import Registry
from viewatlas.world.protocols import SensorContext


def build(options: RingOptions, context: SensorContext) -> None:
    """Fails to start."""
    raise RuntimeError("no sonar hardware found")


@hookimpl
def viewatlas_register_sensor(registry: Registry) -> None:
    """Register the sensor whose factory raises."""
    registry.add("raises", build, options=RingOptions, capabilities=("pose", "batch"))
