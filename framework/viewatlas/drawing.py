"""Offscreen drawings of the simulator side: the supervisor's view and the range image.

Everything is drawn on a matplotlib :class:`~matplotlib.figure.Figure` with the Agg canvas, so no
display and no GUI backend are ever needed (``pyplot`` is never imported). The drawings follow
the paper's Fig. 1: (a) the supervisor's top view of the workspace with the robot as a dark
triangle, and (c) the robocentric 1D range image.

Example:
    >>> import tempfile, pathlib
    >>> from viewatlas.world.world import Robot, World
    >>> world = World("box", 10.0, Robot(Pose(5.0, 5.0, 0.0), 0.5), ())
    >>> fig = supervisor_figure(world, world.robot.start)
    >>> path = save_figure(fig, pathlib.Path(tempfile.mkdtemp()) / "supervisor.png")
    >>> path.read_bytes()[:4] == b"\\x89PNG"
    True
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import matplotlib as mpl
import networkx as nx
import numpy as np
from matplotlib import patheffects
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.cm import ScalarMappable
from matplotlib.collections import LineCollection
from matplotlib.colors import Normalize
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Circle, Polygon, Rectangle
from numpy.typing import ArrayLike, NDArray

from viewatlas.core.atomic import atomic_path
from viewatlas.core.contracts import ANGLE_OUTWARD, ANGLE_TOWARD, STEP_DOWN, STEP_UP, Code, View
from viewatlas.world.colours import obstacle_colours
from viewatlas.world.pose import Pose
from viewatlas.world.world import Route, World

if TYPE_CHECKING:
    from viewatlas.learning.statistics import LapStatistics

ROBOT_COLOUR = "#111111"
"""The robot's dark marker."""
WALL_COLOUR = "#333333"
ROUTE_COLOUR = "#555555"
TRAJECTORY_COLOUR = "#8c8c8c"
BEAM_COLOUR = "#d62728"
NO_RETURN_COLOUR = "#f4b6b6"
NEIGHBOURHOOD_COLOURMAP = "viridis"
"""Neighbourhoods are coloured by id (their order of introduction) on this colour map, whose
colours stay apart from every obstacle colour (:func:`neighbourhood_colours`)."""
TRIAL_COLOURS = (
    "#1b2a80",
    "#7a0d0d",
    "#0b5d1e",
    "#6a1b9a",
    "#8a5a00",
    "#00838f",
    "#c2185b",
    "#000000",
)
"""The colours of navigation trials in ``routes.png``: dark, so none is an obstacle's."""
LABEL_GAP = (0.07, 0.03)
"""Two labels of one panel keep at least these fractions of the panel's span apart, across
or up (a label is wider than it is tall)."""
_HALO = [patheffects.withStroke(linewidth=2.0, foreground="white")]


def _new_figure(size: tuple[float, float], dpi: float) -> tuple[Figure, FigureCanvasAgg]:
    fig = Figure(figsize=size, dpi=dpi, layout="constrained")
    return fig, FigureCanvasAgg(fig)


def robot_marker(pose: Pose, length: float) -> NDArray[np.float64]:
    """The corners of the robot's marker: an arrowhead, mirror-symmetric about the heading,
    whose notched back leaves no doubt which end is the tip.

    The corners are the tip (``length`` ahead of the pose), the left back corner, the notch
    and the right back corner; the pose lies on the axis between the notch and the tip.

    Args:
        pose: where the robot is.
        length: the distance from the pose to the tip, world units.

    >>> robot_marker(Pose(0.0, 0.0, 0.0), 1.0).round(6).tolist()
    [[1.0, 0.0], [-0.6, 0.55], [-0.25, 0.0], [-0.6, -0.55]]
    """
    body = np.array([[1.0, 0.0], [-0.6, 0.55], [-0.25, 0.0], [-0.6, -0.55]]) * length
    c, s = math.cos(pose.heading), math.sin(pose.heading)
    return np.column_stack(
        [pose.x + c * body[:, 0] - s * body[:, 1], pose.y + s * body[:, 0] + c * body[:, 1]]
    )


def neighbourhood_colours(ids: ArrayLike, highest: int | None = None) -> NDArray[np.float64]:
    """An RGBA colour per neighbourhood id: its place from 0 to ``highest`` (the largest id by
    default) on :data:`NEIGHBOURHOOD_COLOURMAP`, so that the colour tells the order in which
    the neighbourhoods were introduced and a colour bar can be its legend.

    >>> neighbourhood_colours([0, 2], 4).round(3)[:, 3].tolist()
    [1.0, 1.0]
    """
    values = np.asarray(ids, dtype=np.float64).reshape(-1)
    top = float(values.max(initial=0.0) if highest is None else highest)
    colours = mpl.colormaps[NEIGHBOURHOOD_COLOURMAP](values / max(top, 1.0))
    return np.asarray(colours, dtype=np.float64).reshape(-1, 4)


def _neighbourhood_colourbar(fig: Figure, axes: Axes | list[Axes], highest: int) -> None:
    """The legend of :func:`neighbourhood_colours`: a colour bar of the ids."""
    mappable = ScalarMappable(
        norm=Normalize(0.0, float(max(highest, 1))), cmap=NEIGHBOURHOOD_COLOURMAP
    )
    bar = fig.colorbar(mappable, ax=axes, shrink=0.6, pad=0.01, aspect=30)
    bar.set_label("neighbourhood id (order of introduction)", fontsize="small")
    bar.ax.tick_params(labelsize="small")
    if highest < 1:
        bar.set_ticks([0.0])


def readable_subset(points: ArrayLike, priority: ArrayLike, gap: tuple[float, float]) -> list[int]:
    """The points to label so that no two labels collide: greedily, in order of
    decreasing ``priority``, each point at least ``gap[0]`` across or ``gap[1]`` up (in the
    points' own units) from every point kept before it.

    >>> readable_subset([[0.0, 0.0], [0.1, 0.0], [1.0, 1.0]], [1, 2, 0], (0.5, 0.2))
    [1, 2]
    """
    xy = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    order = np.argsort(-np.asarray(priority, dtype=np.float64), kind="stable")
    apart = np.asarray(gap, dtype=np.float64)
    kept: list[int] = []
    for i in order.tolist():
        if not kept or (np.abs(xy[kept] - xy[i]) >= apart).any(axis=1).all():
            kept.append(i)
    return sorted(kept)


