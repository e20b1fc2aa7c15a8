"""The conformance kit: it passes correct plugins, and rejects each broken one with the message
its author needs (the broken plugins are in ``tests/broken_plugins``, one defect each)."""

from __future__ import annotations

import importlib
import io
import os
import re
import shutil
import subprocess
import sys
import types
from collections.abc import Callable
from pathlib import Path

import pytest

import viewatlas.testing as kit
from broken_plugins import correct, float32_ranges
from broken_plugins.correct import RingOptions, RingSensor
from paths import ROOT
from viewatlas.core.errors import PluginError
from viewatlas.core.hookspecs import hookimpl
from viewatlas.core.registry import Registry
from viewatlas.core.slots import SLOTS
from viewatlas.host import PluginHost
from viewatlas.testing import (
    ConformanceError,
    check_plugin,
    parametrize_with_checks,
    registered_implementations,
    run_cli,
    sensor_checks,
)
from viewatlas.testing.samples import sensor_poses, world_scene
from viewatlas.testing.sensor_checks import SensorKit
from viewatlas.world.world import World

EXAMPLE = ROOT / "docs" / "example_plugin"

# module of tests/broken_plugins -> {the checks that must fail: a pattern of the message}
BROKEN: dict[str, dict[str, str]] = {
    "misspelt_hook": {
        "check_hookimpls": r"viewatlas_register_sensr matches no hook spec .*did you mean "
        r"viewatlas_register_sensor\? rename it",
        "check_registration": r"registers no implementation in any slot",
    },
    "default_argument": {
        "check_hookimpls": r"viewatlas_register_sensor gives argument 'registry' a default "
        r"value; pluggy calls such implementations without that argument, remove the default",
    },
    "unmarked_hook": {
        "check_hookimpls": r"viewatlas_register_sensor is not marked with @hookimpl, so pluggy "
        r"never calls it",
        "check_registration": r"registers no implementation in any slot",
    },
    "extra_argument": {
        "check_hookimpls": r"takes argument 'world', which the spec does not have; the spec's "
        r"arguments are: registry",
        "check_registration": r"viewatlas_register_sensor raised TypeError",
    },
    "duplicate_name": {
        "check_registration": r"registers the sensor name 'twin' twice; give each "
        r"implementation its own name",
    },
    "registers_nothing": {"check_registration": r"registers no implementation in any slot"},
    "options_not_dataclass": {
        "check_registration": r"sensor 'plain-options': its options must be a dataclass type",
    },
    "misspelt_capability": {
        "check_registration": r"declares capability 'bach', which the kit does not know; did "
        r"you mean 'batch'\?",
    },
    "factory_raises": {
        "check_sensor_builds": r"sensor 'raises' does not build: factory\(options, context\) "
        r"raised RuntimeError: no sonar hardware found",
    },
    "float32_ranges": {
        "check_sensor_view_shape_and_dtype": r"ranges have dtype float32; return float64",
    },
    "decreasing_bearings": {
        "check_sensor_bearings_increasing": r"bearings are not strictly increasing: beam 0 is "
        r"at 2.35619 rad and beam 1 at 2.22155 rad; order beams counter-clockwise",
    },
    "nan_ranges": {
        "check_sensor_no_nan": r"holds NaN at beams .*; report a beam with no return as inf "
        r"or max_range, as info.no_return declares, never NaN",
        "check_sensor_no_return_declared": r"reads nan; info.no_return is 'inf', so it must "
        r"read exactly inf",
    },
    "nondeterministic": {
        "check_sensor_deterministic": r"two sensors built with the same seed give different "
        r"views at pose 0 .*draw every random number from context.rng",
        "check_sensor_batch_matches_single": r"sense_batch\(\) row 0 differs from sense\(\)",
    },
    "mutates_poses": {
        "check_sensor_does_not_mutate_input": r"sense_batch\(\) changed the poses it was given"
        r".*work on a copy",
    },
    "wrong_no_return": {
        "check_sensor_no_return_declared": r"reads inf at beam \d+; info.no_return is "
        r"'max_range', so a beam with no return must read exactly max_range",
    },
    "missing_compass": {
        "check_sensor_compass": r"the view at pose 0 has compass None but info.compass is True",
    },
    "batch_mismatch": {
        "check_sensor_batch_matches_single": r"sense_batch\(\) row 0 differs from sense\(\) "
        r"at the same pose .*draw noise in pose order",
    },
    "reused_buffer": {
        "check_sensor_views_stay_unchanged": r"a view's ranges changed when the sensor sensed "
        r"again; return a fresh array for every view",
    },
    "noisy_deterministic": {
        "check_sensor_seed_independent": r"sensors built with seeds 1 and 2 give different "
        r"ranges at pose 0 .*declares 'deterministic'",
    },
}


