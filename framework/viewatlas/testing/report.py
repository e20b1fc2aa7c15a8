"""Running every check a plugin is subject to: :func:`check_plugin`, its report, and the CLI.

A plugin is subject to the plugin checks (:data:`~viewatlas.testing.checks.PLUGIN_CHECKS`)
and, for each implementation it registers, to the checks of that implementation's slot. A
check that does not apply (a capability the implementation does not declare) is reported as
skipped, with the reason.
"""

from __future__ import annotations

import functools
import importlib
import importlib.util
import re
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass, field
from types import ModuleType
from typing import TYPE_CHECKING, Literal, TextIO

from viewatlas.core.errors import PluginError
from viewatlas.core.registry import Implementation, unknown_name_message
from viewatlas.core.slots import SLOTS
from viewatlas.testing.checks import (
    PLUGIN_CHECKS,
    CheckKind,
    ConformanceError,
    SlotCheck,
    plugin_label,
    registered_implementations,
    slot_checks,
)
from viewatlas.testing.kit import Kit, slot_kit

if TYPE_CHECKING:
    from viewatlas.host import PluginHost
    from viewatlas.world.world import World

Status = Literal["passed", "failed", "skipped"]


@dataclass(frozen=True)
class CheckResult:
    """The outcome of one check.

    Attributes:
        subject: what was checked: the plugin's name, or ``"slot:name"`` of an implementation.
        check: the check's name (a ``check_*`` function).
        status: ``"passed"``, ``"failed"`` or ``"skipped"``.
        message: why it failed or was skipped; empty when it passed.
        kind: ``"contract"`` or ``"quality"``: whether a run needs the check to hold, or it
            measures how well the plugin works (:class:`~viewatlas.testing.checks.SlotCheck`).
    """

    subject: str
    check: str
    status: Status
    message: str = ""
    kind: CheckKind = "contract"

    @property
    def id(self) -> str:
        """A readable id such as ``"range1d-check_sensor_bearings_increasing"``."""
        return f"{self.subject.split(':', 1)[-1]}-{self.check}"


@dataclass
class CheckReport:
    """Every check run on one plugin, in order."""

    plugin: str
    results: list[CheckResult] = field(default_factory=list)

    def __iter__(self) -> Iterator[CheckResult]:
        return iter(self.results)

    def _with(self, status: Status) -> list[CheckResult]:
        return [r for r in self.results if r.status == status]

    @property
    def passed(self) -> list[CheckResult]:
        """The checks that passed."""
        return self._with("passed")

    @property
    def failed(self) -> list[CheckResult]:
        """The checks that failed."""
        return self._with("failed")

    @property
    def skipped(self) -> list[CheckResult]:
        """The checks that did not apply, each with its reason."""
        return self._with("skipped")

    @property
    def ok(self) -> bool:
        """Whether no check failed."""
        return not self.failed

    def result(self, check: str, subject: str | None = None) -> CheckResult:
        """The result of ``check`` (on ``subject``, when a plugin has several).

        Raises:
            KeyError: no such check was run.
        """
        for r in self.results:
            if r.check == check and (subject is None or r.subject == subject):
                return r
        raise KeyError(check)

    @property
    def contract_ok(self) -> bool:
        """Whether every contract check held (quality checks aside)."""
        return not any(r.kind == "contract" for r in self.failed)

    def summary(self) -> str:
        """One line: how many checks passed, failed and were skipped (and how many of the
        failures are quality checks)."""
        quality = sum(r.kind == "quality" for r in self.failed)
        of_them = f" ({quality} of them quality)" if quality else ""
        return (
            f"{self.plugin}: {len(self.passed)} passed, {len(self.failed)} failed{of_them}, "
            f"{len(self.skipped)} skipped"
        )

    def raise_for_failures(self) -> None:
        """Raise :class:`ConformanceError` listing every failed check, if any failed."""
        if self.failed:
            lines = [f"{r.id}: {r.message}" for r in self.failed]
            raise ConformanceError(
                f"plugin {self.plugin!r} fails {len(lines)} conformance check(s):\n"
                + "\n".join(lines)
            )


# -- finding what to check ---------------------------------------------------------------------


@dataclass(frozen=True)
class PluginTarget:
    """A plugin object to check, and the name to report it under."""

    name: str
    plugin: object


