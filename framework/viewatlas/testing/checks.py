"""The plain checks of the conformance kit, and the catalogue of checks per slot.

Every ``check_*`` function takes what it needs, returns ``None`` when the plugin conforms and
raises :class:`ConformanceError` with a message that tells the plugin author what to fix. They
run without pytest.

Two kinds of checks exist:

* **plugin checks** (:data:`PLUGIN_CHECKS`) look at the plugin object itself: its hook
  implementations (:func:`check_hookimpls`) and what its registration hooks add
  (:func:`check_registration`);
* **slot checks** (:func:`slot_checks`) look at one registered implementation of a slot, for
  example one sensor. They live in one module per slot (:data:`SLOT_CHECK_MODULES`), which
  declares them, in order, as ``CHECKS``; :func:`slot_check` adds checks of your own.
"""

from __future__ import annotations

import dataclasses
import importlib
import inspect
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from types import ModuleType
from typing import Any, Literal, TypeVar

import pluggy
from rapidfuzz import process

from viewatlas.core import hookspecs
from viewatlas.core.errors import PluginError, ViewatlasError
from viewatlas.core.registry import Implementation, Provenance, Registry
from viewatlas.core.slots import SLOT_SPECS, SLOTS


class ConformanceError(ViewatlasError, AssertionError):
    """A plugin breaks its contract: the message says what is wrong and what to fix.

    It is an :class:`AssertionError`, so a failing check reads as a failing test under pytest.
    """


HOOK_PREFIX = f"{hookspecs.PROJECT}_"
"""The prefix of every hook name: ``viewatlas_``."""

_MARKER = f"{hookspecs.PROJECT}_impl"
_SPEC_MARKER = f"{hookspecs.PROJECT}_spec"


def plugin_label(plugin: object) -> str:
    """A readable name for a plugin object: a module's name, or the object's class."""
    if isinstance(plugin, ModuleType):
        return plugin.__name__
    return f"{type(plugin).__module__}.{type(plugin).__qualname__}"


def hook_specs() -> dict[str, inspect.Signature]:
    """Every hook spec of :mod:`viewatlas.core.hookspecs`, by name, with its signature."""
    specs: dict[str, inspect.Signature] = {}
    for name, value in vars(hookspecs).items():
        if name.startswith(HOOK_PREFIX) and hasattr(value, _SPEC_MARKER):
            specs[name] = inspect.signature(value)
    return specs


# -- hook implementations ---------------------------------------------------------------------


def _hook_candidates(plugin: object) -> list[tuple[str, Any]]:
    """The attributes of ``plugin`` that are, or look like, hook implementations."""
    found: list[tuple[str, Any]] = []
    for name in sorted(dir(plugin)):
        if name.startswith("__"):
            continue
        try:
            value = inspect.getattr_static(plugin, name)
        except AttributeError:
            continue
        if isinstance(value, staticmethod | classmethod):
            value = getattr(plugin, name)
        elif inspect.isfunction(value) and not isinstance(plugin, ModuleType):
            value = getattr(plugin, name)  # a method: bind it as pluggy does
        if name.startswith(HOOK_PREFIX) or hasattr(value, _MARKER):
            found.append((name, value))
    return found


def _spec_name(attr: str, value: Any) -> str:
    opts = getattr(value, _MARKER, None)
    specname = opts.get("specname") if isinstance(opts, dict) else None
    return specname or attr


