"""Every figure a run writes, on a small model and on a large one (300+ neighbourhoods): written,
decodable, not blank, with a legend, and readable (labels that do not collide, colours that
mean something and are no obstacle's)."""

from __future__ import annotations

import itertools
import math
from pathlib import Path

import cv2
import networkx as nx
import numpy as np
import pytest
from matplotlib.figure import Figure
from matplotlib.text import Annotation

from viewatlas.core.contracts import ANGLE_OUTWARD, ANGLE_TOWARD, STEP_DOWN, STEP_UP, Code, View
from viewatlas.drawing import (
    TRIAL_COLOURS,
    atlas_figure,
    grouped_layout,
    neighbourhood_colours,
    range_figure,
    readable_subset,
    robot_marker,
    routes_figure,
    save_figure,
    statistics_figure,
    supervisor_figure,
)
from viewatlas.learning.events import LearnerStepDone, NeighbourhoodCreated, ViewAdded
from viewatlas.learning.geography import group_neighbourhoods
from viewatlas.learning.statistics import LapStatistics
from viewatlas.testing.atlases import synthetic_atlas
from viewatlas.world.colours import obstacle_colours
from viewatlas.world.pose import Pose
from viewatlas.world.world import World


class Model:
    """A model to draw: its neighbourhood graph, sizes, districts and true poses."""

    def __init__(self, views: int, seed: int) -> None:
        synthetic = synthetic_atlas(views, seed=seed)
        owner = synthetic.neighbourhood
        self.graph = nx.DiGraph()
        self.graph.add_nodes_from(sorted(set(owner.values())))
        for u, v in synthetic.graph.edges:
            if owner[u] != owner[v]:
                self.graph.add_edge(owner[u], owner[v])
        self.sizes = {n: 0 for n in self.graph}
        for n in owner.values():
            self.sizes[n] += 1
        self.districts = group_neighbourhoods(self.graph, 0)
        # Where the neighbourhoods "really" are: their layout, squeezed into the paper world.
        layout, _ = grouped_layout(self.graph.to_undirected(), self.districts)
        xy = np.array([layout[n] for n in sorted(self.graph)])
        xy = 8.0 + 84.0 * (xy - xy.min(axis=0)) / np.ptp(xy, axis=0).max()
        self.positions = dict(zip(sorted(self.graph), xy, strict=True))
        rng = np.random.default_rng(seed)
        rvs = sorted(owner)
        self.groups = np.array([owner[v] for v in rvs])
        centres = np.array([self.positions[n] for n in self.groups])
        headings = rng.uniform(-math.pi, math.pi, len(rvs))
        self.rv_poses = np.column_stack([centres + rng.normal(0, 0.8, (len(rvs), 2)), headings])
        first = {n: rvs.index(next(v for v in rvs if owner[v] == n)) for n in self.graph}
        self.links = np.array(
            [
                [*self.rv_poses[first[u], :2], *self.rv_poses[first[v], :2]]
                for u, v in self.graph.edges
            ]
        ).reshape(-1, 4)

    def atlas(self, *, truth: bool) -> Figure:
        return atlas_figure(
            self.graph,
            self.sizes,
            districts=self.districts,
            positions=self.positions if truth else None,
            title="test",
        )


@pytest.fixture(scope="module", params=[60, 2400], ids=["small", "large"])
def model(request: pytest.FixtureRequest) -> Model:
    return Model(request.param, seed=3)


def written(fig: Figure, path: Path) -> np.ndarray:
    """``fig`` saved as ``path``, read back with OpenCV: a real image, not blank."""
    image = cv2.imread(str(save_figure(fig, path)), cv2.IMREAD_COLOR)
    assert image is not None, f"{path} is not a readable PNG"
    assert min(image.shape[:2]) >= 300
    ink = (image.min(axis=2) < 200).mean()
    assert 0.01 < ink < 0.7, f"{path.name}: {ink:.1%} of the pixels are ink"
    return image


def legend_labels(fig: Figure) -> list[str]:
    legends = [*fig.legends, *(a.get_legend() for a in fig.axes if a.get_legend() is not None)]
    return [t.get_text() for legend in legends for t in legend.get_texts()]


def labels_collide(fig: Figure) -> list[tuple[str, str]]:
    """The pairs of annotations of one axes whose drawn boxes overlap."""
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()  # type: ignore[attr-defined]
    pairs = []
    for ax in fig.axes:
        texts = [t for t in ax.texts if isinstance(t, Annotation) and t.get_text()]
        boxes = [t.get_window_extent(renderer) for t in texts]
        for (a, ba), (b, bb) in itertools.combinations(zip(texts, boxes, strict=True), 2):
            if ba.overlaps(bb):
                pairs.append((a.get_text(), b.get_text()))
    return pairs


def ids_written(fig: Figure, ax_index: int) -> set[str]:
    return {t.get_text() for t in fig.axes[ax_index].texts if t.get_text().isdigit()}


# -- atlas.png -----------------------------------------------------------------------------


