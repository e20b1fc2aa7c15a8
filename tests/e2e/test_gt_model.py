"""The GT-model over a learnt atlas: `viewatlas atlas`, `region`, `route` and `navigate`."""

from __future__ import annotations

import json
import math
import shutil
from pathlib import Path

import numpy as np
import pytest

from viewatlas.cli import main
from viewatlas.core.boundary import Guard
from viewatlas.core.contracts import Code, Command, Reachability
from viewatlas.learning.atlas import Atlas
from viewatlas.learning.geography import GeographyError, GTModel, gt_model
from viewatlas.learning.model import load_model
from viewatlas.runs.navigate import NavigationRun
from viewatlas.truth.geodesic import FreeSpace
from viewatlas.truth.supervisor import rv_poses
from viewatlas.world.world import load_world


@pytest.fixture
def learnt(paper_run: Path) -> Path:
    """The test run's shared model of three laps of the paper world (kept pristine: tests
    copy it)."""
    return paper_run


@pytest.fixture
def model(learnt: Path, tmp_path: Path) -> Path:
    """A copy of the learnt model that a test may change."""
    target = tmp_path / "model.json"
    shutil.copy(learnt / "model.json", target)
    return target


def run(args: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, str, str]:
    status = main(args)
    captured = capsys.readouterr()
    return status, captured.out, captured.err


def test_view_graph_edges_carry_their_commands(learnt: Path) -> None:
    atlas = gt_model(load_model(learnt)).atlas
    edges = list(atlas.view_graph.edges(data=True))
    assert edges
    for _, _, data in edges:
        assert data["weight"] == max(1, len(data["commands"]))
    # The loop driver turns at most 4 degrees and moves under 3 units a command.
    moves = [m for _, _, d in edges for _, m in d["commands"]]
    assert 0.0 < max(moves) < 3.0