def _label(ax: Axes, text: str, xy: tuple[float, float], *, size: float = 7.0) -> None:
    ax.annotate(
        text,
        xy,
        xytext=(3, 3),
        textcoords="offset points",
        fontsize=size,
        zorder=7,
        path_effects=_HALO,
    )


def _label_neighbourhoods(
    ax: Axes, xy: NDArray[np.float64], ids: Sequence[int], weight: ArrayLike, span: float
) -> None:
    """Label a readable subset of the neighbourhoods at ``xy`` with their ids, the heaviest
    first (:func:`readable_subset`, gaps of :data:`LABEL_GAP` of ``span``)."""
    for i in readable_subset(xy, weight, (LABEL_GAP[0] * span, LABEL_GAP[1] * span)):
        _label(ax, str(ids[i]), (float(xy[i, 0]), float(xy[i, 1])))


def beam_ends(pose: Pose, view: View) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Where the beams of ``view`` taken at ``pose`` end, split into returns and no-returns.

    A returned beam ends at its hit point; a no-return beam is drawn to the max range.

    Returns:
        ``(hits, misses)``: ``(k, 2)`` end points of the returned beams and ``(m, 2)`` of the
        others.
    """
    returned = view.returns
    ranges = np.where(returned, view.ranges, view.max_range)
    angles = pose.heading + view.bearings
    ends = np.column_stack([pose.x + ranges * np.cos(angles), pose.y + ranges * np.sin(angles)])
    return ends[returned], ends[~returned]


def _draw_world(ax: Axes, world: World, *, routes: Sequence[Route]) -> None:
    """The walls, the obstacles (filled in distinct colours) and ``routes``."""
    size = float(world.size)
    ax.add_patch(
        Rectangle((0.0, 0.0), size, size, fill=False, edgecolor=WALL_COLOUR, linewidth=2.0)
    )
    colours = obstacle_colours(len(world.obstacles))
    for i, polygon in enumerate(world.obstacles):
        ax.add_patch(
            Polygon(
                polygon,
                closed=True,
                facecolor=colours[i],
                edgecolor=WALL_COLOUR,
                linewidth=1.0,
                alpha=0.85,
            )
        )
    for route in routes:
        points = np.asarray(route.points, dtype=np.float64).reshape(-1, 2)
        path = np.vstack([points, points[:1]]) if route.closed else points
        ax.plot(
            path[:, 0],
            path[:, 1],
            "--",
            color=ROUTE_COLOUR,
            linewidth=1.0,
            label=f"route {route.name}",
        )
        ax.plot(points[:, 0], points[:, 1], "o", color=ROUTE_COLOUR, markersize=4.0)
    margin = 0.02 * size
    ax.set_xlim(-margin, size + margin)
    ax.set_ylim(-margin, size + margin)
    ax.set_aspect("equal")
    ax.set_xlabel("x (world units)")
    ax.set_ylabel("y (world units)")


def _draw_links(ax: Axes, links: ArrayLike, width: float) -> None:
    """The links, ``(k, 4)`` rows ``x0, y0, x1, y1`` from exit RV to entrance RV, dotted."""
    segments = np.asarray(links, dtype=np.float64).reshape(-1, 4)
    ax.add_collection(
        LineCollection(
            [((a, b), (c, d)) for a, b, c, d in segments],
            colors="#000000",
            linewidths=width,
            linestyles=":",
            zorder=4,
            label="links",
        )
    )


def _draw_reference_views(
    ax: Axes,
    reference_views: ArrayLike,
    neighbourhoods: ArrayLike | None,
    arrow: float,
    width: float,
    dot: float,
) -> None:
    """The RVs' poses as arrows of length ``arrow``, coloured by neighbourhood
    (:func:`neighbourhood_colours`), each neighbourhood's id written at its middle RV."""
    rv = np.asarray(reference_views, dtype=np.float64).reshape(-1, 3)
    groups = (
        np.zeros(len(rv), dtype=np.int64)
        if neighbourhoods is None
        else np.asarray(neighbourhoods, dtype=np.int64)
    )
    colours = neighbourhood_colours(groups)
    known = np.isfinite(rv).all(axis=1)  # a partial reference has NaN rows
    if neighbourhoods is not None and known.any():
        ids, middles, counts = _middle_views(rv[known, :2], groups[known])
        span = float(np.ptp(rv[known, :2], axis=0).max()) or 1.0
        _label_neighbourhoods(ax, middles, ids, counts, span)
    ax.quiver(
        rv[:, 0],
        rv[:, 1],
        arrow * np.cos(rv[:, 2]),
        arrow * np.sin(rv[:, 2]),
        color=colours,
        angles="xy",
        scale_units="xy",
        scale=1.0,
        width=width,
        zorder=5,
    )
    ax.scatter(rv[:, 0], rv[:, 1], s=dot, c=colours, edgecolors="#222222", linewidths=0.3, zorder=5)


def _middle_views(
    xy: NDArray[np.float64], groups: NDArray[np.int64]
) -> tuple[list[int], NDArray[np.float64], NDArray[np.int64]]:
    """Per neighbourhood (in id order): its id, the position of its RV nearest the mean of
    its RVs (on the path the robot drove, where the mean may not be), and its number of RVs."""
    ids = sorted(set(groups.tolist()))
    middles = np.empty((len(ids), 2))
    counts = np.empty(len(ids), dtype=np.int64)
    for k, nid in enumerate(ids):
        own = xy[groups == nid]
        middles[k] = own[np.argmin(((own - own.mean(axis=0)) ** 2).sum(axis=1))]
        counts[k] = len(own)
    return ids, middles, counts


