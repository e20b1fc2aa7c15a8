"""Offscreen drawings and the images observer: valid PNGs that show what happened."""

from __future__ import annotations

import math
from pathlib import Path

import cv2
import numpy as np
import pytest
from matplotlib.figure import Figure

from viewatlas.core.config import load_config
from viewatlas.core.contracts import Command
from viewatlas.core.errors import ConfigError
from viewatlas.drawing import range_figure, save_figure, supervisor_figure
from viewatlas.host import PluginHost
from viewatlas.runs.session import Session
from viewatlas.world.pose import Pose
from viewatlas.world.world import World
from viewatlas_plugins.images import Images, ImagesOptions


@pytest.fixture(scope="module")
def host() -> PluginHost:
    return PluginHost()


def read_png(path: Path) -> np.ndarray:
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    image = cv2.imread(str(path), cv2.IMREAD_COLOR)
    assert image is not None, f"{path} is not a readable image"
    return image


def pixel_of(fig: Figure, x: float, y: float) -> tuple[int, int]:
    """(row, column) of the world point (x, y) in the saved PNG of ``fig``."""
    fig.canvas.draw()  # the constrained layout places the axes when drawn
    px, py = fig.axes[0].transData.transform((x, y))
    height = round(fig.get_figheight() * fig.dpi)
    return round(height - py), round(px)


def is_dark(image: np.ndarray, row: int, col: int, r: int = 1) -> bool:
    patch = image[row - r : row + r + 1, col - r : col + r + 1]
    return bool((patch.max(axis=2) < 60).all())


def inner_point(polygon: np.ndarray) -> tuple[float, float]:
    """The grid point deepest inside ``polygon`` (a point well inside, even when not convex)."""
    lo, hi = polygon.min(axis=0), polygon.max(axis=0)
    xs, ys = np.meshgrid(np.linspace(lo[0], hi[0], 25), np.linspace(lo[1], hi[1], 25))
    contour = polygon.astype(np.float32)
    depth = [
        cv2.pointPolygonTest(contour, (float(x), float(y)), True)
        for x, y in zip(xs.ravel(), ys.ravel(), strict=True)
    ]
    best = int(np.argmax(depth))
    return float(xs.ravel()[best]), float(ys.ravel()[best])


def coloured(image: np.ndarray) -> np.ndarray:
    """A mask of saturated (not grey) pixels."""
    spread = image.max(axis=2).astype(int) - image.min(axis=2).astype(int)
    mask: np.ndarray = spread > 40
    return mask


def make_session(world: World, host: PluginHost, *overrides: str) -> Session:
    return Session(load_config(overrides=list(overrides)), host, world)


def images_of(session: Session) -> Images:
    """The session's images observer, out of the guard the host wraps it in."""
    (guarded,) = session.observers
    observer = getattr(guarded, "component", guarded)
    assert isinstance(observer, Images)
    return observer


# -- drawing ---------------------------------------------------------------------------------


def test_supervisor_figure_shows_robot_obstacles_and_beams(
    paper_world: World, host: PluginHost, tmp_path: Path
) -> None:
    session = make_session(paper_world, host)
    view = session.sense()
    pose = session.pose
    fig = supervisor_figure(paper_world, pose, view, trajectory=np.array([[50, 5], [50, 12]]))
    path = save_figure(fig, tmp_path / "sub" / "supervisor.png")
    assert path == tmp_path / "sub" / "supervisor.png"
    image = read_png(path)
    assert image.shape == (680, 600, 3)  # the map, and the legend below it
    # The dark marker sits at the robot's position, just behind its tip.
    tip = 0.5 * max(2 * paper_world.robot.radius, 0.03 * paper_world.size)
    row, col = pixel_of(
        fig,
        pose.x + 0.3 * tip * math.cos(pose.heading),
        pose.y + 0.3 * tip * math.sin(pose.heading),
    )
    assert is_dark(image, row, col)
    # Most of the picture is the light background, not ink.
    assert (image.min(axis=2) > 240).mean() > 0.3
    # Each obstacle is filled with its own colour.
    fills = []
    for polygon in paper_world.obstacles:
        row, col = pixel_of(fig, *inner_point(polygon))
        assert coloured(image[row - 1 : row + 2, col - 1 : col + 2]).all()
        fills.append(tuple(image[row, col]))
    assert len(set(fills)) == len(paper_world.obstacles), "obstacle colours are not distinct"
    assert not list(path.parent.glob(".*tmp*")), "the atomic write left a temporary file"


def test_supervisor_figure_without_view_draws_no_beams(
    box_world: World, host: PluginHost, tmp_path: Path
) -> None:
    session = make_session(box_world, host)
    view = session.sense()
    with_beams = read_png(
        save_figure(supervisor_figure(box_world, session.pose, view), tmp_path / "a.png")
    )
    without = read_png(save_figure(supervisor_figure(box_world, session.pose), tmp_path / "b.png"))
    # The beams are red: many red pixels with the view, none without it.
    red_with = coloured(with_beams) & (with_beams[:, :, 2] > with_beams[:, :, 0] + 60)
    red_without = coloured(without) & (without[:, :, 2] > without[:, :, 0] + 60)
    assert red_with.sum() > 500
    assert red_without.sum() == 0


