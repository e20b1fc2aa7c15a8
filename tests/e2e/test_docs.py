"""The documentation stays true: its commands, config snippets and key tables are checked."""

from __future__ import annotations

import importlib
import re
import tomllib
from pathlib import Path

import pytest

from paths import ROOT
from viewatlas.cli import build_parser
from viewatlas.core.config import default_text, load_config
from viewatlas.core.slots import SLOT_SPECS, SLOTS
from viewatlas.host import PluginHost
from viewatlas.runs.runinfo import resolved_config
from viewatlas.runs.sweep import load_spec, plan

DOCS = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]


def blocks(path: Path, language: str) -> list[str]:
    """The fenced code blocks of ``language`` in a Markdown file."""
    return re.findall(rf"```{language}\n(.*?)```", path.read_text(), flags=re.S)


def test_quick_start_is_exactly_the_two_commands() -> None:
    readme = (ROOT / "README.md").read_text()
    quick = readme.split("## Quick start", 1)[1]
    assert blocks_of(quick, "sh")[0].split() == ["make", "demo", "make", "test"]


def blocks_of(text: str, language: str) -> list[str]:
    return re.findall(rf"```{language}\n(.*?)```", text, flags=re.S)


def subcommands() -> set[str]:
    parser = build_parser()
    action = next(a for a in parser._actions if a.dest == "command")
    return set(action.choices)  # type: ignore[arg-type]


@pytest.mark.parametrize("doc", DOCS, ids=lambda p: p.name)
def test_every_documented_command_exists(doc: Path) -> None:
    known = subcommands()
    for command in re.findall(r"`viewatlas ([a-z][a-z-]+)", doc.read_text()):
        assert command in known, f"{doc.name} documents `viewatlas {command}`, which does not exist"


@pytest.mark.parametrize("doc", DOCS, ids=lambda p: p.name)
def test_every_documented_set_override_is_accepted(doc: Path) -> None:
    host = PluginHost()
    for key, value in re.findall(r"--set ([a-z_.]+)=(\S+?)[`\s]", doc.read_text()):
        slot = key.split(".")[0]
        if slot in SLOTS and key.endswith("use") and value not in host.registry(slot):
            continue  # naming a plugin that a reader may not have installed
        config = load_config(None, [f"{key}={value}"])
        resolved_config(config, host)


@pytest.mark.parametrize("doc", DOCS, ids=lambda p: p.name)
def test_every_documented_config_snippet_loads(doc: Path, tmp_path: Path) -> None:
    host = PluginHost()
    for i, text in enumerate(blocks(doc, "toml")):
        data = tomllib.loads(text)
        if "project" in data or ("robot" in data and "size" in data):
            continue  # a pyproject or world snippet, checked elsewhere
        path = tmp_path / f"snippet{i}.toml"
        path.write_text(text)
        if "job" in data:  # a sweep spec: it reads, and makes its cells unless it names files
            spec = load_spec(path)
            if not (
                spec.logs
                or spec.models
                or any(w.endswith(".toml") for w in spec.worlds if isinstance(w, str))
            ):
                assert plan(spec, path)
            continue
        resolved_config(load_config(path), host)


@pytest.mark.parametrize("spec", sorted((ROOT / "docs" / "sweeps").glob("*.toml")), ids=str)
def test_every_shipped_sweep_spec_makes_its_cells(spec: Path, tmp_path: Path) -> None:
    cells = plan(load_spec(spec), spec)
    assert len(cells) == len({c.name for c in cells}) > 1


def _as_list(use: object) -> list[str]:
    if isinstance(use, str):
        return [use] if use else []
    return [str(u) for u in use] if isinstance(use, list) else []


def test_config_reference_lists_every_default_key_and_no_other() -> None:
    def flatten(table: dict[str, object], prefix: str = "") -> set[str]:
        keys: set[str] = set()
        for key, value in table.items():
            if isinstance(value, dict):
                keys |= flatten(value, f"{prefix}{key}.")
            else:
                keys.add(f"{prefix}{key}")
        return keys

    defaults = flatten(tomllib.loads(default_text()))
    text = (ROOT / "docs" / "config.md").read_text()
    table = text.split("## Keys", 1)[1].split("##", 1)[0]
    documented = set(re.findall(r"^\| `([a-z_.]+)` \|", table, flags=re.M))
    assert documented == defaults


