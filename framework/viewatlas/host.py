"""The plugin host: loads plugins, runs the registration hooks, builds the chosen components.

There is no module-level plugin manager and nothing is discovered at import time: a
:class:`PluginHost` does it all when it is created::

    host = PluginHost()                       # entry points of group "viewatlas.plugins"
    impl = host.implementation("sensor", "range1d")
    sensor = host.build("sensor", "range1d", {"beams": 360}, context)
"""

from __future__ import annotations

import importlib
import importlib.metadata as metadata
import inspect
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from types import ModuleType
from typing import Any

import pluggy
from rapidfuzz import process

from viewatlas.core import hookspecs
from viewatlas.core.config import build_options
from viewatlas.core.errors import PluginError, UserError
from viewatlas.core.registry import Implementation, Provenance, Registry
from viewatlas.core.slots import SLOT_SPECS, SLOTS, SPECS

PROTOCOLS: dict[str, type] = {spec.name: spec.protocol() for spec in SLOT_SPECS}
"""The Protocol every component of a slot must satisfy (from
:data:`viewatlas.core.slots.SLOT_SPECS`)."""


@dataclass(frozen=True)
class LoadedPlugin:
    """A plugin the host registered (the module or object itself), and where it comes from."""

    name: str
    module: str
    provenance: Provenance
    plugin: object


class PluginHost:
    """Loads plugins and holds the frozen registry of every slot.

    Args:
        plugins: extra plugin objects (modules, or objects with hook implementations) to
            register besides the entry points, as ``(name, plugin)`` pairs or bare objects.
        entry_points: whether to load the installed entry points of ``viewatlas.plugins``,
            the default plugins among them.

    Raises:
        PluginError: a plugin fails to import, has a hook that matches no spec or has the
            wrong arguments, registers an invalid or duplicate name, or its hook raises.
    """

    def __init__(
        self, plugins: Iterable[object | tuple[str, object]] = (), *, entry_points: bool = True
    ) -> None:
        self._pm = pluggy.PluginManager(hookspecs.PROJECT)
        self._pm.add_hookspecs(hookspecs)
        self._loaded: list[LoadedPlugin] = []
        if entry_points:
            for ep in sorted(
                metadata.entry_points(group=hookspecs.ENTRY_POINT_GROUP), key=lambda e: e.name
            ):
                self._load_entry_point(ep)
        for item in plugins:
            name, plugin = item if isinstance(item, tuple) else (_plugin_name(item), item)
            self._register(name, plugin, _provenance_of(name, plugin))
        self._check_hook_names()
        self.registries: dict[str, Registry] = {slot: Registry(slot) for slot in SLOTS}
        for slot in SLOTS:
            self._run_registration(slot)
            self.registries[slot].freeze()

    # -- loading ------------------------------------------------------------------------

    def _load_entry_point(self, ep: metadata.EntryPoint) -> None:
        dist = ep.dist
        provenance = Provenance(
            ep.name, dist.name if dist else None, dist.version if dist else None
        )
        try:
            plugin = ep.load()
        except Exception as exc:  # any failure to import is the plugin's, named as such
            where = f" (distribution {provenance.distribution})" if dist else ""
            raise PluginError(
                f"plugin {ep.name!r}{where} failed to import {ep.value!r}: "
                f"{type(exc).__name__}: {exc}"
            ) from None
        self._register(ep.name, plugin, provenance)

    def _register(self, name: str, plugin: object, provenance: Provenance) -> None:
        if self._pm.has_plugin(name):
            raise PluginError(f"two plugins are named {name!r}; plugin names must be unique.")
        if self._pm.is_registered(plugin):
            return
        try:
            self._pm.register(plugin, name=name)
        except pluggy.PluginValidationError as exc:
            raise PluginError(f"plugin {name!r}: {_first_line(exc)}") from None
        except ValueError as exc:
            raise PluginError(f"plugin {name!r} cannot be registered: {exc}") from None
        module = plugin.__name__ if isinstance(plugin, ModuleType) else type(plugin).__module__
        self._loaded.append(LoadedPlugin(name, module, provenance, plugin))

    def _check_hook_names(self) -> None:
        """Turn a hook that matches no spec (a misspelt name) into an error naming it."""
        specs = sorted(hookspecs.REGISTRATION_HOOKS.values())
        for hook_name in sorted(vars(self._pm.hook)):
            caller = getattr(self._pm.hook, hook_name)
            if caller.has_spec():
                continue
            for impl in caller.get_hookimpls():
                best = process.extractOne(hook_name, specs)
                hint = f"; did you mean {best[0]!r}?" if best is not None else "."
                raise PluginError(
                    f"plugin {impl.plugin_name!r} has a hook {hook_name!r} that matches no "
                    f"viewatlas hook spec{hint}"
                )
        try:
            self._pm.check_pending()
        except pluggy.PluginValidationError as exc:
            name = self._pm.get_name(exc.plugin) or repr(exc.plugin)
            raise PluginError(f"plugin {name!r}: {_first_line(exc)}") from None

    def _run_registration(self, slot: str) -> None:
        """Call each plugin's registration hook for ``slot``, attributing what it adds."""
        registry = self.registries[slot]
        caller = getattr(self._pm.hook, hookspecs.REGISTRATION_HOOKS[slot])
        by_name = {p.name: p for p in self._loaded}
        for impl in caller.get_hookimpls():
            loaded = by_name.get(impl.plugin_name)
            registry.bind(loaded.provenance if loaded else Provenance(impl.plugin_name))
            try:
                impl.function(registry=registry)
            except UserError:
                raise
            except Exception as exc:
                raise PluginError(
                    f"plugin {impl.plugin_name!r} failed while registering its {slot}: "
                    f"{type(exc).__name__}: {exc}"
                ) from None
        registry.bind(Provenance("<direct>"))

    # -- queries ------------------------------------------------------------------------

    @property
    def plugins(self) -> list[LoadedPlugin]:
        """The plugins loaded, in load order."""
        return list(self._loaded)

    def registry(self, slot: str) -> Registry:
        """The frozen registry of ``slot``."""
        _check_slot(slot)
        return self.registries[slot]

    def implementation(self, slot: str, name: str) -> Implementation:
        """The implementation of ``slot`` called ``name``, or given as ``"package.module:attr"``.

        Raises:
            PluginError: unknown name (listing the names available and the nearest match),
                or a ``module:attr`` that cannot be imported.
        """
        _check_slot(slot)
        if ":" in name:
            return _import_implementation(slot, name)
        return self.registries[slot].get(name)

    def build(
        self,
        slot: str,
        name: str,
        table: Mapping[str, Any],
        context: Any,
    ) -> Any:
        """Build the component ``name`` of ``slot`` with the options in ``table``.

        The result is checked against the slot's Protocol before it is returned.

        Raises:
            ConfigError: an option the plugin does not have, or of the wrong type.
            PluginError: the factory raised, or what it built does not satisfy the contract.
        """
        impl = self.implementation(slot, name)
        where = f"{slot} {name!r}"
        options = build_options(impl.options, table, where)
        try:
            component = impl.factory(options, context)
        except UserError:
            raise
        except Exception as exc:
            raise PluginError(
                f"{where} from plugin {impl.provenance.plugin!r} failed to start: "
                f"{type(exc).__name__}: {exc}"
            ) from None
        check_contract(slot, name, component)
        return guarded(slot, f"{where} (plugin {impl.provenance.plugin!r})", component)


