"""The hook specifications of viewatlas: every extension point, in one module.

A plugin is a module (or any object) with functions named like these specs and decorated with
:data:`hookimpl`. It is found through the entry-point group ``viewatlas.plugins``::

    [project.entry-points."viewatlas.plugins"]
    my-sensor = "my_package.my_module"

There is one registration hook per component slot. Each receives the slot's
:class:`~viewatlas.core.registry.Registry` and adds named factories to it; the configuration then
selects one implementation by name (``[sensor] use = "range1d"``), or an ordered list of them
for ``loop_filters`` and ``observers``. Selection never depends on the order pluggy calls the
hooks in, and a name registered twice is an error naming both plugins.

Every factory is called as ``factory(options, context)``: ``options`` is an instance of the
options dataclass given to :meth:`~viewatlas.core.registry.Registry.add`, filled from the
configuration, and ``context`` is the slot's context (the world and the seeded random generator
for a sensor; see :mod:`viewatlas.world.protocols` and :mod:`viewatlas.core.contracts`). What the
factory returns must satisfy the slot's Protocol; the host checks its members before a run starts,
and the type, shape and dtype of every value it returns during the run
(:mod:`viewatlas.core.boundary`).

Hook implementations must not give their arguments defaults: pluggy silently calls such
implementations without those arguments. The conformance kit (:mod:`viewatlas.testing`) rejects
them.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import pluggy

from viewatlas.core.slots import SLOT_SPECS

if TYPE_CHECKING:
    from viewatlas.core.registry import Registry

PROJECT = "viewatlas"
ENTRY_POINT_GROUP = "viewatlas.plugins"

hookspec = pluggy.HookspecMarker(PROJECT)
hookimpl = pluggy.HookimplMarker(PROJECT)
"""The decorator for a plugin's hook implementations."""


@hookspec
def viewatlas_register_sensor(registry: Registry) -> None:
    """Register sensors: what turns the robot's situation into a view.

    Called once, when the plugin host starts, before any run. Add factories with
    ``registry.add(name, factory, options=Options)``. A factory is called as
    ``factory(options, context)`` with a :class:`viewatlas.world.protocols.SensorContext` and must
    return an object satisfying :class:`viewatlas.world.protocols.Sensor`: ranges as float64, beam
    bearings strictly increasing relative to the heading, no NaN, no-return beams as declared,
    deterministic for a fixed seed.

    Args:
        registry: the sensor registry.
    """


@hookspec
def viewatlas_register_view_encoder(registry: Registry) -> None:
    """Register view encoders: what turns a view into a code for comparison.

    Called once, when the plugin host starts. A factory returns an object satisfying
    :class:`viewatlas.core.contracts.ViewEncoder`: encoding the same view twice gives equal codes,
    and the encoding is stable under tiny noise.

    Args:
        registry: the view-encoder registry.
    """


@hookspec
def viewatlas_register_heavy_change(registry: Registry) -> None:
    """Register heavy-change tests (THC): is there a qualitative change between two codes?

    Called once, when the plugin host starts. A factory returns an object satisfying
    :class:`viewatlas.core.contracts.HeavyChangeTest`: a code against itself is never a heavy
    change, and the decision comes with its score and the editorial prescription used.

    Args:
        registry: the heavy-change registry.
    """


@hookspec
def viewatlas_register_inverse_memory(registry: Registry) -> None:
    """Register inverse memories: command estimates for a wanted change of views.

    Called once, when the plugin host starts. A factory returns an object satisfying
    :class:`viewatlas.core.contracts.InverseMemory`: trained from {command; change of views} pairs,
    deterministic for a seed, and estimating the zero command between a view and itself.

    Args:
        registry: the inverse-memory registry.
    """


@hookspec
def viewatlas_register_loop_filters(registry: Registry) -> None:
    """Register loop-closure filters, applied in the order the configuration lists them.

    Called once, when the plugin host starts. A factory returns an object satisfying
    :class:`viewatlas.core.contracts.LoopFilter`: it returns a subset of the candidates it gets and
    is idempotent.

    Args:
        registry: the loop-filter registry.
    """


@hookspec
def viewatlas_register_observers(registry: Registry) -> None:
    """Register observers: image dumps, statistics and other receivers of a run's signals.

    Called once, when the plugin host starts. A factory returns an object satisfying
    :class:`viewatlas.world.protocols.Observer`: it connects to the run's signals, and writes its
    files into the run's output folder when the run closes.

    Args:
        registry: the observer registry.
    """


@hookspec
def viewatlas_register_replay(registry: Registry) -> None:
    """Register replay sources: readers of recorded 2D laser logs (CARMEN, ROS bags).

    A factory is called as ``factory(options, context)`` with a
    :class:`viewatlas.world.protocols.ReplayContext` and must return an object satisfying
    :class:`viewatlas.world.protocols.ReplaySource`: its ``scans()`` yields
    :class:`viewatlas.world.protocols.Scan` records in log order.

    Args:
        registry: the replay registry.
    """


REGISTRATION_HOOKS: dict[str, str] = {spec.name: spec.hook for spec in SLOT_SPECS}
"""The registration hook of each slot (from :data:`viewatlas.core.slots.SLOT_SPECS`)."""
