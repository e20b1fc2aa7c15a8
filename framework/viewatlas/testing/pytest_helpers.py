"""The pytest face of the kit: :func:`parametrize_with_checks`.

Use it in a plugin's own test suite::

    from viewatlas.testing import parametrize_with_checks
    import my_plugin

    @parametrize_with_checks([my_plugin])
    def test_conformance(plugin, check):
        check(plugin)

Each (plugin, check) pair becomes one test with a readable id such as
``my-sensor-check_sensor_bearings_increasing``. A check that does not apply is a skipped test
with its reason; an expected failure is declared and becomes an ``xfail`` (strict: when it
starts passing, the test fails so the declaration gets removed). pytest is imported only when
the decorator is built, so the kit itself imports without it.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, TypeVar

from viewatlas.testing.report import PlannedCheck, PluginTarget, plan_checks, resolve_plugin
from viewatlas.testing.report import run_planned as _run_planned

if TYPE_CHECKING:
    from viewatlas.host import PluginHost
    from viewatlas.testing.kit import Kit
    from viewatlas.world.world import World

_F = TypeVar("_F", bound=Callable[..., Any])

ExpectedFailures = Mapping[str, str] | Callable[[PluginTarget], Mapping[str, str]]
"""Check names (or test ids) mapped to why they are expected to fail, or a function of the
plugin giving such a mapping."""


@dataclass(frozen=True)
class PluginCheck:
    """One check bound to the plugin it was collected for; call it as ``check(plugin)``.

    ``plugin`` is what was given to :func:`parametrize_with_checks` (an object or a name);
    the check runs on the plugin it resolved to at collection time.
    """

    planned: PlannedCheck
    target: PluginTarget
    world: World | None = None
    kits: Mapping[str, Kit] | None = None

    @property
    def name(self) -> str:
        """The check's name (a ``check_*`` function)."""
        return self.planned.name

    def __call__(self, plugin: object) -> None:
        """Run the check.

        Raises:
            ConformanceError: the plugin fails it.
        """
        _run_planned(self.planned, self.target, self.world, self.kits)

    def __repr__(self) -> str:
        return f"PluginCheck({self.planned.id})"


def parametrize_with_checks(
    plugins: Iterable[object],
    *,
    expected_failures: ExpectedFailures | None = None,
    host: PluginHost | None = None,
    world: World | None = None,
    kits: Mapping[str, Kit] | None = None,
) -> Callable[[_F], _F]:
    """A pytest decorator parametrizing ``test(plugin, check)`` over every check of each plugin.

    Args:
        plugins: plugin objects (modules) or names of registered implementations or plugins.
        expected_failures: ``{check name or test id: reason}`` (or a function of the plugin
            giving one); each becomes a strict ``xfail`` mark with the reason. A key that
            names no check of the plugins is a ``ValueError`` giving the nearest.
        host: where names are looked up; a fresh :class:`~viewatlas.host.PluginHost` when
            ``None``.
        world: the world the kit's samples are made in; the paper world when ``None``.
        kits: kits of your own for some slots, by slot name (as :func:`check_plugin` takes).

    Returns:
        ``pytest.mark.parametrize("plugin, check", ...)`` with ids like
        ``"range1d-check_sensor_bearings_increasing"``.
    """
    import pytest

    from viewatlas.testing.checks import ConformanceError

    plugins = list(plugins)
    if host is None and any(isinstance(p, str) for p in plugins):
        from viewatlas.host import PluginHost

        host = PluginHost()
    params = []
    everything: list[PlannedCheck] = []
    for plugin in plugins:
        target = resolve_plugin(plugin, host)
        if callable(expected_failures):
            expected: Mapping[str, str] = expected_failures(target)
        else:
            expected = expected_failures or {}
        planned_checks = plan_checks(target)
        everything += planned_checks
        if callable(expected_failures):
            _check_expected(expected, planned_checks, f"plugin {target.name!r}")
        for planned in planned_checks:
            marks = []
            if planned.skip is not None:
                marks.append(pytest.mark.skip(reason=planned.skip))
            reason = expected.get(planned.id, expected.get(planned.name))
            if reason is not None:
                marks.append(pytest.mark.xfail(reason=reason, raises=ConformanceError, strict=True))
            params.append(
                pytest.param(
                    plugin, PluginCheck(planned, target, world, kits), id=planned.id, marks=marks
                )
            )
    if expected_failures is not None and not callable(expected_failures):
        _check_expected(expected_failures, everything, "the plugins given")
    decorator: Callable[[_F], _F] = pytest.mark.parametrize("plugin, check", params)
    return decorator


def _check_expected(expected: Mapping[str, str], planned: list[PlannedCheck], plugin: str) -> None:
    """Refuse an ``expected_failures`` key that names no check of the plugin (a misspelt one
    would silently leave the failure it meant unexpected).

    Raises:
        ValueError: a key is neither a check's name nor a test id; the message gives the
            nearest.
    """
    from rapidfuzz import process

    known = sorted({p.name for p in planned} | {p.id for p in planned})
    for key in expected:
        if key not in known:
            best = process.extractOne(key, known)
            hint = f"; did you mean {best[0]!r}?" if best is not None else "."
            raise ValueError(
                f"expected_failures names {key!r}, which is neither a check nor a test id of "
                f"{plugin}{hint}"
            )


__all__ = ["ExpectedFailures", "PluginCheck", "parametrize_with_checks"]
