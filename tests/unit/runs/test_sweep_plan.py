"""A sweep spec's cells: the product of its axes (or its listed cells) as command lines of the
job, each with a fingerprint of what decides its result. No cluster runs here."""

from __future__ import annotations

from pathlib import Path

import pytest

from viewatlas.core.config import parse_override
from viewatlas.core.errors import UserError
from viewatlas.runs.sweep import FileDigests, flatten, load_spec, plan, summarise


def spec_at(folder: Path, text: str) -> Path:
    path = folder / "spec.toml"
    path.write_text(text, encoding="utf-8")
    return path


def cells_of(folder: Path, text: str) -> list:  # type: ignore[type-arg]
    path = spec_at(folder, text)
    return plan(load_spec(path), path)


def test_the_cells_are_the_product_of_the_axes_as_command_lines(tmp_path: Path) -> None:
    cells = cells_of(
        tmp_path,
        """
job = "learn"
args = { laps = 2, config = "my.toml" }
worlds = ["paper", { random = { seeds = [4, 5] } }]
drivers = ["loop"]
seeds = [7]
[[grid]]
name = "a"
set = { "heavy_change.threshold" = 2.5, "observers.use" = [], "replay.use" = "carmen" }
""",
    )
    assert [c.name for c in cells] == ["paper-loop-7-a", "random-4-loop-7-a", "random-5-loop-7-a"]
    first = cells[0]
    assert first.axes == {"world": "paper", "driver": "loop", "seed": 7, "grid": "a"}
    config = str(tmp_path / "my.toml")
    assert first.argv == (
        "learn", "--world", "paper", "--driver", "loop", "--seed", "7", "--laps", "2",
        "--config", config, "--set", "heavy_change.threshold=2.5", "--set", "observers.use=[]",
        "--set", 'replay.use="carmen"',
    )  # fmt: skip
    # each --set value reads back as the spec's value
    sets = [first.argv[i + 1] for i, a in enumerate(first.argv) if a == "--set"]
    assert [parse_override(s)[1] for s in sets] == [2.5, [], "carmen"]
    generated = cells[1]
    assert generated.argv[1:3] == ("--world", "{inputs}/random-4.toml")
    assert list(generated.inputs) == ["random-4.toml"]
    assert 'name = "random-4"' in generated.inputs["random-4.toml"]
    assert generated.reads == (tmp_path / "my.toml",)


def test_a_replay_cell_names_its_log_and_reference_and_sets_the_seed(tmp_path: Path) -> None:
    (tmp_path / "a.clf").write_text("x")
    (tmp_path / "a.ref").write_text("x")
    (tmp_path / "b.log.gz").write_bytes(b"x")
    cells = cells_of(
        tmp_path,
        """
job = "replay"
args = { skip_bad = true }
logs = [{ path = "a.clf", reference = "a.ref" }, "b.log.gz"]
seeds = [1]
""",
    )
    assert [c.name for c in cells] == ["a-1-default", "b-1-default"]
    log, ref = str(tmp_path / "a.clf"), str(tmp_path / "a.ref")
    assert cells[0].argv == ("replay", log, "--reference", ref, "--set", "seed=1", "--skip-bad")
    assert cells[0].reads == (tmp_path / "a.clf", tmp_path / "a.ref")


def test_listed_cells_replace_the_product(tmp_path: Path) -> None:
    cells = cells_of(
        tmp_path,
        """
job = "learn"
[[grid]]
name = "strict"
set = { "learner.closure_max_score" = 0.8 }
[[cells]]
world = "office"
seed = 3
grid = "strict"
[[cells]]
world = "maze"
args = { steps = 50 }
set = { seed = 9 }
""",
    )
    assert [c.name for c in cells] == ["office-3-strict", "maze-custom"]
    assert cells[0].argv[-2:] == ("--set", "learner.closure_max_score=0.8")
    assert cells[1].argv == ("learn", "--world", "maze", "--steps", "50", "--set", "seed=9")


def test_a_listed_cell_must_name_a_grid_entry(tmp_path: Path) -> None:
    with pytest.raises(UserError, match=r"cells\[0\].grid 'strikt' names no \[\[grid\]\] entry"):
        cells_of(tmp_path, 'job = "learn"\n[[grid]]\nname = "strict"\n[[cells]]\ngrid = "strikt"')


def test_the_fingerprint_follows_the_content_of_what_a_cell_reads(tmp_path: Path) -> None:
    config = tmp_path / "my.toml"
    config.write_text("seed = 1\n")
    text = 'job = "learn"\nargs = { config = "my.toml" }\nworlds = ["paper"]'
    (cell,) = cells_of(tmp_path, text)
    before = cell.fingerprint(FileDigests())
    assert cell.fingerprint(FileDigests()) == before
    config.write_text("seed = 2\n")
    assert cell.fingerprint(FileDigests()) != before
    (other,) = cells_of(tmp_path, text.replace("paper", "office"))
    assert other.fingerprint(FileDigests()) != cell.fingerprint(FileDigests())


def test_the_summary_is_over_seeds_per_configuration_and_over_every_world() -> None:
    rows = [
        {"status": "done", "world": w, "seed": s, "grid": "g", "views": v, "plugins.x": "a"}
        for w, s, v in (("p", 1, 10), ("p", 2, 14), ("o", 1, 20), ("o", 2, None))
    ] + [{"status": "failed", "world": "o", "seed": 3, "grid": "g", "views": 99}]
    summary = summarise(rows, ["world", "grid"])
    by = {(r["world"], r["metric"]): r for r in summary}
    assert set(by) == {("p", "views"), ("o", "views"), ("*", "views")}
    assert (by["p", "views"]["n"], by["p", "views"]["mean"]) == (2, 12.0)
    assert by["p", "views"]["std"] == pytest.approx(2.8284271, rel=1e-6)
    assert (by["o", "views"]["n"], by["o", "views"]["std"]) == (1, 0.0)
    assert (by["*", "views"]["n"], by["*", "views"]["min"], by["*", "views"]["max"]) == (3, 10, 20)


def test_a_report_is_flattened_into_columns() -> None:
    flat = flatten({"a": 1, "t": {"x": 2, "y": {"z": None}}, "l": [1, 2]})
    assert flat == {"a": 1, "t.x": 2, "t.y.z": None, "l": "[1, 2]"}
