"""The conformance kit: prove that a plugin honours its slot's contract.

It ships inside the package so that a third-party plugin's own test suite can run it. Three
ways in:

- plain checks, usable without pytest, each raising :class:`ConformanceError` with a message
  that says what to fix: :func:`check_hookimpls`, :func:`check_registration`, and the sensor
  checks (``check_sensor_*``, on a sensor built with :func:`make_sensor`);
- :func:`check_plugin` runs every check for the slots a plugin fills and returns a
  :class:`CheckReport` (passed, failed with the message, skipped with the reason);
- :func:`parametrize_with_checks` turns them into one pytest test per (plugin, check).

From the command line: ``viewatlas check-plugin NAME`` or ``python -m viewatlas.testing NAME``.

Example:
    >>> from viewatlas.testing import ConformanceError, check_hookimpls
    >>> import types
    >>> plugin = types.ModuleType("my_plugin")
    >>> def viewatlas_register_sensr(registry): ...
    >>> plugin.viewatlas_register_sensr = viewatlas_register_sensr
    >>> try:
    ...     check_hookimpls(plugin)
    ... except ConformanceError as exc:
    ...     print(str(exc).split(" (")[1])
    did you mean viewatlas_register_sensor? rename it).
"""

from __future__ import annotations

from viewatlas.testing.checks import (
    PLUGIN_CHECKS,
    SLOT_CHECKS,
    ConformanceError,
    SlotCheck,
    check_capabilities,
    check_hookimpls,
    check_options,
    check_registration,
    registered_implementations,
    slot_check,
    slot_checks,
)
from viewatlas.testing.pytest_helpers import PluginCheck, parametrize_with_checks
from viewatlas.testing.report import CheckReport, CheckResult, check_plugin, run_cli
from viewatlas.testing.sensor_checks import (
    check_sensor_batch_matches_single,
    check_sensor_bearings_increasing,
    check_sensor_builds,
    check_sensor_compass,
    check_sensor_deterministic,
    check_sensor_does_not_mutate_input,
    check_sensor_info,
    check_sensor_no_nan,
    check_sensor_no_return_declared,
    check_sensor_seed_independent,
    check_sensor_view_shape_and_dtype,
    check_sensor_views_stay_unchanged,
    make_context,
    make_sensor,
    sensor_poses,
)

__all__ = [
    "PLUGIN_CHECKS",
    "SLOT_CHECKS",
    "CheckReport",
    "CheckResult",
    "ConformanceError",
    "PluginCheck",
    "SlotCheck",
    "check_capabilities",
    "check_hookimpls",
    "check_options",
    "check_plugin",
    "check_registration",
    "check_sensor_batch_matches_single",
    "check_sensor_bearings_increasing",
    "check_sensor_builds",
    "check_sensor_compass",
    "check_sensor_deterministic",
    "check_sensor_does_not_mutate_input",
    "check_sensor_info",
    "check_sensor_no_nan",
    "check_sensor_no_return_declared",
    "check_sensor_seed_independent",
    "check_sensor_view_shape_and_dtype",
    "check_sensor_views_stay_unchanged",
    "make_context",
    "make_sensor",
    "parametrize_with_checks",
    "registered_implementations",
    "run_cli",
    "sensor_poses",
    "slot_check",
    "slot_checks",
]