def resolve_plugin(obj_or_name: object, host: PluginHost | None = None) -> PluginTarget:
    """The plugin to check, from a plugin object or the name of something registered.

    A name is looked up in ``host`` (a fresh :class:`~viewatlas.host.PluginHost` of the
    installed entry points when ``None``): ``"slot:name"`` or a bare implementation name
    (``"range1d"``), whose registering plugin is checked; a plugin's own name; or the dotted
    name of an importable module with ``viewatlas_*`` hooks, not installed as an entry point
    (``"viewatlas_my_sonar"``, with its folder on ``sys.path``).

    Raises:
        PluginError: no implementation or plugin has that name, or a bare name is registered
            in several slots.
    """
    if not isinstance(obj_or_name, str):
        return PluginTarget(plugin_label(obj_or_name), obj_or_name)
    if host is None:
        from viewatlas.host import PluginHost

        host = PluginHost()
    name = obj_or_name
    impl = _find_implementation(host, name)
    plugin_name = impl.provenance.plugin if impl is not None else name
    for loaded in host.plugins:
        if loaded.name == plugin_name:
            return PluginTarget(loaded.name, loaded.plugin)
    if impl is not None:
        raise PluginError(
            f"{impl.slot} {impl.name!r} comes from {plugin_name!r}, which is not a loaded "
            f"plugin module; check the plugin object with check_plugin(module) instead."
        )
    module = _plugin_module(name)
    if module is not None:  # a plugin module not installed as an entry point
        return PluginTarget(name, module)
    names = sorted(
        {i.name for slot in SLOTS for i in host.registry(slot)} | {p.name for p in host.plugins}
    )
    raise PluginError(unknown_name_message("plugin or implementation", name, names))


def _plugin_module(name: str) -> ModuleType | None:
    """The module ``name`` when it can be imported and has a ``viewatlas_*`` hook, else
    ``None``; a module that fails to import is the plugin's error, named as such.

    Raises:
        PluginError: the module exists but raises when imported.
    """
    if not re.fullmatch(r"[A-Za-z_]\w*(\.[A-Za-z_]\w*)*", name):
        return None
    try:
        if importlib.util.find_spec(name) is None:
            return None
        module = importlib.import_module(name)
    except ModuleNotFoundError:
        return None
    except Exception as exc:  # any failure to import is the plugin's, named as such
        raise PluginError(
            f"plugin module {name!r} failed to import: {type(exc).__name__}: {exc}"
        ) from None
    hooks = [attr for attr in vars(module) if attr.startswith("viewatlas_")]
    return module if hooks else None


def _find_implementation(host: PluginHost, name: str) -> Implementation | None:
    slot, sep, rest = name.partition(":")
    if sep and slot in SLOTS:
        return host.registry(slot).get(rest)
    found = [host.registry(s).get(name) for s in SLOTS if name in host.registry(s)]
    if len(found) > 1:
        slots = ", ".join(i.slot for i in found)
        raise PluginError(
            f"{name!r} is registered in several slots ({slots}); name one as 'slot:{name}'."
        )
    return found[0] if found else None


# -- running ---------------------------------------------------------------------------------


@dataclass(frozen=True)
class PlannedCheck:
    """One check to run on a plugin: a plugin check, or a slot check of one implementation."""

    subject: str
    name: str
    plugin_check: Callable[[object], None] | None = None
    slot_check: SlotCheck | None = None
    skip: str | None = None

    @property
    def id(self) -> str:
        """A readable id such as ``"range1d-check_sensor_bearings_increasing"``."""
        return f"{self.subject.split(':', 1)[-1]}-{self.name}"

    @property
    def kind(self) -> CheckKind:
        """``"contract"``, or ``"quality"`` for a quality check of a slot."""
        return "contract" if self.slot_check is None else self.slot_check.kind


def plan_checks(target: PluginTarget) -> list[PlannedCheck]:
    """Every check ``target`` is subject to, in order, with the reason for any skip.

    The implementations are found by running the plugin's registration hooks on fresh
    registries; if that fails, :func:`~viewatlas.testing.checks.check_registration` reports
    it and no slot check is planned.
    """
    planned = [PlannedCheck(target.name, c.__name__, plugin_check=c) for c in PLUGIN_CHECKS]
    try:
        registries = registered_implementations(target.plugin)
    except ConformanceError:
        return planned
    for slot in SLOTS:
        checks = slot_checks(slot)
        for impl in registries[slot]:
            subject = f"{slot}:{impl.name}"
            if not checks:
                planned.append(
                    PlannedCheck(
                        subject,
                        f"check_{slot}",
                        skip=f"the kit has no checks for the {slot} slot yet",
                    )
                )
            for check in checks:
                planned.append(
                    PlannedCheck(
                        subject, check.name, slot_check=check, skip=check.skip_reason(impl)
                    )
                )
    return planned