def check_hookimpls(plugin: object) -> None:
    """Check that every hook implementation of ``plugin`` matches a spec and will be called.

    Every attribute named ``viewatlas_*`` (or marked with :data:`viewatlas.core.hookspecs.hookimpl`)
    must be a function named like a spec of :mod:`viewatlas.core.hookspecs`, be marked with
    ``@hookimpl`` (pluggy ignores unmarked functions), take only arguments the spec has, give
    none of them a default value (pluggy silently calls such implementations without them),
    and not be a wrapper (registration hooks are called directly).

    Args:
        plugin: the plugin object, usually a module.

    Raises:
        ConformanceError: a hook implementation is misspelt, unmarked, or has the wrong
            arguments; the message names it and says what to change.
    """
    label = plugin_label(plugin)
    specs = hook_specs()
    problems: list[str] = []
    for attr, value in _hook_candidates(plugin):
        name = _spec_name(attr, value)
        where = f"{attr}" if name == attr else f"{attr} (specname {name})"
        if not callable(value) or inspect.isclass(value):
            problems.append(
                f"{where} is a {type(value).__name__}, not a function; names starting with "
                f"{HOOK_PREFIX!r} are reserved for hook implementations, rename it"
            )
            continue
        if name not in specs:
            best = process.extractOne(name, list(specs))
            hint = f"did you mean {best[0]}?" if best is not None else ""
            problems.append(
                f"{where} matches no hook spec of viewatlas.core.hookspecs ({hint} rename it)"
            )
            continue
        opts = getattr(value, _MARKER, None)
        if not isinstance(opts, dict):
            problems.append(
                f"{where} is not marked with @hookimpl, so pluggy never calls it; decorate it "
                f"with viewatlas.core.hookspecs.hookimpl"
            )
            continue
        if opts.get("wrapper") or opts.get("hookwrapper"):
            problems.append(
                f"{where} is marked as a wrapper; registration hooks are called directly, "
                f"remove wrapper=True / hookwrapper=True"
            )
        problems.extend(_argument_problems(where, value, specs[name]))
    if problems:
        raise ConformanceError(f"plugin {label!r}: " + "; ".join(problems) + ".")


def _argument_problems(where: str, func: Callable[..., Any], spec: inspect.Signature) -> list[str]:
    allowed = list(spec.parameters)
    try:
        params = inspect.signature(func).parameters.values()
    except (TypeError, ValueError):
        return [f"{where} has no signature that can be inspected; make it a plain function"]
    problems: list[str] = []
    for p in params:
        if p.kind in (p.VAR_POSITIONAL, p.VAR_KEYWORD):
            problems.append(
                f"{where} takes *{p.name}"
                + ("*" if p.kind is p.VAR_KEYWORD else "")
                + f", which pluggy never fills; name the arguments ({', '.join(allowed)})"
            )
        elif p.kind is p.KEYWORD_ONLY:
            problems.append(
                f"{where} takes keyword-only argument {p.name!r}, which pluggy never fills; "
                f"make it a plain argument"
            )
        elif p.name not in allowed:
            problems.append(
                f"{where} takes argument {p.name!r}, which the spec does not have; the spec's "
                f"arguments are: {', '.join(allowed)}"
            )
        if p.default is not p.empty and p.kind not in (p.VAR_POSITIONAL, p.VAR_KEYWORD):
            problems.append(
                f"{where} gives argument {p.name!r} a default value; pluggy calls such "
                f"implementations without that argument, remove the default"
            )
    return problems


# -- registration -----------------------------------------------------------------------------


class _CheckingRegistry(Registry):
    """A :class:`Registry` that turns registration mistakes into conformance errors."""

    def add(
        self,
        name: str,
        factory: Callable[..., Any],
        *,
        options: type | None = None,
        summary: str = "",
        capabilities: Iterable[str] = (),
    ) -> None:
        """Register like :meth:`Registry.add`, raising :class:`ConformanceError` on mistakes."""
        who = f"plugin {self._current.plugin!r}"
        if isinstance(name, str) and name in self:
            raise ConformanceError(
                f"{who} registers the {self.slot} name {name!r} twice; give each "
                f"implementation its own name."
            )
        try:
            super().add(name, factory, options=options, summary=summary, capabilities=capabilities)
        except PluginError as exc:
            raise ConformanceError(f"{who}: {exc}") from None


def registered_implementations(plugin: object) -> dict[str, Registry]:
    """Run the registration hooks of ``plugin`` on a fresh registry per slot.

    Only hooks marked with ``@hookimpl`` are called, as the plugin host would. The registries
    returned are frozen.

    Raises:
        ConformanceError: a hook raised, or registered a duplicate or invalid name or options.
    """
    label = plugin_label(plugin)
    hooks: dict[str, Callable[..., Any]] = {}
    pm = pluggy.PluginManager(hookspecs.PROJECT)
    for attr, value in _hook_candidates(plugin):
        if pm.parse_hookimpl_opts(plugin, attr) is not None:
            hooks[_spec_name(attr, value)] = value
    registries: dict[str, Registry] = {}
    for slot in SLOTS:
        registry = _CheckingRegistry(slot)
        registry.bind(Provenance(label))
        hook = hooks.get(hookspecs.REGISTRATION_HOOKS[slot])
        if hook is not None:
            try:
                hook(registry=registry)
            except ConformanceError:
                raise
            except Exception as exc:
                raise ConformanceError(
                    f"plugin {label!r}: {hookspecs.REGISTRATION_HOOKS[slot]} raised "
                    f"{type(exc).__name__}: {exc}; a registration hook must only call "
                    f"registry.add."
                ) from None
        registry.freeze()
        registries[slot] = registry
    return registries