def test_supervisor_figure_rejects_a_bad_trajectory(box_world: World) -> None:
    with pytest.raises(ValueError, match=r"\(n, 2\) or \(n, 3\)"):
        supervisor_figure(box_world, box_world.robot.start, trajectory=np.zeros((5, 4)))


def test_range_figure_marks_no_return_beams(
    box_world: World, host: PluginHost, tmp_path: Path
) -> None:
    session = make_session(box_world, host, "sensor.max_range=4.0")
    session.simulator.reset(Pose(1.5, 5.0, math.pi))
    view = session.sense()
    assert not view.returns.all()
    fig = range_figure(view, title="test")
    image = read_png(save_figure(fig, tmp_path / "range.png"))
    assert image.shape == (350, 700, 3)
    legend = fig.axes[0].get_legend()
    assert legend is not None
    labels = [t.get_text() for t in legend.get_texts()]
    assert labels == ["range", "no return"]
    assert fig.axes[0].get_xlabel().startswith("bearing (degrees")
    assert fig.axes[0].get_ylabel() == "range (world units)"
    assert coloured(image).sum() > 100


# -- the observer ----------------------------------------------------------------------------


def test_observer_writes_both_pngs_after_a_few_steps(
    paper_world: World, host: PluginHost, tmp_path: Path
) -> None:
    session = make_session(paper_world, host)
    observer = images_of(session)
    start = session.pose
    for _ in range(6):
        session.step(Command.from_degrees(3.0, 2.0))
    trajectory = observer.trajectory
    assert trajectory.shape == (7, 3)
    np.testing.assert_allclose(trajectory[0], [start.x, start.y, start.heading])
    np.testing.assert_allclose(
        trajectory[-1], [session.pose.x, session.pose.y, session.pose.heading]
    )
    written = session.close(tmp_path)
    assert written == [tmp_path / "supervisor.png", tmp_path / "range.png"]
    supervisor = read_png(written[0])
    assert supervisor.shape == (816, 720, 3)  # 6 by 6.8 inches at the default 120 dpi
    fig = observer.supervisor()
    pose = session.pose
    tip = 0.5 * max(2 * paper_world.robot.radius, 0.03 * paper_world.size)
    row, col = pixel_of(
        fig,
        pose.x + 0.3 * tip * math.cos(pose.heading),
        pose.y + 0.3 * tip * math.sin(pose.heading),
    )
    assert is_dark(supervisor, row, col)
    range_image = read_png(written[1])
    assert range_image.shape == (420, 840, 3)
    assert coloured(range_image).sum() > 100


def test_observer_without_a_view_writes_only_the_supervisor(
    box_world: World, host: PluginHost, tmp_path: Path
) -> None:
    session = make_session(box_world, host, "observers.images.dpi=50")
    session.simulator.apply(Command.from_degrees(1.0, 0.1))
    written = session.close(tmp_path)
    assert written == [tmp_path / "supervisor.png"]
    assert read_png(written[0]).shape == (340, 300, 3)
    assert not (tmp_path / "range.png").exists()


def test_the_supervisor_view_draws_the_route_driven(paper_world: World, host: PluginHost) -> None:
    def legend(*overrides: str) -> list[str]:
        observer = images_of(make_session(paper_world, host, *overrides))
        labels = observer.supervisor().axes[0].get_legend_handles_labels()[1]
        return [label for label in labels if label.startswith("route")]

    assert legend() == ["route loop"]  # the world's routes
    assert legend("driver.use=coverage") == ["route coverage"]  # the tour, not the loop


def test_observer_options_switch_beams_and_trajectory_off(
    box_world: World, host: PluginHost, tmp_path: Path
) -> None:
    session = make_session(box_world, host)
    bare = Images(ImagesOptions(beams=False, trajectory=False), session)
    bare.connect(session)
    session.step(Command.from_degrees(0.0, 0.2))
    full = images_of(session)
    assert len(full.supervisor().axes[0].lines) > len(bare.supervisor().axes[0].lines)
    assert len(full.supervisor().axes[0].collections) > 0
    assert len(bare.supervisor().axes[0].collections) == 0


def test_observer_rejects_a_bad_dpi(box_world: World, host: PluginHost) -> None:
    with pytest.raises(ConfigError, match="observers 'images': option 'dpi' must be a positive"):
        make_session(box_world, host, "observers.images.dpi=0")


def test_a_large_atlas_is_drawn_by_its_largest_neighbourhoods(tmp_path: Path) -> None:
    import networkx as nx

    from viewatlas.drawing import ATLAS_DRAWN, atlas_figure, save_figure

    graph = nx.DiGraph()
    graph.add_edges_from((i, i + 1) for i in range(ATLAS_DRAWN + 200))
    sizes = {n: 1 + n % 7 for n in graph.nodes}
    fig = atlas_figure(graph, sizes, title="big")
    assert f"the {ATLAS_DRAWN} largest of {ATLAS_DRAWN + 201}" in fig.get_suptitle()
    assert save_figure(fig, tmp_path / "atlas.png").stat().st_size > 10_000
