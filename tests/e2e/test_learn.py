"""The main job end to end: outputs, the model file, resuming, and bad model files."""

from __future__ import annotations

import csv
import itertools
import json
import re
import subprocess
import sys
from pathlib import Path

import cv2
import pytest

from viewatlas.cli import main
from viewatlas.learning.model import load_model

FAST = ["--set", "training.pairs=400", "--set", "training.held_out=100", "--quiet"]

REPORT_KEYS = {
    "steps",
    "laps",
    "views",
    "neighbourhoods_introduced",
    "neighbourhoods_merged",
    "neighbourhoods_active",
    "loop_closures",
    "loop_closure_precision",
    "merges",
    "merge_precision",
    "localization_accuracy",
    "localization_unknown",
    "stabilized_at_lap",
    "neighbourhood_spread_p90",
    "memory_rmse_turn_deg",
    "memory_rmse_move",
    "supervisor_calls",
    "steps_per_second",
    "plugins",
}


@pytest.fixture
def three_laps(paper_run: Path) -> Path:
    """The test run's shared three laps of the paper world (``tests/conftest.py``)."""
    return paper_run


def test_learn_writes_every_output(three_laps: Path) -> None:
    for name in ("supervisor.png", "atlas.png", "stats.png", "range.png"):
        image = cv2.imread(str(three_laps / name))
        assert image is not None and image.std() > 5, name
    rows = list(csv.reader((three_laps / "stats.csv").open()))
    assert rows[0] == ["lap", "commands", "views", "introduced", "merged", "active"]
    assert [r[0] for r in rows[1:]] == ["1", "2", "3"]
    report = json.loads((three_laps / "report.json").read_text())
    assert set(report) >= REPORT_KEYS
    assert report["laps"] == 3 and report["plugins"]["view_encoder"] == "singular-points"
    assert report["neighbourhoods_active"] == int(rows[-1][5])
    assert report["views"] == int(rows[-1][2])
    # one sequence of stages, each timed
    stages = report["stage_seconds"]
    assert list(stages) == ["training", "learning", "writing", "evaluation", "images"]
    assert all(seconds >= 0.0 for seconds in stages.values()) and stages["learning"] > 0.0


def test_learning_the_paper_loop_recognises_the_route(three_laps: Path) -> None:
    report = json.loads((three_laps / "report.json").read_text())
    # the route is closed on the second lap and followed afterwards
    assert report["loop_closures"] >= 1 and report["loop_closure_precision"] == 1.0
    assert report["merge_precision"] in (None, 1.0)
    assert report["localization_accuracy"] >= 0.9
    rows = list(csv.DictReader((three_laps / "stats.csv").open()))
    added = [int(rows[0]["views"])] + [
        int(b["views"]) - int(a["views"]) for a, b in itertools.pairwise(rows)
    ]
    assert added[-1] <= 0.3 * added[0]  # VIEWS saturates on the repeated route
    assert int(rows[-1]["active"]) >= 5


def test_model_file_reads_back_equal(three_laps: Path) -> None:
    from viewatlas.learning.atlas import Atlas

    model = load_model(three_laps)
    atlas = Atlas.from_dict(model.learner["atlas"])
    atlas.check()
    assert atlas.to_dict() == model.learner["atlas"]
    assert model.config["seed"] == 1 and model.plugins["inverse_memory"][0]["name"] == "kohonen"


def test_resuming_gives_the_uninterrupted_result(tmp_path: Path) -> None:
    noisy = ["--set", "sensor.noise_rel=0.01"]
    whole = tmp_path / "whole"
    assert main(["learn", "--laps", "2", "--out", str(whole), *FAST, *noisy]) == 0
    part = tmp_path / "part"
    assert main(["learn", "--laps", "1", "--out", str(part), *FAST, *noisy]) == 0
    assert main(["learn", "--resume", str(part), "--laps", "2", *FAST]) == 0
    a, b = load_model(whole), load_model(part)
    assert json.dumps(a.learner, sort_keys=True) == json.dumps(b.learner, sort_keys=True)
    assert a.run["statistics"] == b.run["statistics"]
    assert (whole / "stats.csv").read_text() == (part / "stats.csv").read_text()