_TOML_TYPES = (bool, int, float, str, list, tuple, dict)


def check_registration(plugin: object) -> None:
    """Check what the registration hooks of ``plugin`` add.

    The plugin must register at least one implementation, under distinct non-empty names;
    each implementation's options must be a dataclass whose every field has a default that a
    TOML config can write, and which builds with those defaults (:func:`check_options`); its
    capabilities must be names, none a misspelt known one (:func:`check_capabilities`).

    Args:
        plugin: the plugin object, usually a module.

    Raises:
        ConformanceError: the plugin registers nothing, a name twice, or bad options.
    """
    label = plugin_label(plugin)
    registries = registered_implementations(plugin)
    impls = [impl for registry in registries.values() for impl in registry]
    if not impls:
        hooks = ", ".join(hookspecs.REGISTRATION_HOOKS.values())
        raise ConformanceError(
            f"plugin {label!r} registers no implementation in any slot; implement one of "
            f"{hooks} with @hookimpl and call registry.add in it."
        )
    for impl in impls:
        check_options(impl)
        check_capabilities(impl)


def check_options(impl: Implementation) -> None:
    """Check that ``impl``'s options dataclass builds from its defaults, all TOML values.

    Raises:
        ConformanceError: the options do not build with their defaults, or a default is of a
            type a TOML configuration cannot give.
    """
    where = f"{impl.slot} {impl.name!r}"
    if impl.options is None:
        return
    if not dataclasses.is_dataclass(impl.options) or not isinstance(impl.options, type):
        raise ConformanceError(f"{where}: its options must be a dataclass type.")
    try:
        defaults = impl.options()
    except Exception as exc:
        raise ConformanceError(
            f"{where}: its options {impl.options.__name__}() fail with their own defaults "
            f"({type(exc).__name__}: {exc}); make every default valid."
        ) from None
    for f in dataclasses.fields(defaults):
        value = getattr(defaults, f.name)
        if not isinstance(value, _TOML_TYPES):
            raise ConformanceError(
                f"{where}: option {f.name!r} defaults to a {type(value).__name__}, which a TOML "
                f"config cannot give; use a bool, int, float, str, list or tuple."
            )


PLUGIN_CHECKS: tuple[Callable[[object], None], ...] = (check_hookimpls, check_registration)
"""The checks that look at a plugin object itself, in the order they run."""


# -- the catalogue of slot checks ---------------------------------------------------------------


CheckKind = Literal["contract", "quality"]
"""A contract check (a run needs it to hold) or a quality check (how well a plugin works)."""

SlotRunner = Callable[[Any, Any], None]
"""A slot check: ``check(impl, kit)``, with ``impl`` a registered implementation or a bare
factory and ``kit`` the slot's :class:`~viewatlas.testing.kit.Kit`."""


@dataclass(frozen=True)
class SlotCheck:
    """A check of one implementation of a slot.

    Attributes:
        slot: the slot whose implementations it checks.
        name: the name of the public ``check_*`` function it runs (the test id).
        run: the check, ``run(impl, kit)``; raises :class:`ConformanceError`.
        requires: capabilities the implementation must declare for the check to apply.
        gate: when it fails, the later checks of the implementation are skipped.
        kind: ``"contract"``: what every implementation must do for a run to work (types,
            determinism, inputs left unchanged); ``"quality"``: how well it does its job
            (accuracy on held-out pairs, stability under noise), which a plugin may fail
            knowingly, declared as an expected failure.
    """

    slot: str
    name: str
    run: SlotRunner
    requires: frozenset[str] = frozenset()
    gate: bool = False
    kind: CheckKind = "contract"

    @classmethod
    def of(
        cls,
        slot: str,
        run: SlotRunner,
        *,
        requires: Iterable[str] = (),
        gate: bool = False,
        kind: CheckKind = "contract",
    ) -> SlotCheck:
        """The check ``run`` of ``slot``, named after the function."""
        return cls(slot, run.__name__, run, frozenset(requires), gate, kind)

    def skip_reason(self, impl: Implementation) -> str | None:
        """Why the check does not apply to ``impl``, or ``None`` when it does."""
        missing = sorted(self.requires - impl.capabilities)
        if not missing:
            return None
        declared = ", ".join(sorted(impl.capabilities)) or "none"
        return (
            f"{impl.slot} {impl.name!r} does not declare capability "
            + ", ".join(repr(m) for m in missing)
            + f" (it declares: {declared})"
        )