@pytest.mark.parametrize("truth", [True, False], ids=["with-truth", "abstract"])
def test_atlas_png_is_readable(model: Model, truth: bool, tmp_path: Path) -> None:
    fig = model.atlas(truth=truth)
    image = written(fig, tmp_path / "atlas.png")
    panels = [a for a in fig.axes if a.get_label() != "<colorbar>"]
    assert len(panels) == (2 if truth else 1)
    assert image.shape[1] > image.shape[0] if truth else True
    assert any(a.get_label() == "<colorbar>" for a in fig.axes), "no legend of the colours"
    labels = legend_labels(fig)
    assert any(label.endswith(" RVs") for label in labels), "node size is not explained"
    assert "one-way link: exit to entrance" in labels
    assert labels_collide(fig) == []
    # The districts are discs of the abstract panel, named as the geography names them.
    names = {t.get_text() for t in panels[-1].texts if t.get_text().startswith("district-")}
    assert "district-1" in names or len(model.districts) > 1
    for panel in panels:
        shown = ids_written(fig, fig.axes.index(panel))
        assert shown, "no neighbourhood carries its id"
        assert shown <= {str(n) for n in model.graph}
        if model.graph.number_of_nodes() > 300:
            assert len(shown) < model.graph.number_of_nodes(), "every id written: a tangle"


def test_the_large_model_is_large() -> None:
    assert Model(2400, seed=3).graph.number_of_nodes() >= 300


def test_districts_lie_apart_in_the_abstract_layout(model: Model) -> None:
    layout, discs = grouped_layout(model.graph.to_undirected(), model.districts)
    assert set(layout) == set(model.graph)
    for (xa, ya, ra), (xb, yb, rb) in itertools.combinations(discs, 2):
        assert math.hypot(xa - xb, ya - yb) >= ra + rb, "two districts' discs overlap"
    for k, district in enumerate(model.districts):
        x, y, r = discs[k]
        for n in district:
            assert math.hypot(layout[n][0] - x, layout[n][1] - y) <= r + 1e-9


# -- supervisor.png --------------------------------------------------------------------------


def test_supervisor_png_names_the_neighbourhoods(
    model: Model, paper_world: World, tmp_path: Path
) -> None:
    pose = Pose(50.0, 12.0, 0.3)
    fig = supervisor_figure(
        paper_world,
        pose,
        trajectory=model.rv_poses[:, :2],
        reference_views=model.rv_poses,
        neighbourhoods=model.groups,
        links=model.links,
    )
    written(fig, tmp_path / "supervisor.png")
    assert any(a.get_label() == "<colorbar>" for a in fig.axes)
    labels = legend_labels(fig)
    for label in ("trajectory", "links", "RV (arrow: its heading)", "robot (tip: its heading)"):
        assert label in labels
    shown = ids_written(fig, 0)
    assert shown and shown <= {str(n) for n in model.graph}
    assert labels_collide(fig) == []


def test_supervisor_legend_lists_only_what_is_drawn(paper_world: World) -> None:
    start = paper_world.robot.start
    fig = supervisor_figure(paper_world, start, trajectory=np.array([[start.x, start.y]]))
    labels = legend_labels(fig)
    assert "trajectory" not in labels  # one position draws no line
    assert "links" not in labels and "RV (arrow: its heading)" not in labels
    assert "robot (tip: its heading)" in labels
    assert not [a for a in fig.axes if a.get_label() == "<colorbar>"]


def test_neighbourhood_colours_are_no_obstacle_colours() -> None:
    obstacles = np.array([c[:3] for c in obstacle_colours(40)])
    drawn = 0.85 * obstacles + 0.15  # filled at alpha 0.85 over white
    ours = neighbourhood_colours(np.arange(1000))[:, :3]
    for palette in (obstacles, drawn):
        distance = np.linalg.norm(ours[:, None, :] - palette[None, :, :], axis=2)
        assert distance.min() > 0.12
    trials = np.array([mpl_rgb(c) for c in TRIAL_COLOURS])
    assert np.linalg.norm(trials[:, None] - obstacles[None], axis=2).min() > 0.12


def mpl_rgb(colour: str) -> tuple[float, float, float]:
    from matplotlib.colors import to_rgb

    return to_rgb(colour)


def test_colours_tell_the_order_of_introduction() -> None:
    colours = neighbourhood_colours([0, 5, 10], 10)
    assert not np.allclose(colours[0], colours[1]) and not np.allclose(colours[1], colours[2])
    np.testing.assert_allclose(neighbourhood_colours([5], 10), colours[1:2])


def test_robot_marker_is_symmetric_about_its_heading() -> None:
    heading = 0.7
    marker = robot_marker(Pose(3.0, 4.0, heading), 2.0) - [3.0, 4.0]
    axis = np.array([math.cos(heading), math.sin(heading)])
    along = marker @ axis
    across = marker @ np.array([-axis[1], axis[0]])
    assert int(np.argmax(along)) == 0 and math.isclose(along[0], 2.0)
    mirrored = sorted(zip(along.round(9), (-across).round(9), strict=True))
    assert mirrored == sorted(zip(along.round(9), across.round(9), strict=True))
    # The notch: one back corner pair, and a point between them nearer the tip.
    assert along[2] > along[1] and math.isclose(along[1], along[3])