def test_config_reference_lists_every_option_of_the_default_plugins() -> None:
    host = PluginHost()
    text = (ROOT / "docs" / "config.md").read_text()
    checked = 0
    for slot in SLOTS:
        for impl in host.registry(slot):
            if impl.provenance.distribution != "viewatlas":
                continue  # a plugin installed beside the default distribution
            heading = f"### `{impl.name}`"
            assert heading in text, f"docs/config.md has no section {heading} ({slot})"
            section = text.split(heading, 1)[1].split("###", 1)[0]
            rows = re.findall(r"^\| `([a-z_]+)` \| `([^`]*)` \|", section, flags=re.M)
            documented = {option: tomllib.loads(f"v = {cell}")["v"] for option, cell in rows}
            defaults = {
                option: list(value) if isinstance(value, tuple) else value
                for option, value in impl.default_options().items()
            }
            assert documented == defaults, f"{slot} {impl.name!r}"
            checked += 1
    assert checked >= len(SLOTS)


# A path a doc cites: under one of the repository's top folders, outside fenced blocks (where
# paths are the user's own files, as in an error message about `worlds/x.toml`).
CITED_PATH = re.compile(
    r"(?<![\w./-])((?:docs|framework|plugins|tests|bench|scripts|worlds|\.ci)/[\w./*-]*[\w*/])"
)
# A module a doc names, such as `viewatlas.world.protocols.Sensor`.
CITED_MODULE = re.compile(r"(?<![\w.])(viewatlas(?:_plugins)?(?:\.\w+)+)")
ENTRY_POINT_GROUP = "viewatlas.plugins"  # a name in package metadata, not a module


def _resolves(name: str) -> bool:
    """Whether a dotted name is an importable module or an attribute of one."""
    parts = name.split(".")
    for i in range(len(parts), 0, -1):
        try:
            obj = importlib.import_module(".".join(parts[:i]))
        except ImportError:
            continue
        try:
            for attribute in parts[i:]:
                obj = getattr(obj, attribute)
        except AttributeError:
            return False
        return True
    return False


@pytest.mark.parametrize("doc", DOCS, ids=lambda p: p.name)
def test_every_cited_file_and_module_exists(doc: Path) -> None:
    text = doc.read_text()
    prose = re.sub(r"```.*?```", "", text, flags=re.S)
    missing = [p for p in CITED_PATH.findall(prose) if not list(ROOT.glob(p.rstrip("/")))]
    unknown = [m for m in CITED_MODULE.findall(text) if m != ENTRY_POINT_GROUP and not _resolves(m)]
    assert not missing, f"{doc.name} cites files that are not in the repository: {missing}"
    assert not unknown, f"{doc.name} names modules or objects that do not exist: {unknown}"


def test_the_architecture_page_lists_every_layer_of_the_import_contract() -> None:
    contracts = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["importlinter"]
    (layers,) = [c["layers"] for c in contracts["contracts"] if c["type"] == "layers"]
    page = (ROOT / "docs" / "architecture.md").read_text()
    for line in layers:
        for module in line.split("|"):
            name = module.strip().removeprefix("viewatlas.")
            folder = (
                f"`{name}.py`"
                if (ROOT / "framework/viewatlas" / f"{name}.py").exists()
                else f"`{name}/`"
            )
            assert folder in page, f"docs/architecture.md does not show the layer {folder}"


def test_the_plugin_guide_lists_every_slot_as_declared() -> None:
    rows = re.findall(
        r"^\| `(\w+)` \| `(viewatlas_register_\w+)` \| `([\w.]+)` \| (one name|an ordered list)",
        (ROOT / "docs" / "plugins.md").read_text(),
        flags=re.M,
    )
    declared = [
        (
            s.name,
            s.hook,
            s.protocol_ref.replace(":", "."),
            "an ordered list" if s.many else "one name",
        )
        for s in SLOT_SPECS
    ]
    assert rows == declared