def broken(name: str) -> types.ModuleType:
    """A module of tests/broken_plugins."""
    return importlib.import_module(f"broken_plugins.{name}")


def plugin_module(name: str, register: Callable[[Registry], None]) -> types.ModuleType:
    """A plugin module made on the fly, with ``register`` as its sensor registration hook."""
    module = types.ModuleType(name)
    module.viewatlas_register_sensor = hookimpl(register)  # type: ignore[attr-defined]
    return module


def pose_only_plugin() -> types.ModuleType:
    """A correct sensor that declares "pose" but not "batch"."""

    def viewatlas_register_sensor(registry: Registry) -> None:
        registry.add("single-ring", RingSensor, options=RingOptions, capabilities=("pose",))

    return plugin_module("single_ring", viewatlas_register_sensor)


# -- the correct plugin ----------------------------------------------------------------------


def test_correct_plugin_passes_every_check_that_applies() -> None:
    report = check_plugin(correct)
    assert report.ok, report.failed
    checks = [r.check for r in report]
    assert checks == ["check_hookimpls", "check_registration"] + [
        c.name for c in kit.slot_checks("sensor")
    ]
    # The reference sensor is noisy, so it does not declare "deterministic".
    assert [(r.check, r.message) for r in report.skipped] == [
        (
            "check_sensor_seed_independent",
            "sensor 'ring' does not declare capability 'deterministic' (it declares: batch, pose)",
        )
    ]
    report.raise_for_failures()


# -- broken plugins ----------------------------------------------------------------------------


@pytest.mark.parametrize("module", sorted(BROKEN))
def test_check_plugin_fails_exactly_the_checks_the_defect_breaks(module: str) -> None:
    report = check_plugin(broken(module))
    failed = {r.check: r.message for r in report.failed}
    assert set(failed) == set(BROKEN[module]), failed
    for check, pattern in BROKEN[module].items():
        assert re.search(pattern, failed[check]), failed[check]


def _plain_call(module: types.ModuleType, check: str) -> None:
    """Call the public check function ``check`` the way a plugin author would."""
    if check in ("check_hookimpls", "check_registration"):
        getattr(kit, check)(module)
        return
    (impl,) = list(registered_implementations(module)["sensor"])
    getattr(sensor_checks, check)(impl, SensorKit())


@pytest.mark.parametrize(
    ("module", "check"),
    [(m, c) for m, checks in sorted(BROKEN.items()) for c in checks],
    ids=lambda v: str(v),
)
def test_plain_check_raises_conformance_error_with_the_message(module: str, check: str) -> None:
    with pytest.raises(ConformanceError, match=BROKEN[module][check]):
        _plain_call(broken(module), check)


def test_conformance_error_is_an_assertion_error() -> None:
    with pytest.raises(AssertionError, match="dtype float32"):
        sensor_checks.check_sensor_view_shape_and_dtype(
            float32_ranges.Broken, SensorKit(options=RingOptions())
        )


def test_a_failed_build_skips_the_later_checks_and_says_why() -> None:
    report = check_plugin(broken("factory_raises"))
    later = [r for r in report if r.subject == "sensor:raises" and r.check != "check_sensor_builds"]
    assert later and all(r.status == "skipped" for r in later)
    reasons = {r.check: r.message for r in later}
    assert reasons.pop("check_sensor_seed_independent").endswith(
        "does not declare capability 'deterministic' (it declares: batch, pose)"
    )
    assert set(reasons.values()) == {"check_sensor_builds failed"}


def test_check_that_does_not_apply_is_reported_skipped_with_the_reason() -> None:
    report = check_plugin(pose_only_plugin())
    assert report.ok
    result = report.result("check_sensor_batch_matches_single")
    assert result.status == "skipped"
    assert result.message == (
        "sensor 'single-ring' does not declare capability 'batch' (it declares: pose)"
    )


def test_raise_for_failures_lists_each_failed_check() -> None:
    report = check_plugin(broken("nondeterministic"))
    with pytest.raises(ConformanceError) as caught:
        report.raise_for_failures()
    text = str(caught.value)
    assert "fails 2 conformance check(s)" in text
    assert "unseeded-check_sensor_deterministic: two sensors built" in text
    assert "unseeded-check_sensor_batch_matches_single: sense_batch() row 0" in text


# -- poses and sensors the kit builds ----------------------------------------------------------