# -- routes.png ------------------------------------------------------------------------------


@pytest.mark.parametrize("trials", [2, 12])
def test_routes_png_tells_the_trials_apart(paper_world: World, trials: int, tmp_path: Path) -> None:
    loop = np.array(
        [[50 + 35 * math.cos(t), 50 + 35 * math.sin(t), t] for t in np.linspace(0, 5, 80)]
    )
    paths = [loop] * trials  # every trial drives the same road
    goals = [loop[-1:]] * trials
    successes = [k % 3 != 2 for k in range(trials)]
    fig = routes_figure(paper_world, paths, goals, successes)
    written(fig, tmp_path / "routes.png")
    labels = legend_labels(fig)
    assert [label for label in labels if label.startswith("trial ")] == [
        f"trial {k + 1}: {'reached' if ok else 'failed'}" for k, ok in enumerate(successes)
    ]
    ax = fig.axes[0]
    drawn = [line for line in ax.lines if str(line.get_label()).startswith("trial ")]
    xs = [tuple(np.round(np.asarray(line.get_xdata(), dtype=float), 6)) for line in drawn]
    assert len(set(xs)) == trials, "overlapping trials are drawn on top of one another"
    colours = {line.get_color() for line in drawn}
    assert len(colours) == min(trials, len(TRIAL_COLOURS))
    styles = {line.get_linestyle() for line, ok in zip(drawn, successes, strict=True) if not ok}
    assert styles <= {"--"}
    numbers = {t.get_text() for t in ax.texts}
    assert {str(k + 1) for k in range(trials)} <= numbers


# -- range.png -------------------------------------------------------------------------------


def view_and_code(points: int) -> tuple[View, Code]:
    bearings = np.radians(np.linspace(-90.0, 90.0, 181))
    ranges = 20.0 + 5.0 * np.sin(3.0 * bearings)
    ranges[100:110] = 60.0
    alphabet = (STEP_UP, STEP_DOWN, ANGLE_TOWARD, ANGLE_OUTWARD)
    at = np.linspace(5, 175, points).round().astype(int)
    symbols = "".join(alphabet[k % 4] for k in range(points))
    descriptors = np.column_stack([bearings[at], ranges[at]]).astype(np.float32)
    code = Code(symbols, descriptors, math.pi, 80.0)
    return View(ranges, bearings, 80.0), code


@pytest.mark.parametrize("points", [4, 40])
def test_range_png_marks_the_singular_points(points: int, tmp_path: Path) -> None:
    view, code = view_and_code(points)
    fig = range_figure(view, code=code, title="test")
    written(fig, tmp_path / "range.png")
    ax = fig.axes[0]
    letters = [t.get_text() for t in ax.texts]
    assert sorted(letters) == sorted(code.symbols), "every singular point carries its letter"
    labels = legend_labels(fig)
    assert labels[:5] == [
        "range",
        "U: step up",
        "D: step down",
        "T: angle toward the robot",
        "O: angle outward",
    ]
    assert code.symbols[:20] in ax.get_title()
    plain = range_figure(view)
    assert not plain.axes[0].texts and "U: step up" not in legend_labels(plain)


# -- stats.png -------------------------------------------------------------------------------


def statistics(rows: int, per_row: int) -> LapStatistics:
    stats = LapStatistics()
    stats.on_neighbourhood_created(NeighbourhoodCreated(0, 0, 0))
    stats.on_view_added(ViewAdded(0, 0, 0))
    stats.on_step_done(LearnerStepDone(0, False, "new-neighbourhood"))
    step = 0
    for row in range(rows):
        for _ in range(per_row):
            step += 1
            stats.on_step_done(LearnerStepDone(step, False, "stay"))
            if step % 7 == 0:
                stats.on_view_added(ViewAdded(step, row, step))
        stats.end_lap()
    stats.finish()
    return stats


@pytest.mark.parametrize("rows", [3, 200])
def test_replay_stats_png_counts_scans_not_laps(rows: int, tmp_path: Path) -> None:
    stats = statistics(rows, 100)
    fig = statistics_figure(stats, block_scans=100)
    written(fig, tmp_path / "stats.png")
    main = fig.axes[0]
    assert "scans" in main.get_xlabel() and "lap" not in main.get_xlabel()
    assert "lap" not in main.get_title()
    x = np.asarray(main.lines[0].get_xdata(), dtype=float)
    np.testing.assert_array_equal(x, 1 + 100 * np.arange(1, rows + 1))
    laps = statistics_figure(stats)
    assert laps.axes[0].get_xlabel() == "full revolutions (laps)"
    assert legend_labels(fig)[:1] == ["views in VIEWS"]


def test_readable_subset_keeps_labels_apart() -> None:
    rng = np.random.default_rng(0)
    points = rng.uniform(0, 1, (500, 2))
    kept = readable_subset(points, rng.uniform(size=500), (0.1, 0.05))
    assert 10 < len(kept) < 500
    for a, b in itertools.combinations(points[kept], 2):
        assert abs(a[0] - b[0]) >= 0.1 or abs(a[1] - b[1]) >= 0.05