SLOT_CHECKS: dict[str, list[SlotCheck]] = {slot: [] for slot in SLOTS}
"""The checks added to each slot with :func:`slot_check`, beyond those its module declares."""

SLOT_CHECK_MODULES: dict[str, str] = {spec.name: spec.checks for spec in SLOT_SPECS}
"""The module holding each slot's ``CHECKS`` and ``KIT``; it is imported the first time they
are needed."""

KNOWN_CAPABILITIES: dict[str, frozenset[str]] = {s.name: s.capabilities for s in SLOT_SPECS}
"""The capabilities the kit reads, per slot: a declared one close to these is likely a typo."""

_R = TypeVar("_R", bound=SlotRunner)


def slot_check(
    slot: str,
    name: str | None = None,
    *,
    requires: Iterable[str] = (),
    gate: bool = False,
    kind: CheckKind = "contract",
) -> Callable[[_R], _R]:
    """Add the decorated check ``check(impl, kit)`` to ``slot`` (for checks of your own; the
    kit's are declared in each module's ``CHECKS``).

    Args:
        slot: the slot.
        name: the check's name (the test id); the function's name when ``None``. A check
            added under the name of a declared one replaces it.
        requires: capabilities the implementation must declare for it to apply.
        gate: skip the implementation's later checks when this one fails.
        kind: ``"contract"`` or ``"quality"`` (:class:`SlotCheck`).
    """
    if slot not in SLOT_CHECKS:
        raise ValueError(f"no slot named {slot!r}")

    def register(run: _R) -> _R:
        check = SlotCheck.of(slot, run, requires=requires, gate=gate, kind=kind)
        if name is not None:
            check = dataclasses.replace(check, name=name)
        checks = SLOT_CHECKS[slot]
        checks[:] = [c for c in checks if c.name != check.name]
        checks.append(check)
        return run

    return register


def slot_checks(slot: str) -> list[SlotCheck]:
    """The checks of ``slot``: those its module declares (``CHECKS``, imported on first
    use), then those added with :func:`slot_check` (an added check replaces a declared one
    of the same name)."""
    module = SLOT_CHECK_MODULES.get(slot)
    declared: tuple[SlotCheck, ...] = ()
    if module is not None:
        declared = getattr(importlib.import_module(module), "CHECKS", ())
    added = {c.name: c for c in SLOT_CHECKS.get(slot, ())}
    checks = [added.pop(c.name, c) for c in declared]
    return checks + list(added.values())


def check_capabilities(impl: Implementation) -> None:
    """Check that ``impl`` declares its capabilities as names, none a likely typo.

    Capabilities (``registry.add(..., capabilities=("pose", "batch"))``) tell the kit which
    checks apply. A name the kit does not know is allowed, unless it is close to one it knows.

    Raises:
        ConformanceError: a capability is not a non-empty string, or looks like a misspelt
            known capability.
    """
    where = f"{impl.slot} {impl.name!r}"
    known = KNOWN_CAPABILITIES.get(impl.slot, frozenset())
    for capability in sorted(impl.capabilities, key=str):
        if not isinstance(capability, str) or not capability:
            raise ConformanceError(
                f"{where} declares capability {capability!r}; capabilities are non-empty names."
            )
        if capability in known or not known:
            continue
        best = process.extractOne(capability, sorted(known))
        if best is not None and best[1] >= 75:
            raise ConformanceError(
                f"{where} declares capability {capability!r}, which the kit does not know; did "
                f"you mean {best[0]!r}? (known: {', '.join(sorted(known))})"
            )


__all__ = [
    "KNOWN_CAPABILITIES",
    "PLUGIN_CHECKS",
    "SLOT_CHECKS",
    "SLOT_CHECK_MODULES",
    "CheckKind",
    "ConformanceError",
    "SlotCheck",
    "check_capabilities",
    "check_hookimpls",
    "check_options",
    "check_registration",
    "hook_specs",
    "plugin_label",
    "registered_implementations",
    "slot_check",
    "slot_checks",
]