@pytest.mark.parametrize(
    ("content", "message"),
    [
        ('{"format": "viewatlas-model", "version": 1, "learner": {', "corrupt or truncated"),
        ('{"format": "viewatlas-model", "version": 99}', "has format version 99"),
        ("[1, 2, 3]", "is not a viewatlas model file"),
    ],
)
def test_a_bad_model_is_one_sentence_and_is_left_untouched(
    tmp_path: Path, content: str, message: str
) -> None:
    (tmp_path / "model.json").write_text(content)
    result = subprocess.run(
        [sys.executable, "-m", "viewatlas.cli", "learn", "--resume", str(tmp_path), "--quiet"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert result.returncode == 2
    assert "Traceback" not in result.stderr and message in result.stderr
    assert len(result.stderr.strip().splitlines()) == 1
    assert (tmp_path / "model.json").read_text() == content


def test_an_atlas_learnt_in_reverse_is_measured_on_a_reverse_lap(tmp_path: Path) -> None:
    out = tmp_path / "reverse"
    argv = ["learn", "--out", str(out), "--quiet", "--laps", "3", "--set", "observers.use=[]"]
    argv += ["--set", "training.pairs=1500", "--set", "training.held_out=100"]
    assert main([*argv, "--set", "driver.direction=reverse"]) == 0
    report = json.loads((out / "report.json").read_text())
    # a forward frozen lap would be localised almost nowhere in a reverse atlas
    assert report["localization_accuracy"] > 0.6  # 0.86 here; 0.007 on a forward lap
    config = (out / "config.toml").read_text()
    assert 'direction = "reverse"' in config


def test_tr_wide_finds_again_the_rvs_of_an_earlier_turn_in_place(tmp_path: Path) -> None:
    # driver.direction = both turns round in place at the first point every lap; TR among
    # CRV's neighbours alone never finds the RVs of the turn two laps before.
    added = {}
    for wide in (False, True):
        out = tmp_path / f"wide-{wide}"
        argv = ["learn", "--out", str(out), "--quiet", "--laps", "4", "--set", "observers.use=[]"]
        argv += ["--set", "training.pairs=1500", "--set", "training.held_out=100"]
        argv += ["--set", "driver.direction=both", "--set", f"learner.tr_wide={str(wide).lower()}"]
        argv += ["--set", "evaluation.localisation_lap=false", "--set", "learner.unjudged=join"]
        assert main(argv) == 0
        views = [int(r["views"]) for r in csv.DictReader((out / "stats.csv").open())]
        added[wide] = views[3] - views[2]  # the RVs the fourth lap added
    assert added[True] < 0.5 * added[False], added


def test_predict_follows_the_rvs_of_an_earlier_turn_in_place_and_stays_localised(
    tmp_path: Path,
) -> None:
    # During the turn round of a both-ways drive the robot faces views with one singular point
    # or none, which TR cannot judge: "join" adds each of them again lap after lap, "predict"
    # follows the RVs of the earlier turn by the commands the view graph recorded.
    added, located = {}, {}
    for unjudged in ("join", "predict"):
        out = tmp_path / unjudged
        argv = ["learn", "--out", str(out), "--quiet", "--laps", "4", "--set", "observers.use=[]"]
        argv += ["--set", "training.pairs=1500", "--set", "training.held_out=100"]
        argv += ["--set", "driver.direction=both", "--set", f"learner.unjudged={unjudged}"]
        assert main(argv) == 0
        views = [int(r["views"]) for r in csv.DictReader((out / "stats.csv").open())]
        added[unjudged] = views[3] - views[2]  # the RVs the fourth lap added
        located[unjudged] = json.loads((out / "report.json").read_text())["localization_accuracy"]
    assert added["predict"] <= 2 < 10 <= added["join"], added
    assert located["predict"] > located["join"] + 0.1, located


def test_the_summary_line_rounds_its_figures(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    argv = ["learn", "--out", str(tmp_path), "--laps", "2", "--set", "observers.use=[]"]
    argv += ["--set", "training.pairs=400", "--set", "training.held_out=100"]
    assert main(argv) == 0
    summary = capsys.readouterr().out.splitlines()[0]
    assert summary.startswith("learnt ") and "precision" in summary
    numbers = re.findall(r"\d+\.\d+", summary)
    assert numbers and all(len(n.split(".")[1]) <= 3 for n in numbers), summary


def test_a_run_stopped_mid_lap_is_localised_on_from_where_it_stopped(tmp_path: Path) -> None:
    # 30 commands leave the robot past the route's first point: the frozen lap must drive on,
    # not turn back to that point (which the robot cannot reach without backing up)
    argv = ["learn", "--out", str(tmp_path), "--steps", "30", "--set", "observers.use=[]"]
    argv += ["--set", "training.pairs=400", "--set", "training.held_out=100", "--quiet"]
    assert main(argv) == 0
    report = json.loads((tmp_path / "report.json").read_text())
    assert report["steps"] == 30 and report["localization_steps"] > 100  # a whole lap more