def test_check_poses_are_fixed_collision_free_and_include_unwrapped_headings(
    paper_world: World,
) -> None:
    poses = sensor_poses(paper_world)
    assert poses.shape == (6, 3)
    assert (poses == sensor_poses(paper_world)).all()
    start = paper_world.robot.start
    assert poses[0].tolist() == [start.x, start.y, start.heading]
    clearance = world_scene(paper_world).clearance(poses[:, :2])
    assert (clearance >= paper_world.robot.radius).all()
    assert (abs(poses[:, 2]) > 3.15).any()
    poses[0, 0] = -1.0
    assert sensor_poses(paper_world)[0, 0] == start.x


def test_sensor_kit_builds_with_an_options_mapping() -> None:
    (impl,) = list(registered_implementations(correct)["sensor"])
    sensor = SensorKit(options={"beams": 12}, compass=False).build(impl)
    assert sensor.info.beams == 12 and sensor.info.compass is False
    with pytest.raises(ConformanceError, match="unknown option 'beems'"):
        SensorKit(options={"beems": 12}).build(impl)


def test_sensor_kit_gives_fresh_poses_and_the_context_of_a_run(paper_world: World) -> None:
    sensor_kit = SensorKit(world=paper_world)
    poses = sensor_kit.poses
    poses[0, 0] = -1.0
    assert sensor_kit.poses[0, 0] == paper_world.robot.start.x
    context = sensor_kit.context(3)
    assert context.world is paper_world and context.seed == 3
    assert context.scene is world_scene(paper_world) and context.compass is not None
    assert SensorKit(world=paper_world, compass=False).context(3).compass is None


# -- names, the host, the CLI ------------------------------------------------------------------


@pytest.fixture(scope="module")
def host() -> PluginHost:
    """A host with the reference plugin and the float32 one, beside the installed plugins."""
    return PluginHost([("reference", correct), ("float32-plugin", float32_ranges)])


@pytest.mark.parametrize("name", ["ring", "sensor:ring", "reference"])
def test_check_plugin_by_name_checks_the_plugin_that_registered_it(
    host: PluginHost, name: str
) -> None:
    report = check_plugin(name, host=host)
    assert report.plugin == "reference"
    assert report.ok
    assert {r.subject for r in report} == {"reference", "sensor:ring"}


def test_check_plugin_unknown_name_suggests_the_nearest(host: PluginHost) -> None:
    with pytest.raises(PluginError, match=r"no plugin or implementation named 'rign'.*'ring'"):
        check_plugin("rign", host=host)
    with pytest.raises(PluginError, match=r"no sensor named 'rign'.*Did you mean 'ring'\?"):
        check_plugin("sensor:rign", host=host)


def test_run_cli_prints_a_line_per_check_and_a_summary(host: PluginHost) -> None:
    out = io.StringIO()
    assert run_cli("ring", out, host=host) == 0
    lines = out.getvalue().splitlines()
    assert lines[0] == "PASS reference check_hookimpls"
    assert "PASS sensor:ring check_sensor_bearings_increasing" in lines
    assert re.fullmatch(r"reference: \d+ passed, 0 failed, 1 skipped", lines[-1])


def test_run_cli_fails_with_the_message(host: PluginHost) -> None:
    out = io.StringIO()
    assert run_cli("float32", out, host=host) == 1
    text = out.getvalue()
    assert (
        "FAIL sensor:float32 check_sensor_view_shape_and_dtype: the view at pose 0: ranges have "
        "dtype float32; return float64" in text
    )
    assert text.splitlines()[-1].startswith("float32-plugin: ")
    assert ", 1 failed, 1 skipped" in text


def test_the_kit_imports_without_pytest() -> None:
    code = "import sys; sys.modules['pytest'] = None; import viewatlas.testing; print('ok')"
    proc = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=60, check=False
    )
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == "ok"


# -- parametrize_with_checks -------------------------------------------------------------------

DEFAULT_PLUGINS = [p.name for p in PluginHost().plugins]


@parametrize_with_checks(DEFAULT_PLUGINS)
def test_default_plugins_conform(plugin: object, check: Callable[[object], None]) -> None:
    check(plugin)


@parametrize_with_checks(
    [float32_ranges],
    expected_failures={"check_sensor_view_shape_and_dtype": "float32 ranges, on purpose"},
)
def test_declared_expected_failure_is_an_xfail(
    plugin: object, check: Callable[[object], None]
) -> None:
    check(plugin)


