"""``viewatlas new-plugin`` writes, for every slot, a package that passes the kit as written
and that a run selects with ``--set``; docs/plugins.md shows each slot's example as it is, names
every check and capability, and its Python examples run."""

from __future__ import annotations

import doctest
import importlib
import json
import os
import re
import subprocess
import sys
import tomllib
from collections.abc import Callable
from pathlib import Path
from types import ModuleType

import pytest

from broken_plugins import correct
from paths import ROOT
from viewatlas.cli import main
from viewatlas.core.slots import SLOT_SPECS, SLOTS
from viewatlas.testing import check_plugin, parametrize_with_checks, scaffold, slot_checks
from viewatlas.testing.scaffold import PluginNames, new_plugin, template

GUIDE = ROOT / "docs" / "plugins.md"


@pytest.fixture
def generate(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, request: pytest.FixtureRequest
) -> Callable[[str, str], ModuleType]:
    """Write a plugin with ``new-plugin`` and import it from its folder (no installation)."""

    def make(slot: str, name: str) -> ModuleType:
        folder = tmp_path / name
        new_plugin(slot, name, folder)
        monkeypatch.syspath_prepend(str(folder))
        module = PluginNames(name).module
        request.addfinalizer(lambda: sys.modules.pop(module, None))
        return importlib.import_module(module)

    return make


@pytest.mark.parametrize("slot", SLOTS)
def test_a_new_plugin_of_every_slot_passes_the_kit_as_written(
    slot: str, generate: Callable[[str, str], ModuleType]
) -> None:
    name = "kit-" + slot.replace("_", "-")
    module = generate(slot, name)
    report = check_plugin(module)
    assert report.ok, [f"{r.id}: {r.message}" for r in report.failed]
    assert len(report.passed) >= 5
    folder = Path(module.__file__ or "").parent.parent
    pyproject = tomllib.loads((folder / "pyproject.toml").read_text())
    assert pyproject["project"]["entry-points"]["viewatlas.plugins"] == {name: module.__name__}
    assert pyproject["project"]["name"] == f"viewatlas-{name}"
    assert (folder / module.__name__ / "py.typed").exists()
    suite = (folder / "tests" / f"test_{module.__name__}.py").read_text()
    assert f"@parametrize_with_checks([{module.__name__}])" in suite
    impl = report.result("check_registration").subject
    assert impl == module.__name__


def test_new_plugins_are_selected_with_set_in_learn(
    generate: Callable[[str, str], ModuleType], tmp_path: Path
) -> None:
    chosen = {}
    for slot in ("sensor", "view_encoder", "heavy_change", "inverse_memory"):
        names = PluginNames(f"run-{slot.replace('_', '-')}")
        module = generate(slot, names.name)
        chosen[slot] = f"{module.__name__}:{names.cls}"
    filt = generate("loop_filters", "run-filter")
    watch = generate("observers", "run-observer")
    out = tmp_path / "run"
    args = ["learn", "--out", str(out), "--quiet", "--laps", "1"]
    args += ["--set", "training.pairs=100", "--set", "training.held_out=10"]
    args += [f"--set={slot}.use={use}" for slot, use in chosen.items()]
    args += [f'--set=loop_filters.use=["{filt.__name__}:RunFilter"]']
    args += [f'--set=observers.use=["{watch.__name__}:RunObserver"]']
    assert main(args) == 0
    run = json.loads((out / "run.json").read_text())
    for slot, use in chosen.items():
        assert run["plugins"][slot][0]["name"] == use
    lines = (out / "run-observer.csv").read_text().splitlines()
    assert lines[0] == "step,x,y,heading,mean_range" and len(lines) > 10


def test_a_new_replay_source_is_selected_with_set_in_replay(
    generate: Callable[[str, str], ModuleType], tmp_path: Path
) -> None:
    module = generate("replay", "run-replay")
    log = module.RunReplay.write_sample(tmp_path)
    out = tmp_path / "replayed"
    use = f"replay.use={module.__name__}:RunReplay"
    assert main(["replay", str(log), "--out", str(out), "--quiet", "--set", use]) == 0
    assert json.loads((out / "report.json").read_text())["scans"] == 20