def supervisor_figure(
    world: World,
    pose: Pose,
    view: View | None = None,
    *,
    trajectory: ArrayLike | None = None,
    routes: bool | Sequence[Route] = True,
    reference_views: ArrayLike | None = None,
    neighbourhoods: ArrayLike | None = None,
    links: ArrayLike | None = None,
    dpi: float = 100.0,
) -> Figure:
    """The supervisor's top view of the workspace, like the paper's Fig. 1a.

    Draws the walls, the obstacles filled in distinct colours, the routes (dashed, with their
    leading points marked), the trajectory, the beams of ``view`` (thin rays from the robot to
    the hit points; no-return beams lighter, to the max range) and the robot as a dark
    arrowhead at ``pose`` (:func:`robot_marker`). The RVs are coloured by neighbourhood id
    (the colour bar is their legend) and a readable subset of the neighbourhoods carry their
    id; the legend below the map names every other mark, and only the marks drawn.

    Args:
        world: the world to draw.
        pose: the robot's true pose.
        view: a view sensed at ``pose``, whose beams are drawn; ``None`` draws no beams.
        trajectory: the robot's path as an ``(n, 2)`` or ``(n, 3)`` array of positions (a
            third column, the heading, is ignored).
        routes: the routes to draw: ``True`` the world's, ``False`` none, or these (the
            coverage driver's tour, say).
        reference_views: the true poses of the RVs, ``(n, 3)``, drawn as small arrows.
        neighbourhoods: the neighbourhood of each RV, coloured alike
            (:func:`neighbourhood_colours`).
        links: the links between neighbourhoods, as ``(m, 4)`` rows ``x0, y0, x1, y1`` from the
            exit's RV to the entrance's RV.
        dpi: the figure's resolution, dots per inch.

    Returns:
        The figure, on an Agg canvas.

    Raises:
        ValueError: ``trajectory`` is not an ``(n, 2)`` or ``(n, 3)`` array.
    """
    size = float(world.size)
    coloured = reference_views is not None and neighbourhoods is not None
    fig, _ = _new_figure((7.0, 7.0) if coloured else (6.0, 6.8), dpi)
    ax = fig.add_subplot()
    drawn = tuple(world.routes if routes is True else routes or ())
    _draw_world(ax, world, routes=drawn)
    if trajectory is not None:
        track = np.asarray(trajectory, dtype=np.float64)
        if track.ndim != 2 or track.shape[1] not in (2, 3):
            raise ValueError(
                f"trajectory must be an (n, 2) or (n, 3) array of positions, not {track.shape}"
            )
        # A trajectory that never left its first position draws nothing: no legend entry.
        if len(track) > 1 and float(np.ptp(track[:, :2], axis=0).max()) > 0.0:
            ax.plot(
                track[:, 0],
                track[:, 1],
                "-",
                color=TRAJECTORY_COLOUR,
                linewidth=1.0,
                label="trajectory",
            )
    if links is not None and len(np.asarray(links).reshape(-1, 4)):
        _draw_links(ax, links, 0.8)
    if reference_views is not None and len(np.asarray(reference_views).reshape(-1, 3)):
        _draw_reference_views(ax, reference_views, neighbourhoods, 0.015 * size, 0.004, 9.0)
        ax.plot([], [], ">", color="#555555", markersize=5, label="RV (arrow: its heading)")
        if neighbourhoods is not None:
            highest = int(np.asarray(neighbourhoods, dtype=np.int64).max(initial=0))
            _neighbourhood_colourbar(fig, ax, highest)
    if view is not None:
        origin = (pose.x, pose.y)
        hits, misses = beam_ends(pose, view)
        if len(misses):
            ax.add_collection(
                LineCollection(
                    [(origin, tuple(e)) for e in misses],
                    colors=NO_RETURN_COLOUR,
                    linewidths=0.4,
                    zorder=3,
                    label="beam without a return (to the max range)",
                )
            )
        if len(hits):
            ax.add_collection(
                LineCollection(
                    [(origin, tuple(e)) for e in hits],
                    colors=BEAM_COLOUR,
                    linewidths=0.4,
                    alpha=0.5,
                    zorder=3,
                    label="beam to its hit point",
                )
            )
            ax.plot(hits[:, 0], hits[:, 1], ".", color=BEAM_COLOUR, markersize=2.0, zorder=4)
    length = max(2.0 * world.robot.radius, 0.03 * size)
    ax.add_patch(
        Polygon(
            robot_marker(pose, length),
            closed=True,
            facecolor=ROBOT_COLOUR,
            edgecolor="white",
            linewidth=0.8,
            zorder=6,
        )
    )
    ax.plot(
        [],
        [],
        ls="",
        marker=robot_marker(Pose(0.0, 0.0, 0.0), 1.0).tolist(),
        markersize=11,
        color=ROBOT_COLOUR,
        label="robot (tip: its heading)",
    )
    ax.set_title(
        f"{world.name}: robot at ({pose.x:.1f}, {pose.y:.1f}), heading {pose.heading_deg:.1f}°"
    )
    fig.legend(
        *ax.get_legend_handles_labels(), loc="outside lower center", ncols=2, fontsize="small"
    )
    return fig


