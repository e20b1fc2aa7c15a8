"""Named implementations of one component slot.

Plugins add named factories to a :class:`Registry` from their registration hook (see
:mod:`viewatlas.core.hookspecs`); the configuration then picks an implementation by name. The host
freezes every registry once registration is over, so nothing changes during a run.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass, field
from typing import Any

from rapidfuzz import process

from viewatlas.core.errors import PluginError


@dataclass(frozen=True)
class Provenance:
    """Where a registered implementation comes from."""

    plugin: str
    distribution: str | None = None
    version: str | None = None


@dataclass(frozen=True)
class Implementation:
    """One named implementation of a slot.

    ``factory(options, context)`` builds the component. ``options`` is the plugin's options
    dataclass (every field with a default): the configuration's table for the slot is checked
    against its fields, so an unknown key is an error. ``capabilities`` are what the plugin
    declares it can do; the conformance kit reads them instead of guessing from the name.
    """

    slot: str
    name: str
    factory: Callable[..., Any]
    options: type | None
    summary: str
    capabilities: frozenset[str]
    provenance: Provenance

    @property
    def module(self) -> str:
        """The module that defines the factory."""
        return getattr(self.factory, "__module__", "?")

    def default_options(self) -> dict[str, Any]:
        """The options with their defaults, as a plain dict."""
        if self.options is None:
            return {}
        return dataclasses.asdict(self.options())


@dataclass
class Registry:
    """The implementations of one slot, by name."""

    slot: str
    _entries: dict[str, Implementation] = field(default_factory=dict)
    _frozen: bool = False
    _current: Provenance = field(default_factory=lambda: Provenance("<direct>"))

    def add(
        self,
        name: str,
        factory: Callable[..., Any],
        *,
        options: type | None = None,
        summary: str = "",
        capabilities: Iterable[str] = (),
    ) -> None:
        """Register ``factory`` under ``name``.

        Args:
            name: the name a configuration uses to select it (``[sensor] use = "NAME"``).
            factory: called as ``factory(options, context)`` to build the component.
            options: a dataclass whose fields (each with a default) are the plugin's options.
            summary: one line saying what the implementation is.
            capabilities: what the implementation declares it can do.

        Raises:
            PluginError: the registry is frozen, the name is empty or already taken, or
                ``options`` is not a dataclass with defaults for every field.
        """
        if self._frozen:
            raise PluginError(f"the {self.slot} registry is frozen; register from the hook.")
        if not isinstance(name, str) or not name.strip() or name != name.strip():
            raise PluginError(
                f"plugin {self._current.plugin!r} registered a {self.slot} with an invalid "
                f"name {name!r}; use a non-empty name without surrounding spaces."
            )
        if not callable(factory):
            raise PluginError(
                f"plugin {self._current.plugin!r} registered {self.slot} {name!r} with a "
                f"factory that is not callable."
            )
        if options is not None:
            _check_options_type(self.slot, name, options)
        if name in self._entries:
            first = self._entries[name].provenance.plugin
            raise PluginError(
                f"{self.slot} name {name!r} is registered twice: by plugin {first!r} and by "
                f"plugin {self._current.plugin!r}."
            )
        self._entries[name] = Implementation(
            slot=self.slot,
            name=name,
            factory=factory,
            options=options,
            summary=summary,
            capabilities=frozenset(capabilities),
            provenance=self._current,
        )

    def bind(self, provenance: Provenance) -> None:
        """Attribute the following registrations to ``provenance`` (used by the host)."""
        self._current = provenance

    def freeze(self) -> None:
        """Refuse further registrations."""
        self._frozen = True

    @property
    def frozen(self) -> bool:
        """Whether registration is over."""
        return self._frozen

    def names(self) -> list[str]:
        """The registered names, sorted."""
        return sorted(self._entries)

    def __contains__(self, name: object) -> bool:
        return name in self._entries

    def __iter__(self) -> Iterator[Implementation]:
        return iter(self._entries[name] for name in self.names())

    def __len__(self) -> int:
        return len(self._entries)

    def get(self, name: str) -> Implementation:
        """The implementation registered as ``name``.

        Raises:
            PluginError: no such name; the message lists the names available and the
                nearest match.
        """
        try:
            return self._entries[name]
        except KeyError:
            raise PluginError(unknown_name_message(self.slot, name, self.names())) from None


def unknown_name_message(slot: str, name: str, available: list[str]) -> str:
    """One sentence saying that ``name`` is not a known ``slot``, with the nearest match."""
    if not available:
        return f"no {slot} named {name!r}: no plugin registers a {slot} yet."
    listed = ", ".join(repr(n) for n in available)
    best = process.extractOne(name, available)
    hint = f" Did you mean {best[0]!r}?" if best is not None and best[1] >= 50 else ""
    return f"no {slot} named {name!r}; available: {listed}.{hint}"


def _check_options_type(slot: str, name: str, options: type) -> None:
    if not dataclasses.is_dataclass(options):
        raise PluginError(f"{slot} {name!r}: its options must be a dataclass type.")
    for f in dataclasses.fields(options):
        if f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING:
            raise PluginError(
                f"{slot} {name!r}: option {f.name!r} has no default; every option needs one."
            )