def test_parametrize_gives_readable_ids_and_declared_marks() -> None:
    decorate = parametrize_with_checks(
        [float32_ranges, pose_only_plugin()],
        expected_failures={"check_sensor_view_shape_and_dtype": "float32 on purpose"},
    )

    def test_x(plugin: object, check: Callable[[object], None]) -> None:
        check(plugin)

    (mark,) = decorate(test_x).pytestmark  # type: ignore[attr-defined]
    assert mark.args[0] == "plugin, check"
    params = {p.id: p for p in mark.args[1]}
    assert "float32-check_sensor_bearings_increasing" in params
    assert "broken_plugins.float32_ranges-check_hookimpls" in params
    (xfail,) = params["float32-check_sensor_view_shape_and_dtype"].marks
    assert xfail.name == "xfail"
    assert xfail.kwargs["reason"] == "float32 on purpose"
    assert xfail.kwargs["strict"] is True and xfail.kwargs["raises"] is ConformanceError
    (skip,) = params["single-ring-check_sensor_batch_matches_single"].marks
    assert skip.name == "skip" and "does not declare capability 'batch'" in skip.kwargs["reason"]
    assert not params["single-ring-check_sensor_no_nan"].marks


# -- the example third-party plugin, installed for real ------------------------------------------


@pytest.mark.slow
def test_example_plugin_installs_registers_and_passes_the_kit(tmp_path: Path) -> None:
    source = tmp_path / "example_plugin"
    shutil.copytree(EXAMPLE, source, ignore=shutil.ignore_patterns("build", "*.egg-info"))
    target = tmp_path / "site"
    install = [sys.executable, "-m", "pip", "install", "--quiet", "--no-deps"]
    install += ["--no-build-isolation", "--no-index", "--target", str(target), str(source)]
    proc = subprocess.run(install, capture_output=True, text=True, timeout=120, check=False)
    assert proc.returncode == 0, proc.stderr
    env = {**os.environ, "PYTHONPATH": str(target)}
    code = (
        "import sys\n"
        "from viewatlas.host import PluginHost\n"
        "from viewatlas.testing import run_cli\n"
        "host = PluginHost()\n"
        "print('sensors:', ' '.join(host.registry('sensor').names()))\n"
        "impl = host.implementation('sensor', 'viewatlas_sonar:SonarRing')\n"
        "print('by attr:', impl.options.__name__, ' '.join(sorted(impl.capabilities)))\n"
        "sys.exit(run_cli('sonar-ring', sys.stdout))\n"
    )
    proc = subprocess.run(
        [sys.executable, "-c", code],
        env=env,
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )
    assert proc.returncode == 0, proc.stdout + proc.stderr
    lines = proc.stdout.splitlines()
    assert "sonar-ring" in lines[0].split()[1:]
    assert lines[1] == "by attr: SonarOptions batch deterministic pose"
    assert "PASS sensor:sonar-ring check_sensor_no_return_declared" in lines
    assert "PASS sensor:sonar-ring check_sensor_batch_matches_single" in lines
    assert re.fullmatch(r"sonar: 14 passed, 0 failed, 0 skipped", lines[-1])
    # The plugin's own test suite runs the kit through parametrize_with_checks.
    proc = subprocess.run(
        [sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", str(source / "tests")],
        env=env,
        cwd=source,
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert re.search(r"\b14 passed\b", proc.stdout), proc.stdout


def test_plugin_guide_shows_the_example_plugin_as_it_is() -> None:
    guide = (ROOT / "docs" / "plugins.md").read_text()
    for path in (
        "pyproject.toml",
        "viewatlas_sonar/__init__.py",
        "tests/test_sonar_conformance.py",
    ):
        text = (EXAMPLE / path).read_text()
        assert f"\n{text}```" in guide, f"docs/plugins.md does not show {path} as it is"


# -- contract and quality checks ---------------------------------------------------------------


def test_a_plugin_failing_only_a_quality_check_keeps_its_contract() -> None:
    report = check_plugin(broken("memory_blind"))
    failed = [(r.check, r.kind) for r in report.failed]
    assert failed == [("check_memory_held_out_accuracy", "quality")]
    assert not report.ok and report.contract_ok
    assert report.summary().endswith("1 failed (1 of them quality), 0 skipped")


def test_a_contract_failure_is_not_a_quality_one() -> None:
    report = check_plugin(broken("memory_unseeded"))
    assert [r.kind for r in report.failed] == ["contract"]
    assert not report.contract_ok


def test_every_quality_check_is_declared_as_such() -> None:
    quality = sorted(c.name for slot in SLOTS for c in kit.slot_checks(slot) if c.kind == "quality")
    assert quality == [
        "check_encoder_stable_under_tiny_noise",
        "check_heavy_change_uses_the_prescription",
        "check_memory_held_out_accuracy",
    ]
