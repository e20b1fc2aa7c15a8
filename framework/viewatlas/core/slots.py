"""The component slots, each declared once.

A :class:`SlotSpec` says everything the framework knows about a slot: the hook that fills
its registry, the Protocol its components satisfy, what their factories get as context,
whether a configuration names one implementation or an ordered list, the capabilities the
conformance kit reads, and the module holding the slot's checks. The registry, the hook
specs, the host, the configuration and the kit all derive what they need from
:data:`SLOT_SPECS`; adding a slot is adding one entry here (and its hook spec).

The Protocols and contexts of the pose-side slots live in higher layers
(:mod:`viewatlas.world.protocols`); a spec names them as ``"module:attribute"`` and
:meth:`SlotSpec.protocol` imports them when asked, so this lowest layer imports none of
them.
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass


@dataclass(frozen=True)
class SlotSpec:
    """One component slot.

    Attributes:
        name: the slot's name, the config table that selects its implementations.
        protocol_ref: ``"module:attribute"`` of the Protocol every component satisfies.
        context_ref: ``"module:attribute"`` of what a factory gets besides its options.
        many: whether a configuration names an ordered list of implementations, not one.
        capabilities: the capabilities the conformance kit reads for this slot.
        checks: the module defining the slot's conformance checks.
        summary: one line on what the slot does in a step.
        guard_ref: ``"module:attribute"`` of the guard class the host wraps every component in,
            checking what it returns at run time (:mod:`viewatlas.core.boundary`).
    """

    name: str
    protocol_ref: str
    context_ref: str
    many: bool
    capabilities: frozenset[str]
    checks: str
    summary: str
    guard_ref: str = ""

    @property
    def hook(self) -> str:
        """The registration hook plugins implement to fill the slot's registry."""
        return f"viewatlas_register_{self.name}"

    def protocol(self) -> type:
        """The Protocol every component of this slot satisfies (imported on first use)."""
        return _resolve(self.protocol_ref)

    def context(self) -> type:
        """The type of the context a factory of this slot gets (imported on first use)."""
        return _resolve(self.context_ref)

    def guard(self) -> type | None:
        """The guard class of this slot's components, or ``None`` (imported on first use)."""
        return _resolve(self.guard_ref) if self.guard_ref else None


def _resolve(ref: str) -> type:
    module, _, attribute = ref.partition(":")
    value: type = getattr(importlib.import_module(module), attribute)
    return value


_CORE = "viewatlas.core.contracts"
_WORLD = "viewatlas.world.protocols"
_KIT = "viewatlas.testing"
_GUARD = "viewatlas.core.boundary"
_WORLD_GUARD = "viewatlas.world.boundary"

SLOT_SPECS: tuple[SlotSpec, ...] = (
    SlotSpec(
        "sensor",
        f"{_WORLD}:Sensor",
        f"{_WORLD}:SensorContext",
        many=False,
        capabilities=frozenset({"pose", "batch", "deterministic"}),
        checks=f"{_KIT}.sensor_checks",
        summary="reads a view at a pose",
        guard_ref=f"{_WORLD_GUARD}:GuardedSensor",
    ),
    SlotSpec(
        "view_encoder",
        f"{_CORE}:ViewEncoder",
        f"{_CORE}:ComponentContext",
        many=False,
        capabilities=frozenset({"deterministic"}),
        checks=f"{_KIT}.encoder_checks",
        summary="turns a view into a code",
        guard_ref=f"{_GUARD}:GuardedEncoder",
    ),
    SlotSpec(
        "heavy_change",
        f"{_CORE}:HeavyChangeTest",
        f"{_CORE}:ComponentContext",
        many=False,
        capabilities=frozenset({"symmetric"}),
        checks=f"{_KIT}.heavy_change_checks",
        summary="decides whether two codes differ by a heavy change (THC)",
        guard_ref=f"{_GUARD}:GuardedHeavyChange",
    ),
    SlotSpec(
        "inverse_memory",
        f"{_CORE}:InverseMemory",
        f"{_CORE}:ComponentContext",
        many=False,
        capabilities=frozenset({"deterministic"}),
        checks=f"{_KIT}.memory_checks",
        summary="learns command from change of view and tests reachability (TR)",
        guard_ref=f"{_GUARD}:GuardedMemory",
    ),
    SlotSpec(
        "loop_filters",
        f"{_CORE}:LoopFilter",
        f"{_CORE}:LoopFilterContext",
        many=True,
        capabilities=frozenset({"needs-compass", "heading-filter", "needs-oracle"}),
        checks=f"{_KIT}.filter_checks",
        summary="narrows the candidates of a loop closure",
        guard_ref=f"{_GUARD}:GuardedFilter",
    ),
    SlotSpec(
        "observers",
        f"{_WORLD}:Observer",
        "viewatlas.runs.session:Session",
        many=True,
        capabilities=frozenset({"images"}),
        checks=f"{_KIT}.observer_checks",
        summary="follows a run's signals and writes files when it closes",
        guard_ref=f"{_WORLD_GUARD}:GuardedObserver",
    ),
    SlotSpec(
        "replay",
        f"{_WORLD}:ReplaySource",
        f"{_WORLD}:ReplayContext",
        many=False,
        capabilities=frozenset({"sample"}),
        checks=f"{_KIT}.replay_checks",
        summary="reads a recorded laser log as scans",
        guard_ref=f"{_WORLD_GUARD}:GuardedReplay",
    ),
)
"""Every component slot, in the order of a step's data flow."""

SPECS: dict[str, SlotSpec] = {spec.name: spec for spec in SLOT_SPECS}
"""The spec of each slot, by name."""

SLOTS: tuple[str, ...] = tuple(SPECS)
"""Every slot's name, in the order of a step's data flow."""

MULTI_SLOTS: frozenset[str] = frozenset(spec.name for spec in SLOT_SPECS if spec.many)
"""Slots whose configuration names an ordered list of implementations, not one."""


__all__ = ["MULTI_SLOTS", "SLOTS", "SLOT_SPECS", "SPECS", "SlotSpec"]
