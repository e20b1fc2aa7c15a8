"""The conformance kit: prove that a plugin honours its slot's contract.

It ships inside the package so that a third-party plugin's own test suite can run it. Three
ways in:

- plain checks, usable without pytest, each raising :class:`ConformanceError` with a message
  that says what to fix: :func:`check_hookimpls`, :func:`check_registration`, and the checks
  of each slot: the sensor checks (``check_sensor_*``, on a sensor built with
  :func:`make_sensor`), the view-encoder checks (``check_encoder_*``), the heavy-change checks
  (``check_heavy_change_*``), the inverse-memory checks (``check_memory_*``) and the
  loop-filter checks (``check_filter_*``), and the replay-source checks (``check_replay_*``,
  on a source built with :func:`make_replay`). The helpers that build what the encoder,
  heavy-change, memory and filter checks take live in their modules:
  :mod:`~viewatlas.testing.encoder_checks`, :mod:`~viewatlas.testing.heavy_change_checks`,
  :mod:`~viewatlas.testing.memory_checks` and :mod:`~viewatlas.testing.filter_checks`;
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
from viewatlas.testing.encoder_checks import (
    check_encoder_builds,
    check_encoder_code_shape_and_dtype,
    check_encoder_deterministic,
    check_encoder_does_not_mutate_view,
    check_encoder_handles_no_returns,
    check_encoder_repeatable,
    check_encoder_scan_order,
    check_encoder_seed_independent,
    check_encoder_stable_under_tiny_noise,
)
from viewatlas.testing.filter_checks import (
    check_filter_builds,
    check_filter_does_not_mutate,
    check_filter_handles_empty,
    check_filter_heading_limit,
    check_filter_idempotent,
    check_filter_needs_compass,
    check_filter_needs_oracle,
    check_filter_returns_subset,
)
from viewatlas.testing.heavy_change_checks import (
    check_heavy_change_builds,
    check_heavy_change_decision_follows_score,
    check_heavy_change_deterministic,
    check_heavy_change_does_not_mutate,
    check_heavy_change_many_matches_single,
    check_heavy_change_result_types,
    check_heavy_change_self_is_not_heavy,
    check_heavy_change_symmetric,
    check_heavy_change_uses_the_prescription,
)
from viewatlas.testing.memory_checks import (
    check_memory_builds,
    check_memory_deterministic,
    check_memory_does_not_mutate,
    check_memory_held_out_accuracy,
    check_memory_reachability,
    check_memory_state_round_trip,
    check_memory_zero_command,
)
from viewatlas.testing.pytest_helpers import PluginCheck, parametrize_with_checks
from viewatlas.testing.replay_checks import (
    check_replay_contract,
    check_replay_malformed,
    check_replay_missing_file,
    check_replay_repeatable,
    check_replay_scans,
    make_replay,
)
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
    "check_encoder_builds",
    "check_encoder_code_shape_and_dtype",
    "check_encoder_deterministic",
    "check_encoder_does_not_mutate_view",
    "check_encoder_handles_no_returns",
    "check_encoder_repeatable",
    "check_encoder_scan_order",
    "check_encoder_seed_independent",
    "check_encoder_stable_under_tiny_noise",
    "check_filter_builds",
    "check_filter_does_not_mutate",
    "check_filter_handles_empty",
    "check_filter_heading_limit",
    "check_filter_idempotent",
    "check_filter_needs_compass",
    "check_filter_needs_oracle",
    "check_filter_returns_subset",
    "check_heavy_change_builds",
    "check_heavy_change_decision_follows_score",
    "check_heavy_change_deterministic",
    "check_heavy_change_does_not_mutate",
    "check_heavy_change_many_matches_single",
    "check_heavy_change_result_types",
    "check_heavy_change_self_is_not_heavy",
    "check_heavy_change_symmetric",
    "check_heavy_change_uses_the_prescription",
    "check_hookimpls",
    "check_memory_builds",
    "check_memory_deterministic",
    "check_memory_does_not_mutate",
    "check_memory_held_out_accuracy",
    "check_memory_reachability",
    "check_memory_state_round_trip",
    "check_memory_zero_command",
    "check_options",
    "check_plugin",
    "check_registration",
    "check_replay_contract",
    "check_replay_malformed",
    "check_replay_missing_file",
    "check_replay_repeatable",
    "check_replay_scans",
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
    "make_replay",
    "make_sensor",
    "parametrize_with_checks",
    "registered_implementations",
    "run_cli",
    "sensor_poses",
    "slot_check",
    "slot_checks",
]