def test_new_plugin_writes_the_package_and_refuses_what_it_cannot_write(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    folder = tmp_path / "thc"
    assert main(["new-plugin", "heavy_change", "my-thc", "--dir", str(folder)]) == 0
    out = capsys.readouterr().out
    assert f"wrote {folder / 'viewatlas_my_thc' / '__init__.py'}" in out
    assert "viewatlas learn --set heavy_change.use=my-thc" in out
    code = (folder / "viewatlas_my_thc" / "__init__.py").read_text()
    assert "class MyThc:" in code and '"my-thc",' in code and "example" not in code.lower()
    for args, message in [
        (["heavy_change", "my-thc", "--dir", str(folder)], "already exists and is not an empty"),
        (["heavy_chang", "x"], "no slot named 'heavy_chang'; available: 'heavy_change',"),
        (["sensor", "My_Sonar"], "plugin name 'My_Sonar' must be lowercase words"),
        (["view_encoder", "code"], "would name its class Code, which the view_encoder template"),
        (["observers", "plugins"], "a module viewatlas_plugins can be imported already"),
    ]:
        assert main(["new-plugin", *args]) == 2
        err = capsys.readouterr().err
        assert message in err and err.count("\n") == 1, err


def test_check_plugin_takes_an_importable_plugin_module(
    generate: Callable[[str, str], ModuleType], capsys: pytest.CaptureFixture[str]
) -> None:
    module = generate("heavy_change", "cli-thc")
    assert main(["check-plugin", module.__name__]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert "PASS heavy_change:cli-thc check_heavy_change_uses_the_prescription (quality)" in lines
    assert lines[-1] == f"{module.__name__}: 10 passed, 0 failed, 1 skipped"


@pytest.mark.slow
def test_the_generated_test_suite_passes(tmp_path: Path) -> None:
    folder = tmp_path / "filter"
    new_plugin("loop_filters", "suite-filter", folder)
    proc = subprocess.run(
        [sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", "tests"],
        cwd=folder,
        capture_output=True,
        text=True,
        timeout=300,
        check=False,
    )
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert re.search(r"\b7 passed, 3 skipped\b", proc.stdout), proc.stdout


def test_an_expected_failure_that_names_no_check_is_an_error() -> None:
    with pytest.raises(ValueError, match=r"did you mean 'check_sensor_compass'\?") as caught:
        parametrize_with_checks([correct], expected_failures={"check_sensor_compas": "typo"})
    assert "'check_sensor_compas', which is neither a check nor a test id" in str(caught.value)
    with pytest.raises(ValueError, match=r"of plugin 'broken_plugins.correct'"):
        parametrize_with_checks([correct], expected_failures=lambda target: {"ring-check_x": ""})
    parametrize_with_checks([correct], expected_failures={"ring-check_sensor_compass": "ok"})


def test_the_scaffolds_docstring_example_runs() -> None:
    result = doctest.testmod(scaffold)
    assert result.attempted >= 5 and result.failed == 0


# -- the plugin guide ----------------------------------------------------------------------------


def test_the_plugin_guide_shows_every_slots_example_as_it_is() -> None:
    guide = GUIDE.read_text()
    for slot in SLOTS:
        assert f"```python\n{template(slot)}```" in guide, f"docs/plugins.md: {slot} example"


def test_the_plugin_guide_names_every_check_capability_contract_and_context() -> None:
    guide = GUIDE.read_text()
    for spec in SLOT_SPECS:
        for check in slot_checks(spec.name):
            assert f"| `{check.name}` |" in guide, f"docs/plugins.md has no row for {check.name}"
        for capability in spec.capabilities:
            assert f"| `{capability}` |" in guide, f"docs/plugins.md: capability {capability}"
        for ref in (spec.protocol_ref, spec.context_ref):
            name = ref.rsplit(":", 1)[1]
            assert re.search(rf"[`.]{name}\b", guide), f"docs/plugins.md does not name {ref}"


RUN_BLOCKS = """
import re, sys, textwrap, types
text = open(sys.argv[1], encoding="utf-8").read()
blocks = re.findall(r"```python\\n(.*?)```", text, flags=re.S)
for i, block in enumerate(blocks):
    module = types.ModuleType(f"plugins_md_block_{i}")
    sys.modules[module.__name__] = module
    exec(compile(textwrap.dedent(block), f"docs/plugins.md block {i}", "exec"), module.__dict__)
print(len(blocks), "blocks ran")
"""


@pytest.mark.slow
def test_the_python_examples_of_the_plugin_guide_run(tmp_path: Path) -> None:
    env_path = f"{ROOT / 'docs' / 'example_plugin'}"
    proc = subprocess.run(
        [sys.executable, "-c", RUN_BLOCKS, str(GUIDE)],
        cwd=tmp_path,
        env={**os.environ, "PYTHONPATH": env_path},
        capture_output=True,
        text=True,
        timeout=300,
        check=False,
    )
    assert proc.returncode == 0, proc.stdout + proc.stderr
    ran = int(proc.stdout.split()[-3])
    assert ran == len(re.findall(r"```python\n", GUIDE.read_text())) >= 14
