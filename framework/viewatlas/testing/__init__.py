"""The conformance kit: prove that a plugin honours its slot's contract.

It ships inside the package so that a third-party plugin's own test suite can run it, in the
shape of scikit-learn's ``check_estimator`` and Gymnasium's ``check_env``:

- :func:`check_plugin` runs every check for the slots a plugin fills and returns a
  :class:`CheckReport` (passed, failed with the message, skipped with the reason); the checks
  that apply are chosen from the capabilities each implementation declares;
- :func:`parametrize_with_checks` turns them into one pytest test per (plugin, check);
- the checks themselves, usable without pytest, each raising :class:`ConformanceError` with a
  message that says what to fix: the plugin checks :func:`check_hookimpls` and
  :func:`check_registration`, and the checks of each slot, all of one shape
  ``check_x(impl, kit)``: ``impl`` a registered implementation or a bare factory, ``kit`` the
  slot's :class:`Kit` (:func:`slot_kit`), which builds components and gives the samples.
  :func:`slot_checks` lists a slot's checks, each a :class:`SlotCheck` that says whether it
  is a contract check or a quality check; they live in one module per slot
  (``viewatlas.testing.sensor_checks``, ``encoder_checks``, ``heavy_change_checks``,
  ``memory_checks``, ``filter_checks``, ``observer_checks``, ``replay_checks``).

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
    CheckKind,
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
from viewatlas.testing.kit import Kit, slot_kit
from viewatlas.testing.pytest_helpers import PluginCheck, parametrize_with_checks
from viewatlas.testing.report import CheckReport, CheckResult, check_plugin, run_cli

__all__ = [
    "PLUGIN_CHECKS",
    "SLOT_CHECKS",
    "CheckKind",
    "CheckReport",
    "CheckResult",
    "ConformanceError",
    "Kit",
    "PluginCheck",
    "SlotCheck",
    "check_capabilities",
    "check_hookimpls",
    "check_options",
    "check_plugin",
    "check_registration",
    "parametrize_with_checks",
    "registered_implementations",
    "run_cli",
    "slot_check",
    "slot_checks",
    "slot_kit",
]