def test_atlas_json_lists_neighbourhoods_and_regions(
    model: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    status, out, _ = run(["atlas", str(model), "--json"], capsys)
    assert status == 0
    data = json.loads(out)
    assert set(data) == {"neighbourhoods", "regions"}
    assert data["neighbourhoods"]
    assert set(data["neighbourhoods"][0]) == {"id", "views", "entrances", "exits"}
    covered = sorted(n for r in data["regions"] for n in r["neighbourhoods"])
    assert covered == sorted(n["id"] for n in data["neighbourhoods"])  # districts partition
    assert all(r["name"].startswith("district-") for r in data["regions"])


def test_route_json_agrees_between_solvers(model: Path, capsys: pytest.CaptureFixture[str]) -> None:
    answers = []
    for solver in ("dp", "baseline"):
        status, out, _ = run(
            [
                "route",
                str(model),
                "--from",
                "v5",
                "--to",
                "district-3",
                "--json",
                "--solver",
                solver,
            ],
            capsys,
        )
        assert status == 0
        answers.append(json.loads(out))
    dp, baseline = answers
    assert {"cost", "neighbourhoods", "views", "commands"} <= set(dp)
    assert dp["cost"] == baseline["cost"] > 0
    assert dp["views"][0] == 5
    assert len(dp["commands"]) == len(dp["views"]) - 1
    assert sum(len(edge) for edge in dp["commands"]) == dp["cost"]


def test_route_without_a_path_is_an_answer(model: Path, capsys: pytest.CaptureFixture[str]) -> None:
    # RV 0 is the first view of the drive: no transition leads back to it.
    status, out, _ = run(["route", str(model), "--from", "v5", "--to", "v0", "--json"], capsys)
    assert status == 0
    assert json.loads(out)["cost"] is None
    status, out, _ = run(["route", str(model), "--from", "v5", "--to", "v0"], capsys)
    assert status == 0 and "no route" in out


@pytest.mark.parametrize(
    ("node", "message"),
    [
        ("kitchen", "'kitchen' is not a node of T"),
        ("v99999", "there is no RV 99999"),
        ("n99999", "there is no neighbourhood 99999"),
    ],
)
def test_route_to_an_unknown_node_is_a_user_error(
    model: Path, capsys: pytest.CaptureFixture[str], node: str, message: str
) -> None:
    status, _, err = run(["route", str(model), "--from", "v1", "--to", node], capsys)
    assert status == 2
    assert message in err and "Traceback" not in err


def test_model_of_another_version_is_refused(
    model: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    data = json.loads(model.read_text())
    data["version"] = 99
    model.write_text(json.dumps(data))
    for command in (["atlas", str(model)], ["route", str(model), "--from", "v1", "--to", "v2"]):
        status, _, err = run(command, capsys)
        assert status == 2 and "format version 99" in err


def test_an_empty_atlas_has_no_gt_model() -> None:
    with pytest.raises(GeographyError, match="the atlas is empty"):
        GTModel(Atlas())


def test_region_named_at_a_place_is_saved_and_routable(
    model: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    world = load_world("paper")
    start = world.robot.start
    status, out, _ = run(
        ["region", "name", str(model), "--name", "lobby", "--at", f"{start.x},{start.y}"], capsys
    )
    assert status == 0 and "region lobby" in out
    loaded = load_model(model)
    gt = gt_model(loaded)
    region = gt.geography.region("lobby")
    assert region is not None and region.named
    # Every RV read within 0.06 L of the start belongs to a neighbourhood of the region.
    poses = rv_poses(loaded, gt.atlas, world)
    near = np.hypot(poses[:, 0] - start.x, poses[:, 1] - start.y) <= 0.06 * world.size
    assert set(gt.atlas.views.owner[near].tolist()) == set(region.neighbourhoods)
    status, out, _ = run(["route", str(model), "--from", "v20", "--to", "lobby", "--json"], capsys)
    assert status == 0 and json.loads(out)["views"][-1] in gt.resolve("lobby")


def test_region_names_from_a_toml_file(
    model: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    names = tmp_path / "names.toml"
    names.write_text("[regions]\nhall = [1, 2]\ncorner = [3]\n")
    status, _, _ = run(["region", "name", str(model), "--file", str(names)], capsys)
    assert status == 0
    gt = gt_model(load_model(model))
    hall = gt.geography.region("hall")
    assert hall is not None and hall.neighbourhoods == (1, 2)
    assert gt.resolve("corner") == frozenset(gt.atlas.neighbourhood(3).views)


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--name", "v3", "--neighbourhoods", "1"], "is reserved"),
        (["--name", "far", "--at=-50,-50,1"], "no RV was read within"),
        (["--name", "x", "--at", "1,b"], "must be X,Y or X,Y,R"),
        (["--name", "x", "--neighbourhoods", "999"], "has no neighbourhood 999"),
    ],
)
def test_bad_region_requests_exit_2(
    model: Path, capsys: pytest.CaptureFixture[str], args: list[str], message: str
) -> None:
    before = model.read_bytes()
    status, _, err = run(["region", "name", str(model), *args], capsys)
    assert status == 2 and message in err
    assert model.read_bytes() == before  # nothing written


def test_region_auto_regroups_districts(model: Path, capsys: pytest.CaptureFixture[str]) -> None:
    status, out, _ = run(["region", "auto", str(model), "--resolution", "0.2"], capsys)
    assert status == 0 and "districts" in out
    coarse = gt_model(load_model(model)).geography.districts
    status, _, _ = run(["region", "auto", str(model), "--resolution", "3"], capsys)
    fine = gt_model(load_model(model)).geography.districts
    assert len(fine) > len(coarse)


def test_gt_model_follows_a_growing_atlas(learnt: Path) -> None:
    gt = gt_model(load_model(learnt))
    atlas = gt.atlas
    last = len(atlas.views) - 1
    before = gt.route_views([5], [last])
    assert before is not None and before.cost > 1
    atlas.record_transition(5, last, ())  # a shortcut, as a new transition would add
    for solver in ("dp", "baseline"):
        after = gt.route_views([5], [last], solver)
        assert after is not None and after.cost == 1 and after.views == (5, last)


def test_rv_poses_replay_the_drive(learnt: Path) -> None:
    model = load_model(learnt)
    atlas = gt_model(model).atlas
    poses = rv_poses(model, atlas)
    start = load_world("paper").robot.start
    assert poses.shape == (len(atlas.views), 3)
    assert poses[0] == pytest.approx([start.x, start.y, start.heading])


def test_geodesic_goes_around_obstacles() -> None:
    world = load_world("paper")
    free = FreeSpace(world)
    start = world.robot.start
    near = np.array([[start.x + 5.0, start.y]])
    assert free.shortest((start.x, start.y), near) == pytest.approx(5.0)
    # Through the middle of the world the straight line crosses obstacles.
    far = np.array([[50.0, 90.0]])
    straight = math.hypot(50.0 - start.x, 90.0 - start.y)
    assert free.shortest((start.x, start.y), far) > straight


def test_navigate_reaches_goals_and_reports(
    learnt: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "nav"
    status, _, _ = run(
        ["navigate", str(learnt), "--trials", "12", "--seed", "3", "--out", str(out), "--quiet"],
        capsys,
    )
    assert status == 0
    report = json.loads((out / "report.json").read_text())
    for key in ("trials", "successes", "success_rate", "spl", "mean_steps"):
        assert key in report
    assert report["trials"] == 12
    assert report["success_rate"] >= 0.6  # 0.9 and more on 10-lap models (docs/navigation.md)
    assert 0.0 < report["spl"] <= report["success_rate"]
    assert (out / "routes.png").stat().st_size > 10_000
    assert list(report["stage_seconds"]) == ["navigation", "images"]
    causes = report["causes"]
    assert set(causes) == {"reached", "no-route", "arrived-elsewhere", "lost", "drifted"}
    assert sum(causes.values()) == 12 and causes["reached"] == report["successes"]
    assert [t["cause"] == "reached" for t in report["trials_detail"]] == [
        t["success"] for t in report["trials_detail"]
    ]
    assert "visibility graph" in report["spl_reference"]
    assert report["steps"] == sum(t["steps"] for t in report["trials_detail"])
    assert report["steps_per_second"] == report["steps"] / report["seconds"]
    assert json.loads((out / "run.json").read_text())["seed"] == 3


def test_the_navigator_asks_tr_once_per_rv_a_command(
    learnt: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Choosing a command asks TR from CV only about the RVs the choice needs, each once,
    however far the route advances past RVs already reached."""
    run = NavigationRun(learnt, tmp_path / "nav", trials=4, seed=3, progress=False)
    guard = run.learner.memory
    assert isinstance(guard, Guard)
    memory = guard.component
    per_command: list[list[tuple[int, int]]] = []
    inside = False
    reachable, next_command = memory.reachable, run.navigator.next_command

    def recording_reachable(a: Code, b: Code) -> Reachability:
        if inside:
            per_command[-1].append((id(a), id(b)))
        return reachable(a, b)  # type: ignore[no-any-return]

    def recording_next_command() -> Command | None:
        nonlocal inside
        per_command.append([])
        inside = True
        try:
            return next_command()
        finally:
            inside = False

    monkeypatch.setattr(memory, "reachable", recording_reachable)
    monkeypatch.setattr(run.navigator, "next_command", recording_next_command)
    trials = run.run_trials()
    assert sum(t.steps for t in trials) == len(per_command)
    assert any(per_command)
    assert all(len(set(calls)) == len(calls) for calls in per_command)


def test_a_route_through_a_turn_on_the_spot_is_followed_not_taken_for_a_stall(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # An atlas learnt both ways round holds the turn round at the route's first point: routes
    # to an RV behind go through it, replaying its recorded turns on the spot. Counted as a
    # stall, they made the navigator search the whole atlas and lose track (0.35 here).
    model = tmp_path / "both"
    argv = ["learn", "--out", str(model), "--quiet", "--laps", "4", "--set", "observers.use=[]"]
    argv += ["--set", "training.pairs=1500", "--set", "training.held_out=100"]
    argv += ["--set", "driver.direction=both", "--set", "evaluation.localisation_lap=false"]
    assert run(argv, capsys)[0] == 0
    out = tmp_path / "nav"
    argv = ["navigate", str(model), "--trials", "20", "--seed", "3", "--out", str(out), "--quiet"]
    assert run(argv, capsys)[0] == 0
    report = json.loads((out / "report.json").read_text())
    assert report["success_rate"] >= 0.75, report["causes"]  # 0.9 measured


def test_navigate_rejects_bad_trials(learnt: Path, capsys: pytest.CaptureFixture[str]) -> None:
    status, _, err = run(["navigate", str(learnt), "--trials", "0", "--quiet"], capsys)
    assert status == 2 and "--trials must be a positive number" in err


def test_learn_saves_t_and_resume_keeps_named_regions(
    learnt: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    saved = load_model(learnt).extra["geography"]
    assert saved["districts"] and saved["named"] == []
    run_dir = tmp_path / "run"
    shutil.copytree(learnt, run_dir)
    status, _, _ = run(
        ["region", "name", str(run_dir), "--name", "hall", "--neighbourhoods", "1,2"], capsys
    )
    assert status == 0
    status, _, _ = run(["learn", "--resume", str(run_dir), "--laps", "4", "--quiet"], capsys)
    assert status == 0
    hall = gt_model(load_model(run_dir)).geography.region("hall")
    assert hall is not None and hall.neighbourhoods == (1, 2)


def test_route_by_transitions_counts_edges(model: Path, capsys: pytest.CaptureFixture[str]) -> None:
    status, out, _ = run(
        ["route", str(model), "--from", "v5", "--to", "n3", "--json", "--weight", "transitions"],
        capsys,
    )
    assert status == 0
    answer = json.loads(out)
    assert answer["cost"] == len(answer["views"]) - 1


@pytest.mark.parametrize("empty", ["no-views", "zero-bytes"])
def test_an_empty_model_is_a_user_error(
    model: Path, capsys: pytest.CaptureFixture[str], empty: str
) -> None:
    if empty == "zero-bytes":
        model.write_text("")
    else:
        data = json.loads(model.read_text())
        data["learner"]["atlas"].update(
            views=[], neighbourhoods=[], links=[], view_graph=[], view_nodes=[]
        )
        model.write_text(json.dumps(data))
    for command in (["atlas", str(model)], ["route", str(model), "--from", "v0", "--to", "v1"]):
        status, _, err = run(command, capsys)
        assert status == 2 and err.count("\n") == 1 and "Traceback" not in err
        assert ("empty" in err) if empty == "no-views" else ("corrupt or truncated" in err)


def test_a_model_from_before_the_newer_tables_still_works(
    model: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    data = json.loads(model.read_text())
    for table in ("navigation", "recorded", "replay"):
        del data["config"][table]
    del data["extra"]["geography"]
    model.write_text(json.dumps(data))
    out = tmp_path / "nav"
    status, _, err = run(
        ["navigate", str(model), "--trials", "2", "--out", str(out), "--quiet"], capsys
    )
    assert status == 0, err
    assert (out / "config.toml").exists()
    run_dir = tmp_path / "resume"
    run_dir.mkdir()
    shutil.copy(model, run_dir / "model.json")
    status, _, err = run(["learn", "--resume", str(run_dir), "--laps", "4", "--quiet"], capsys)
    assert status == 0, err


def test_t_is_rooted_with_the_rvs_as_its_leaves(learnt: Path) -> None:
    gt = gt_model(load_model(learnt))
    gt.name_region("hall", [1, 2])
    tree = gt.geography.tree(gt.atlas)
    assert [n for n, d in tree.in_degree() if d == 0] == ["world"]  # the unique source
    leaves = {n for n, d in tree.out_degree() if d == 0}
    assert leaves == {f"v{v}" for v in range(len(gt.atlas.views))}  # V_G
    assert set(tree.successors("hall")) == {"n1", "n2"}
    # Districts partition the neighbourhoods: each n<id> has one district parent.
    for n in gt.atlas:
        parents = [p for p in tree.predecessors(f"n{n.id}") if p.startswith("district-")]
        assert len(parents) == 1