def routes_figure(
    world: World,
    paths: Sequence[NDArray[np.float64]],
    goals: Sequence[NDArray[np.float64]],
    successes: Sequence[bool],
    *,
    labels: Sequence[str] | None = None,
    title: str = "",
    dpi: float = 100.0,
) -> Figure:
    """Navigation trials over the world, each told apart from the others.

    Trial ``k`` (from 1) has its own colour (:data:`TRIAL_COLOURS`, none an obstacle's), its
    number at its start (a circle), a solid path when it succeeded and a dashed one when not,
    and crosses at its goal RVs' true poses. The paths are shifted sideways from one another
    by a small amount (the legend gives it), so that trials driven along one road stay apart.

    Args:
        world: the world the trials ran in.
        paths: each trial's true poses, ``(n, 3)``.
        goals: each trial's goal RVs' true poses, ``(m, 3)``.
        successes: whether each trial reached its goal.
        labels: each trial's line in the legend (after "trial k: "); by default "reached" or
            "failed".
        title: the title.
        dpi: the figure's resolution, dots per inch.
    """
    fig, _ = _new_figure((6.5, 7.5), dpi)
    ax = fig.add_subplot()
    _draw_world(ax, world, routes=())
    shift = 0.0025 * float(world.size)
    count = len(paths)
    texts = labels or ["reached" if ok else "failed" for ok in successes]
    for k, (path, goal, ok, text) in enumerate(zip(paths, goals, successes, texts, strict=True)):
        colour = TRIAL_COLOURS[k % len(TRIAL_COLOURS)]
        track = np.asarray(path, dtype=np.float64).reshape(-1, 3)
        xy = _shifted(track[:, :2], (k - (count - 1) / 2.0) * shift)
        ax.plot(
            xy[:, 0],
            xy[:, 1],
            "-" if ok else "--",
            color=colour,
            linewidth=1.1,
            alpha=0.85,
            label=f"trial {k + 1}: {text}",
        )
        ax.plot(xy[:1, 0], xy[:1, 1], "o", color=colour, markersize=4.5, zorder=6)
        _label(ax, str(k + 1), (float(xy[0, 0]), float(xy[0, 1])))
        g = np.asarray(goal, dtype=np.float64).reshape(-1, 3)
        ax.plot(g[:, 0], g[:, 1], "x", color=colour, markersize=6.0, mew=1.5, zorder=6)
    handles, names = ax.get_legend_handles_labels()
    if count:
        keys = [
            Line2D([], [], ls="", marker="o", color="0.3", label="start (its trial's number)"),
            Line2D([], [], ls="", marker="x", mew=1.5, color="0.3", label="goal RVs' true poses"),
            Line2D([], [], color="0.3", label="solid: reached, dashed: failed"),
            Line2D(
                [],
                [],
                ls="",
                label=f"paths shifted sideways by up to {(count - 1) / 2.0 * shift:.2g} units",
            ),
        ]
        handles += keys
        names += [str(h.get_label()) for h in keys]
    ax.set_title(title or f"{world.name}: {len(paths)} navigation trials")
    if handles:
        fig.legend(handles, names, loc="outside lower center", ncols=3, fontsize="x-small")
    return fig


def _shifted(xy: NDArray[np.float64], offset: float) -> NDArray[np.float64]:
    """The path ``xy`` moved ``offset`` to its left, point by point (a point where the path
    does not move, a turn in place, keeps the shift of the point before it)."""
    if offset == 0.0 or len(xy) < 2:
        return xy
    tangent = np.gradient(xy, axis=0)
    norm = np.hypot(tangent[:, 0], tangent[:, 1])
    moving = norm > 1e-12
    if not moving.any():
        return xy
    index = np.maximum.accumulate(np.where(moving, np.arange(len(xy)), 0))
    index[: int(np.argmax(moving))] = int(np.argmax(moving))
    unit = tangent[index] / norm[index, None]
    return xy + offset * np.column_stack([-unit[:, 1], unit[:, 0]])


def trajectory_figure(
    trajectory: ArrayLike,
    *,
    reference_views: ArrayLike | None = None,
    neighbourhoods: ArrayLike | None = None,
    links: ArrayLike | None = None,
    title: str = "",
    frame: str = "reference",
    dpi: float = 100.0,
) -> Figure:
    """A recorded log's reference trajectory with the RVs coloured by neighbourhood.

    Args:
        trajectory: the reference poses, ``(n, 3)`` rows ``x, y, heading`` (metres).
        reference_views: the reference poses of the RVs, ``(m, 3)``, drawn as small arrows.
        neighbourhoods: the neighbourhood of each RV, coloured as in :func:`supervisor_figure`.
        links: the links, ``(k, 4)`` rows ``x0, y0, x1, y1`` from the exit's RV to the
            entrance's RV.
        title: the title.
        frame: what the poses are, for the labels: ``"reference"``, or ``"odometry"`` for a
            dead-reckoned trajectory (a log without reference poses).
        dpi: the figure's resolution, dots per inch.
    """
    track = np.asarray(trajectory, dtype=np.float64).reshape(-1, 3)
    fig, _ = _new_figure((7.0, 7.0), dpi)
    ax = fig.add_subplot()
    ax.plot(track[:, 0], track[:, 1], "-", color="#9a9a9a", linewidth=0.7, label=frame)
    known = track[np.isfinite(track).all(axis=1)]  # a partial reference has NaN rows
    span = float(np.ptp(known[:, :2], axis=0).max()) if len(known) else 1.0
    if links is not None:
        _draw_links(ax, links, 0.6)
    if reference_views is not None:
        _draw_reference_views(ax, reference_views, neighbourhoods, 0.012 * span, 0.003, 6.0)
        if neighbourhoods is not None:
            highest = int(np.asarray(neighbourhoods, dtype=np.int64).max(initial=0))
            _neighbourhood_colourbar(fig, ax, highest)
    ax.set_aspect("equal")
    ax.set_xlabel(f"x (m, {frame} frame)")
    ax.set_ylabel("y (m)")
    ax.set_title(title or f"{frame} trajectory, {len(track)} scans", fontsize="medium")
    return fig


ATLAS_DRAWN = 2000
"""The most neighbourhoods :func:`atlas_figure` draws (the largest ones, beyond that)."""
_LAYOUT_LIMIT = 500
"""networkx's spring layout of this many nodes or more needs scipy, which viewatlas does not
depend on; larger graphs are laid out on a grid instead."""