def run_planned(
    planned: PlannedCheck,
    target: PluginTarget,
    world: World | None = None,
    kits: Mapping[str, Kit] | None = None,
) -> None:
    """Run one planned check on ``target``, with the slot's kit from ``kits`` or else the
    shared kit of ``world`` (:func:`shared_kit`).

    Raises:
        ConformanceError: the check failed.
    """
    if planned.plugin_check is not None:
        planned.plugin_check(target.plugin)
        return
    assert planned.slot_check is not None
    slot, _, name = planned.subject.partition(":")
    impl = registered_implementations(target.plugin)[slot].get(name)
    kit = (kits or {}).get(slot) or shared_kit(slot, world)
    planned.slot_check.run(impl, kit)


@functools.lru_cache(maxsize=16)
def shared_kit(slot: str, world: World | None = None) -> Kit:
    """The kit of ``slot`` in ``world`` that every run of the kit shares, so that its
    samples are made once (a kit's samples are never changed by the checks)."""
    return slot_kit(slot, world=world)


def check_plugin(
    obj_or_name: object,
    *,
    host: PluginHost | None = None,
    world: World | None = None,
    kits: Mapping[str, Kit] | None = None,
) -> CheckReport:
    """Run every check for the slots a plugin fills and report each one.

    Args:
        obj_or_name: a plugin object (usually a module), or the name of a registered
            implementation (``"range1d"``, ``"sensor:range1d"``) or plugin, whose plugin
            module is checked.
        host: where to look names up; a fresh :class:`~viewatlas.host.PluginHost` when
            ``None``.
        world: the world the kit's samples are made in; the paper world when ``None``.
        kits: kits of your own for some slots, by slot name, for example
            ``{"heavy_change": HeavyChangeKit(encoder="my-encoder")}`` to check a heavy-change
            test on the codes of the encoder it is meant for.

    Returns:
        A report listing each check as passed, failed (with the message) or skipped (with
        the reason). Call :meth:`CheckReport.raise_for_failures` to turn failures into a
        :class:`ConformanceError`.

    Raises:
        PluginError: a name that nothing registers.
    """
    target = resolve_plugin(obj_or_name, host)
    report = CheckReport(target.name)
    gated: dict[str, str] = {}
    for planned in plan_checks(target):
        reason = planned.skip or gated.get(planned.subject)
        if reason is not None:
            report.results.append(
                CheckResult(planned.subject, planned.name, "skipped", reason, planned.kind)
            )
            continue
        try:
            run_planned(planned, target, world, kits)
        except ConformanceError as exc:
            report.results.append(
                CheckResult(planned.subject, planned.name, "failed", str(exc), planned.kind)
            )
            if planned.slot_check is not None and planned.slot_check.gate:
                gated[planned.subject] = f"{planned.name} failed"
            continue
        except Exception as exc:  # the plugin made the check itself fail: report, go on
            message = f"the check raised {type(exc).__name__}: {exc}"
            report.results.append(
                CheckResult(planned.subject, planned.name, "failed", message, planned.kind)
            )
            continue
        report.results.append(
            CheckResult(planned.subject, planned.name, "passed", "", planned.kind)
        )
    return report


_WORDS: dict[Status, str] = {"passed": "PASS", "failed": "FAIL", "skipped": "SKIP"}


def run_cli(name: str, out: TextIO, *, host: PluginHost | None = None) -> int:
    """Run the kit on ``name`` and print one line per check and a summary.

    This is ``viewatlas check-plugin NAME`` (and ``python -m viewatlas.testing NAME``).

    Args:
        name: a registered implementation (``"range1d"``, ``"sensor:range1d"``) or plugin.
        out: where to print.
        host: where to look ``name`` up; a fresh :class:`~viewatlas.host.PluginHost` of the
            installed entry points when ``None``.

    Returns:
        0 when no check failed, 1 otherwise.

    Raises:
        PluginError: nothing registers ``name``.
    """
    report = check_plugin(name, host=host)
    for r in report:
        line = f"{_WORDS[r.status]} {r.subject} {r.check}"
        if r.kind == "quality":
            line += " (quality)"
        out.write(f"{line}: {r.message}\n" if r.message else f"{line}\n")
    out.write(report.summary() + "\n")
    return 0 if report.ok else 1


__all__ = [
    "CheckReport",
    "CheckResult",
    "PlannedCheck",
    "PluginTarget",
    "check_plugin",
    "plan_checks",
    "resolve_plugin",
    "run_cli",
    "run_planned",
]