def guarded(slot: str, where: str, component: object) -> Any:
    """``component`` wrapped in its slot's guard, which checks what it returns at run time
    (:mod:`viewatlas.core.boundary`, :mod:`viewatlas.world.boundary`); ``where`` names it in
    messages.

    Raises:
        ContractError: a value the guard reads once (a sensor's ``info``) breaks the contract.
    """
    guard = SPECS[slot].guard()
    return component if guard is None else guard(component, where)


def check_contract(slot: str, name: str, component: object) -> None:
    """Check that ``component`` has every member of the slot's Protocol.

    Raises:
        PluginError: a member is missing or not callable; the message names them.
    """
    protocol = PROTOCOLS[slot]
    members = [
        m
        for m in dir(protocol)
        if not m.startswith("_")
        and m not in ("register",)
        and (inspect.isfunction(getattr(protocol, m)) or isinstance(getattr(protocol, m), property))
    ]
    missing = [m for m in members if not hasattr(component, m)]
    uncallable = [
        m
        for m in members
        if m not in missing
        and inspect.isfunction(getattr(protocol, m))
        and not callable(getattr(component, m))
    ]
    if missing or uncallable:
        problems = []
        if missing:
            problems.append("it has no " + ", ".join(repr(m) for m in missing))
        if uncallable:
            problems.append(", ".join(repr(m) for m in uncallable) + " not callable")
        raise PluginError(
            f"{slot} {name!r} does not satisfy the {protocol.__name__} contract: "
            + "; ".join(problems)
            + "."
        )


def _check_slot(slot: str) -> None:
    if slot not in SLOTS:
        raise PluginError(f"no slot named {slot!r}; the slots are: {', '.join(SLOTS)}.")


def _plugin_name(plugin: object) -> str:
    if isinstance(plugin, ModuleType):
        return plugin.__name__
    return f"{type(plugin).__module__}.{type(plugin).__qualname__}"


def _distribution_of(module: str) -> tuple[str | None, str | None]:
    top = module.split(".")[0]
    names = metadata.packages_distributions().get(top, [])
    if not names:
        return None, None
    try:
        return names[0], metadata.version(names[0])
    except metadata.PackageNotFoundError:
        return names[0], None


def _provenance_of(name: str, plugin: object) -> Provenance:
    module = plugin.__name__ if isinstance(plugin, ModuleType) else type(plugin).__module__
    dist, ver = _distribution_of(module)
    return Provenance(name, dist, ver)


def _import_implementation(slot: str, spec: str) -> Implementation:
    module_name, _, attr = spec.partition(":")
    try:
        module = importlib.import_module(module_name)
    except Exception as exc:
        raise PluginError(
            f"{slot} {spec!r} failed to import {module_name!r}: {type(exc).__name__}: {exc}"
        ) from None
    try:
        factory = getattr(module, attr)
    except AttributeError:
        raise PluginError(f"{slot} {spec!r}: module {module_name!r} has no {attr!r}.") from None
    if not callable(factory):
        raise PluginError(f"{slot} {spec!r} is not callable.")
    dist, ver = _distribution_of(module_name)
    options = getattr(factory, "Options", None)
    return Implementation(
        slot=slot,
        name=spec,
        factory=factory,
        options=options,
        summary=(inspect.getdoc(factory) or "").split("\n")[0],
        capabilities=frozenset(getattr(factory, "capabilities", ())),
        provenance=Provenance(module_name, dist, ver),
    )


def _first_line(exc: BaseException) -> str:
    return str(exc).strip().split("\n")[0].rstrip(".") + "."


__all__ = ["PROTOCOLS", "LoadedPlugin", "PluginHost", "check_contract", "guarded"]