def _spring(graph: nx.Graph, weight: str | None = None) -> dict[int, NDArray[np.float64]]:
    """A seeded force-directed layout of ``graph`` centred on 0, its farthest node at 1."""
    nodes = list(graph.nodes)
    if len(nodes) < 2:
        return {n: np.zeros(2) for n in nodes}
    if len(nodes) < _LAYOUT_LIMIT:
        raw = nx.spring_layout(graph, weight=weight, seed=0)
        xy = np.array([raw[n] for n in nodes], dtype=np.float64)
    else:
        side = math.ceil(math.sqrt(len(nodes)))
        xy = np.array([(k % side, k // side) for k in range(len(nodes))], dtype=np.float64)
    xy -= xy.mean(axis=0)
    xy /= max(float(np.hypot(xy[:, 0], xy[:, 1]).max()), 1e-12)
    return dict(zip(nodes, xy, strict=True))


def _separated(centres: NDArray[np.float64], radii: NDArray[np.float64]) -> NDArray[np.float64]:
    """``centres`` moved apart until no two discs of ``radii`` overlap (a few relaxation
    rounds: each overlapping pair is pushed apart along the line joining it)."""
    xy = centres.copy()
    if len(xy) < 2:
        return xy
    fallback = np.random.default_rng(0).normal(size=(len(xy), len(xy), 2)) * 1e-3
    for _ in range(200):
        delta = xy[:, None, :] - xy[None, :, :]
        dist = np.hypot(delta[..., 0], delta[..., 1])
        need = 1.3 * (radii[:, None] + radii[None, :])
        np.fill_diagonal(need, 0.0)
        overlap = np.clip(need - dist, 0.0, None)
        if overlap.max() < 1e-6:
            break
        direction = np.where(
            dist[..., None] > 1e-9, delta / np.maximum(dist, 1e-9)[..., None], fallback
        )
        xy += 0.5 * (overlap[..., None] * direction).sum(axis=1)
    return xy


def grouped_layout(
    graph: nx.Graph, districts: Sequence[Sequence[int]]
) -> tuple[dict[int, NDArray[np.float64]], list[tuple[float, float, float]]]:
    """Positions for the nodes of ``graph`` in which each district is a disc of its own.

    The districts are laid out by a force-directed layout of the graph between them (weighted
    by the links joining two districts), their discs, of areas proportional to their sizes,
    pushed apart until none overlaps; each district's neighbourhoods are laid out inside its
    disc. Every layout is seeded, and no layout sees more than one district's nodes or the
    districts themselves, so the figure stays fast and readable at thousands of nodes.

    Returns:
        The position of each node, and each district's disc as ``(x, y, radius)``.
    """
    groups = [[n for n in d if n in graph] for d in districts]
    seen = {n for g in groups for n in g}
    groups += [[n] for n in graph.nodes if n not in seen]
    groups = [g for g in groups if g]
    owner = {n: k for k, g in enumerate(groups) for n in g}
    between = nx.Graph()
    between.add_nodes_from(range(len(groups)))
    for u, v in graph.edges:
        a, b = owner[u], owner[v]
        if a != b:
            w = between.get_edge_data(a, b, {"weight": 0})["weight"]
            between.add_edge(a, b, weight=w + 1)
    radii = np.sqrt(np.array([len(g) for g in groups], dtype=np.float64))
    layout = _spring(between, "weight")
    centres = np.array([layout[k] for k in range(len(groups))]).reshape(-1, 2)
    centres = _separated(centres * 2.0 * math.sqrt(float(radii.sum())), radii)
    positions: dict[int, NDArray[np.float64]] = {}
    for k, g in enumerate(groups):
        inner = _spring(graph.subgraph(g))
        for n in g:
            positions[n] = centres[k] + 0.85 * radii[k] * inner[n]
    discs = [(float(x), float(y), float(r)) for (x, y), r in zip(centres, radii, strict=True)]
    return positions, discs


def _draw_atlas_links(
    ax: Axes,
    graph: nx.DiGraph,
    xy: Mapping[int, NDArray[np.float64]],
    width: float,
    radius: Mapping[int, float],
) -> None:
    """The links: a plain line for a pair linked both ways, an arrow from exit to entrance for
    a one-way link, its head at the rim of the entrance's disc (``radius``, in points)."""
    both, one_way = [], []
    for u, v in graph.edges:
        if graph.has_edge(v, u):
            if u < v:
                both.append((tuple(xy[u]), tuple(xy[v])))
        else:
            one_way.append((tuple(xy[u]), tuple(xy[v])))
    ax.add_collection(LineCollection(both, colors="#777777", linewidths=width, zorder=2))
    if len(one_way) <= 600:
        for u, v in graph.edges:
            if graph.has_edge(v, u):
                continue
            ax.annotate(
                "",
                xy=tuple(xy[v]),
                xytext=tuple(xy[u]),
                arrowprops={
                    "arrowstyle": "-|>",
                    "color": "#444444",
                    "lw": width,
                    "shrinkA": radius.get(u, 2.0),
                    "shrinkB": radius.get(v, 2.0) + 0.5,
                },
                zorder=2,
            )
    else:
        ax.add_collection(LineCollection(one_way, colors="#444444", linewidths=width, zorder=2))


def _draw_atlas_nodes(
    ax: Axes,
    nodes: Sequence[int],
    xy: NDArray[np.float64],
    sizes: Mapping[int, int],
    highest: int,
    per_view: float,
) -> None:
    """The neighbourhoods as discs of area ``per_view`` points squared per RV, coloured by
    id, a readable subset labelled with their ids."""
    counts = np.array([sizes.get(n, 1) for n in nodes], dtype=np.float64)
    ax.scatter(
        xy[:, 0],
        xy[:, 1],
        s=per_view * counts,
        c=neighbourhood_colours(nodes, highest),
        edgecolors="#222222",
        linewidths=0.3,
        zorder=3,
    )
    _label_neighbourhoods(ax, xy, nodes, counts, float(np.ptp(xy, axis=0).max()) or 1.0)


def atlas_figure(
    graph: nx.DiGraph,
    sizes: Mapping[int, int],
    *,
    districts: Sequence[Sequence[int]] | None = None,
    positions: Mapping[int, ArrayLike] | None = None,
    trajectory: ArrayLike | None = None,
    frame: str = "true",
    title: str = "",
    dpi: float = 100.0,
) -> Figure:
    """``atlas.png``: the atlas as the robot knows it, and where it lies when a truth exists.

    Neighbourhoods are discs whose area is proportional to their number of RVs (the legend
    gives the scale), coloured by id as in :func:`supervisor_figure` (the colour bar);
    links are lines (an arrow from exit to entrance when one-way). The abstract panel groups
    the neighbourhoods by district (:func:`grouped_layout`): the atlas has no coordinates,
    so its layout is a seeded force-directed one, made district by district. With
    ``positions`` a first panel draws each neighbourhood where its RVs were read. The ids of
    a readable subset of the neighbourhoods are written beside them, the largest first
    (:func:`readable_subset`), and so are the names of the districts. An atlas of more than
    :data:`ATLAS_DRAWN` neighbourhoods is drawn by its largest ones, as the title says.

    Args:
        graph: the neighbourhood graph (nodes: neighbourhood ids; edges: links).
        sizes: each neighbourhood's number of RVs.
        districts: the districts, as lists of neighbourhood ids (the model's geography);
            by default grouped here with Louvain communities (seeded).
        positions: the mean true position of each neighbourhood's RVs.
        trajectory: the path driven, ``(n, 2)`` or ``(n, 3)``, drawn faintly under
            ``positions``.
        frame: what ``positions`` are, for the panel's title: ``"true"``, ``"reference"`` or
            ``"odometry"``.
        title: the figure's title.
        dpi: the figure's resolution, dots per inch.
    """
    total = graph.number_of_nodes()
    heading = title or f"ATLAS: {total} neighbourhoods, {graph.number_of_edges()} links"
    if total > ATLAS_DRAWN:
        largest = sorted(graph.nodes, key=lambda n: (-sizes.get(n, 1), n))[:ATLAS_DRAWN]
        graph = nx.DiGraph(graph.subgraph(largest))
        heading += f" (the {ATLAS_DRAWN} largest of {total} neighbourhoods)"
    nodes = sorted(graph.nodes)
    placed = [n for n in nodes if positions is not None and n in positions]
    fig, _ = _new_figure((12.5, 7.0) if placed else (7.0, 7.5), dpi)
    fig.suptitle(heading)
    panels = fig.subplots(1, 2) if placed else [fig.add_subplot()]
    abstract = panels[-1]
    highest = max(nodes, default=0)
    views = sum(sizes.get(n, 1) for n in nodes)
    per_view = float(np.clip(4000.0 / max(views, 1), 2.0, 40.0))
    radius = {n: 0.5 * math.sqrt(per_view * sizes.get(n, 1)) for n in nodes}  # points
    if placed and positions is not None:
        ax = panels[0]
        if trajectory is not None:
            track = np.asarray(trajectory, dtype=np.float64)
            ax.plot(track[:, 0], track[:, 1], "-", color="#c8c8c8", lw=0.6, zorder=1)
        where = {n: np.asarray(positions[n], dtype=np.float64)[:2] for n in placed}
        _draw_atlas_links(ax, nx.DiGraph(graph.subgraph(placed)), where, 0.6, radius)
        _draw_atlas_nodes(
            ax, placed, np.array([where[n] for n in placed]), sizes, highest, per_view
        )
        ax.set_aspect("equal")
        ax.set_xlabel(f"x ({frame} frame)")
        ax.set_ylabel("y")
        ax.set_title(
            f"where it lies: each neighbourhood at the mean {frame} pose of its RVs",
            fontsize="medium",
        )
    if nodes:
        groups = districts if districts is not None else _louvain(graph)
        layout, discs = grouped_layout(graph.to_undirected(), groups)
        for x, y, r in discs:
            abstract.add_patch(Circle((x, y), 1.1 * r, color="#eeeeee", zorder=0))
        _label_districts(abstract, discs[: len(groups)])
        _draw_atlas_links(abstract, graph, layout, 0.6, radius)
        _draw_atlas_nodes(
            abstract, nodes, np.array([layout[n] for n in nodes]), sizes, highest, per_view
        )
        abstract.autoscale_view()
    abstract.set_aspect("equal")
    abstract.set_axis_off()
    abstract.set_title(
        "as the robot knows it: grouped by district (grey discs), no coordinates", fontsize="medium"
    )
    _neighbourhood_colourbar(fig, list(panels), highest)
    fig.legend(
        handles=_atlas_keys(nodes, sizes, per_view),
        loc="outside lower center",
        ncols=6,
        fontsize="small",
    )
    return fig


def _label_districts(ax: Axes, discs: Sequence[tuple[float, float, float]]) -> None:
    """Name a readable subset of the districts (``district-k``, as the model's geography
    and ``viewatlas route`` call them) above their discs, the largest first."""
    if not discs:
        return
    tops = np.array([(x, y + 1.1 * r) for x, y, r in discs])
    extent = np.array([(x - r, y - r, x + r, y + r) for x, y, r in discs])
    span = float(max(np.ptp(extent[:, [0, 2]]), np.ptp(extent[:, [1, 3]]))) or 1.0
    gap = (2.3 * LABEL_GAP[0] * span, 1.2 * LABEL_GAP[1] * span)
    for k in readable_subset(tops, [r for _, _, r in discs], gap):
        ax.annotate(
            f"district-{k + 1}",
            (float(tops[k, 0]), float(tops[k, 1])),
            ha="center",
            va="bottom",
            fontsize=7,
            color="#555555",
            zorder=1,
        )


def _louvain(graph: nx.DiGraph) -> list[list[int]]:
    """Districts when none are given: Louvain communities of the undirected graph, seeded."""
    communities = nx.community.louvain_communities(graph.to_undirected(), seed=0)
    return sorted((sorted(c) for c in communities), key=lambda c: c[0])


def _atlas_keys(nodes: Sequence[int], sizes: Mapping[int, int], per_view: float) -> list[Line2D]:
    """The legend of :func:`atlas_figure`: the discs' scale and the two kinds of links."""
    counts = sorted({sizes.get(n, 1) for n in nodes}) or [1]
    shown = sorted({counts[0], counts[len(counts) // 2], counts[-1]})
    keys = [
        Line2D(
            [],
            [],
            ls="",
            marker="o",
            markersize=math.sqrt(per_view * c),
            color="0.6",
            markeredgecolor="#222222",
            markeredgewidth=0.3,
            label=f"{c} RV" + ("" if c == 1 else "s"),
        )
        for c in shown
    ]
    keys.append(Line2D([], [], color="#777777", label="link both ways"))
    keys.append(Line2D([], [], color="#444444", marker=">", label="one-way link: exit to entrance"))
    return keys


SINGULAR_POINTS = {
    STEP_UP: ("^", "step up"),
    STEP_DOWN: ("v", "step down"),
    ANGLE_TOWARD: ("s", "angle toward the robot"),
    ANGLE_OUTWARD: ("D", "angle outward"),
}
"""How :func:`range_figure` marks each letter of the default alphabet (marker, name); any
other letter is a circle."""


def range_figure(
    view: View, *, code: Code | None = None, title: str = "", dpi: float = 100.0
) -> Figure:
    """The range image: range against bearing, like the paper's Fig. 1c.

    The bearing axis runs from the robot's left (positive bearings) to its right, as the
    robot's camera would see the same scene. No-return beams are marked with crosses at the
    max range. With ``code``, the singular points the encoder found are marked at their
    bearing and range with their letters (:data:`SINGULAR_POINTS`), and the code's string is
    in the title.

    Args:
        view: the view to draw.
        code: the view's code, as the run's view encoder made it.
        title: the start of the figure's title (the beam count and the compass reading
            follow it); empty gives "range image".
        dpi: the figure's resolution, dots per inch.

    Returns:
        The figure, on an Agg canvas.
    """
    fig, _ = _new_figure((7.0, 3.5), dpi)
    ax = fig.add_subplot()
    degrees = np.degrees(view.bearings)
    returned = view.returns
    shown = np.where(returned, view.ranges, np.nan)
    ax.plot(degrees, shown, "-", color=BEAM_COLOUR, linewidth=1.0)
    ax.plot(
        degrees[returned],
        view.ranges[returned],
        ".",
        color=BEAM_COLOUR,
        markersize=3.0,
        label="range",
    )
    if not returned.all():
        misses = degrees[~returned]
        ax.plot(
            misses,
            np.full(misses.shape, view.max_range),
            "x",
            color="#7f7f7f",
            markersize=4.0,
            label="no return",
        )
    ax.set_xlim(float(degrees.max()), float(degrees.min()))
    ax.set_ylim(0.0, 1.05 * view.max_range)
    ax.set_xlabel("bearing (degrees, positive to the robot's left)")
    ax.set_ylabel("range (world units)")
    compass = "" if view.compass is None else f", compass {math.degrees(view.compass):.1f}°"
    heading = f"{title or 'range image'}: {view.beams} beams{compass}"
    if code is not None:
        _draw_singular_points(ax, code, view.max_range)
        letters = code.symbols if len(code) <= 48 else f"{code.symbols[:45]}..."
        heading += f"\ncode in scan order, right to left here: {letters or '(no singular point)'}"
    ax.set_title(heading, fontsize="medium")
    ax.grid(True, linewidth=0.3)
    ax.legend(loc="best", fontsize="small", framealpha=0.8)
    return fig


def _draw_singular_points(ax: Axes, code: Code, max_range: float) -> None:
    """The singular points of ``code`` at their bearing and range, each with its letter;
    letters closer than a few degrees are stacked, so that none hides another."""
    degrees = np.degrees(np.asarray(code.bearings, dtype=np.float64))
    ranges = np.minimum(np.asarray(code.ranges, dtype=np.float64), max_range)
    order = {c: k for k, c in enumerate(SINGULAR_POINTS)}
    for letter in sorted(set(code.symbols), key=lambda c: (order.get(c, len(order)), c)):
        marker, name = SINGULAR_POINTS.get(letter, ("o", "singular point"))
        at = np.array([c == letter for c in code.symbols])
        ax.plot(
            degrees[at],
            ranges[at],
            ls="",
            marker=marker,
            markersize=6,
            markerfacecolor="white",
            markeredgecolor="#111111",
            markeredgewidth=1.2,
            zorder=5,
            label=f"{letter}: {name}",
        )
    spread = max(0.03 * math.degrees(code.fov), 3.0)
    last, level = -math.inf, 0
    for letter, bearing, r in zip(code.symbols, degrees.tolist(), ranges.tolist(), strict=True):
        level = level + 1 if abs(bearing - last) < spread else 0
        last = bearing
        ax.annotate(
            letter,
            (bearing, r),
            xytext=(0, 7 + 9 * (level % 3)),
            textcoords="offset points",
            ha="center",
            fontsize=8,
            fontweight="bold",
            zorder=6,
            path_effects=_HALO,
        )


def save_figure(fig: Figure, path: Path | str) -> Path:
    """Write ``fig`` as a PNG to ``path`` atomically, at the figure's dpi.

    Args:
        fig: the figure.
        path: the PNG file to write; its folder is created when missing.

    Returns:
        The path written.
    """
    target = Path(path)
    with atomic_path(target) as tmp:
        FigureCanvasAgg(fig)  # the Agg canvas, whatever canvas the figure had
        # The constrained layout settles in its second pass (a legend outside the axes moves
        # them): run one first, so that the file and any later drawing agree.
        engine = fig.get_layout_engine()
        if engine is not None:
            engine.execute(fig)
        fig.savefig(tmp, format="png", dpi=fig.dpi)
    return target


def statistics_figure(
    statistics: LapStatistics, *, block_scans: int | None = None, dpi: float = 100.0
) -> Figure:
    """The paper's Fig. 3 (``stats.png``): the five statistics of learning against the number
    of full revolutions, or, for a recorded log, against the scans read.

    Views, introduced, merged and active neighbourhoods share the left axis; commands,
    much larger, are on the right axis (the legend says so). A partial last lap is
    labelled as such; a dotted line marks the lap after which the active neighbourhoods are
    stable (:meth:`~viewatlas.learning.statistics.LapStatistics.stabilized_at_lap`).

    Args:
        statistics: the rows to plot.
        block_scans: a replay's rows are blocks of this many scans, not laps: the x axis is
            then the number of scans read at the end of each row (its commands plus the
            first scan).
        dpi: the figure's resolution, dots per inch.

    Returns:
        The figure, on an Agg canvas (no display, no pyplot).
    """
    fig = Figure(figsize=(7.5, 5.0), dpi=dpi, layout="constrained")
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    if block_scans is None:
        ax.set_title("Statistics of learning per lap (the paper's Fig. 3)")
        ax.set_xlabel("full revolutions (laps)")
    else:
        ax.set_title(f"Statistics of learning every {block_scans} scans (the paper's Fig. 3)")
        ax.set_xlabel(f"scans read (a point every {block_scans} scans, and at the end)")
    ax.set_ylabel("views, neighbourhoods")
    rows = statistics.rows
    if not rows:
        ax.text(0.5, 0.5, "no lap recorded", transform=ax.transAxes, ha="center")
        return fig
    laps = [r.lap if block_scans is None else r.commands + 1 for r in rows]
    curves = (
        ("views", "views in VIEWS", "tab:blue", "o"),
        ("introduced", "neighbourhoods introduced", "tab:orange", "s"),
        ("merged", "neighbourhoods merged", "tab:red", "v"),
        ("active", "active neighbourhoods", "tab:green", "D"),
    )
    handles = []
    for name, label, colour, marker in curves:
        values = [getattr(r, name) for r in rows]
        (line,) = ax.plot(laps, values, color=colour, marker=marker, ms=4, label=label)
        handles.append(line)
    right = ax.twinx()
    right.set_ylabel("commands")
    (line,) = right.plot(
        laps,
        [r.commands for r in rows],
        color="0.35",
        ls="--",
        marker=".",
        label="commands (right axis)",
    )
    handles.append(line)
    right.set_ylim(bottom=0)
    ax.set_ylim(bottom=0)
    if block_scans is None:
        ax.set_xticks(laps, [f"{r.lap}\n(partial)" if r.partial else str(r.lap) for r in rows])
    else:
        ax.set_xlim(left=0)
    stable = statistics.stabilized_at_lap()
    if stable is not None and len(statistics.complete_rows) > 1:
        at = next((x for x, r in zip(laps, rows, strict=True) if r.lap == stable), stable)
        what = f"lap {stable}" if block_scans is None else f"{at} scans"
        handles.append(ax.axvline(at, color="k", ls=":", lw=1, label=f"active stable after {what}"))
    ax.grid(True, alpha=0.3)
    fig.legend(handles=handles, loc="outside lower center", ncols=3, fontsize="small")
    return fig


def sweep_figure(
    rows: Sequence[Mapping[str, object]],
    metrics: Sequence[str],
    configuration: Sequence[str],
    *,
    pooled: str | None = None,
    title: str = "",
    dpi: float = 100.0,
) -> Figure:
    """``sweep.png``: one panel per metric, the configurations side by side, every cell shown.

    Args:
        rows: one mapping per finished cell (a row of ``results.csv``).
        metrics: the metrics to show, one panel each; a cell without a number for a metric is
            left out of that panel.
        configuration: the keys of a row whose values name its configuration (``grid``,
            ``driver``); the cells of one configuration differ by seed, and by ``pooled``.
        pooled: the key of a row whose value the configurations are pooled over (``world``,
            ``log`` or ``model``), told apart by the dots' shapes when there are few.
        title: the figure's title.
        dpi: the figure's resolution.

    Every cell is a dot, coloured by its seed and spread sideways so that equal values stay
    apart; a bar marks each configuration's mean.

    Returns:
        The figure, on an Agg canvas (no display, no pyplot).
    """
    columns = min(3, max(1, len(metrics)))
    lines = max(1, math.ceil(len(metrics) / columns))
    fig, _ = _new_figure((4.2 * columns, 3.4 * lines + 0.6), dpi)
    fig.suptitle(title)

    def label_of(row: Mapping[str, object]) -> str:
        return " / ".join(str(row.get(k, "")) for k in configuration) or "all"

    labels = list(dict.fromkeys(label_of(r) for r in rows))
    seeds = sorted({str(r.get("seed", "")) for r in rows}, key=lambda s: (len(s), s))
    places = list(dict.fromkeys(str(r.get(pooled, "")) for r in rows)) if pooled else [""]
    shapes = "os^Dv<>PX*" if len(places) <= 10 else "o" * len(places)
    palette = mpl.colormaps["tab10"]
    if not metrics:
        ax = fig.add_subplot()
        ax.text(0.5, 0.5, "no finished cell to show", transform=ax.transAxes, ha="center")
        ax.set_axis_off()
        return fig
    for k, metric in enumerate(metrics):
        ax = fig.add_subplot(lines, columns, k + 1)
        ax.set_title(metric.replace("_", " "))
        shown = 0
        for x, label in enumerate(labels):
            values: list[float] = []
            for j, row in enumerate(r for r in rows if label_of(r) == label):
                value = row.get(metric)
                if isinstance(value, bool) or not isinstance(value, int | float):
                    continue
                if not math.isfinite(value):
                    continue
                values.append(float(value))
                colour = palette(seeds.index(str(row.get("seed", ""))) % 10)
                shape = shapes[places.index(str(row.get(pooled, ""))) if pooled else 0]
                offset = 0.5 * (((j * 0.618) % 1.0) - 0.5)
                ax.plot(x + offset, value, shape, ms=4, alpha=0.8, color=colour)
            if values:
                mean = sum(values) / len(values)
                ax.plot([x - 0.3, x + 0.3], [mean, mean], color="0.2", lw=2)
                shown += len(values)
        if not shown:
            ax.text(0.5, 0.5, "no cell has a value", transform=ax.transAxes, ha="center")
        ax.set_xticks(range(len(labels)), labels, rotation=20 if len(labels) > 3 else 0)
        ax.set_xlim(-0.6, len(labels) - 0.4)
        ax.grid(axis="y", alpha=0.3)
    handles = [
        mpl.lines.Line2D([], [], ls="", marker="o", color=palette(i % 10), label=f"seed {s}")
        for i, s in enumerate(seeds)
        if s
    ]
    if pooled and len(places) <= 10:
        handles += [
            mpl.lines.Line2D([], [], ls="", marker=shapes[i], color="0.4", label=place)
            for i, place in enumerate(places)
        ]
    if handles:
        fig.legend(handles=handles, loc="outside lower center", ncols=min(8, len(handles)))
    return fig


__all__ = [
    "beam_ends",
    "range_figure",
    "robot_marker",
    "save_figure",
    "statistics_figure",
    "supervisor_figure",
    "sweep_figure",
]
