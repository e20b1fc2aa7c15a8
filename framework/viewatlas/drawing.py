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
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.collections import LineCollection
from matplotlib.figure import Figure
from matplotlib.patches import Polygon, Rectangle
from numpy.typing import ArrayLike, NDArray

from viewatlas.core.atomic import atomic_path
from viewatlas.core.contracts import View
from viewatlas.world.colours import obstacle_colours
from viewatlas.world.pose import Pose
from viewatlas.world.world import Route, World

if TYPE_CHECKING:
    from viewatlas.learning.statistics import LapStatistics

ROBOT_COLOUR = "#111111"
"""The robot's dark triangle."""
WALL_COLOUR = "#333333"
ROUTE_COLOUR = "#555555"
TRAJECTORY_COLOUR = "#1f5fbf"
BEAM_COLOUR = "#d62728"
NO_RETURN_COLOUR = "#f4b6b6"


def _new_figure(size: tuple[float, float], dpi: float) -> tuple[Figure, FigureCanvasAgg]:
    fig = Figure(figsize=size, dpi=dpi, layout="constrained")
    return fig, FigureCanvasAgg(fig)


def robot_triangle(pose: Pose, length: float) -> NDArray[np.float64]:
    """The three corners of the robot's triangle: the tip points along the heading.

    Args:
        pose: where the robot is.
        length: the distance from the centre to the tip, world units.

    >>> robot_triangle(Pose(0.0, 0.0, 0.0), 1.0)[0].round(6).tolist()
    [1.0, 0.0]
    """
    angles = pose.heading + np.radians([0.0, 140.0, -140.0])
    scale = np.array([1.0, 0.7, 0.7]) * length
    return np.column_stack([pose.x + scale * np.cos(angles), pose.y + scale * np.sin(angles)])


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
    """The RVs' poses as arrows of length ``arrow``, coloured by neighbourhood."""
    rv = np.asarray(reference_views, dtype=np.float64).reshape(-1, 3)
    groups = (
        np.zeros(len(rv), dtype=np.int64)
        if neighbourhoods is None
        else np.asarray(neighbourhoods, dtype=np.int64)
    )
    colours = group_colours(groups)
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
    ax.scatter(rv[:, 0], rv[:, 1], s=dot, c=colours, zorder=5)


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
    triangle at ``pose``.

    Args:
        world: the world to draw.
        pose: the robot's true pose.
        view: a view sensed at ``pose``, whose beams are drawn; ``None`` draws no beams.
        trajectory: the robot's path as an ``(n, 2)`` or ``(n, 3)`` array of positions (a
            third column, the heading, is ignored).
        routes: the routes to draw: ``True`` the world's, ``False`` none, or these (the
            coverage driver's tour, say).
        reference_views: the true poses of the RVs, ``(n, 3)``, drawn as small arrows.
        neighbourhoods: the neighbourhood of each RV, coloured alike (:func:`group_colours`).
        links: the links between neighbourhoods, as ``(m, 4)`` rows ``x0, y0, x1, y1`` from the
            exit's RV to the entrance's RV.
        dpi: the figure's resolution, dots per inch.

    Returns:
        The figure, on an Agg canvas.

    Raises:
        ValueError: ``trajectory`` is not an ``(n, 2)`` or ``(n, 3)`` array.
    """
    size = float(world.size)
    fig, _ = _new_figure((6.0, 6.0), dpi)
    ax = fig.add_subplot()
    drawn = tuple(world.routes if routes is True else routes or ())
    _draw_world(ax, world, routes=drawn)
    if trajectory is not None:
        track = np.asarray(trajectory, dtype=np.float64)
        if track.ndim != 2 or track.shape[1] not in (2, 3):
            raise ValueError(
                f"trajectory must be an (n, 2) or (n, 3) array of positions, not {track.shape}"
            )
        ax.plot(
            track[:, 0],
            track[:, 1],
            "-",
            color=TRAJECTORY_COLOUR,
            linewidth=1.2,
            label="trajectory",
        )
    if links is not None:
        _draw_links(ax, links, 0.8)
    if reference_views is not None:
        _draw_reference_views(ax, reference_views, neighbourhoods, 0.015 * size, 0.004, 9.0)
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
                )
            )
            ax.plot(hits[:, 0], hits[:, 1], ".", color=BEAM_COLOUR, markersize=2.0, zorder=4)
    length = max(2.0 * world.robot.radius, 0.03 * size)
    ax.add_patch(
        Polygon(
            robot_triangle(pose, length),
            closed=True,
            facecolor=ROBOT_COLOUR,
            edgecolor=ROBOT_COLOUR,
            zorder=5,
        )
    )
    ax.set_title(
        f"{world.name}: robot at ({pose.x:.1f}, {pose.y:.1f}), heading {pose.heading_deg:.1f}°"
    )
    if drawn or trajectory is not None:
        ax.legend(loc="upper right", fontsize="small", framealpha=0.8)
    return fig


def routes_figure(
    world: World,
    paths: Sequence[NDArray[np.float64]],
    goals: Sequence[NDArray[np.float64]],
    successes: Sequence[bool],
    *,
    title: str = "",
    dpi: float = 100.0,
) -> Figure:
    """Navigation trials over the world: each driven path (green when the trial succeeded,
    red when not) from its start (a circle) to its goal RVs' true poses (crosses)."""
    fig, _ = _new_figure((6.0, 6.0), dpi)
    ax = fig.add_subplot()
    _draw_world(ax, world, routes=())
    for path, goal, ok in zip(paths, goals, successes, strict=True):
        colour = "#2ca02c" if ok else "#d62728"
        track = np.asarray(path, dtype=np.float64).reshape(-1, 3)
        ax.plot(track[:, 0], track[:, 1], "-", color=colour, linewidth=1.0, alpha=0.8)
        ax.plot(track[:1, 0], track[:1, 1], "o", color=colour, markersize=4.0)
        g = np.asarray(goal, dtype=np.float64).reshape(-1, 3)
        ax.plot(g[:, 0], g[:, 1], "x", color=colour, markersize=5.0)
    ax.set_title(title or f"{world.name}: {len(paths)} navigation trials")
    return fig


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
    ax.set_aspect("equal")
    ax.set_xlabel(f"x (m, {frame} frame)")
    ax.set_ylabel("y (m)")
    ax.set_title(title or f"{frame} trajectory, {len(track)} scans", fontsize="medium")
    return fig


def group_colours(groups: ArrayLike) -> NDArray[np.float64]:
    """An RGBA colour per group id (a neighbourhood): the same id, the same colour."""
    ids = np.asarray(groups, dtype=np.int64)
    palette = mpl.colormaps["tab20"]
    golden = (ids * 7) % 20  # neighbouring ids get distant colours
    return np.asarray(palette(golden), dtype=np.float64).reshape(-1, 4)


ATLAS_DRAWN = 400
"""The most neighbourhoods :func:`atlas_figure` draws."""


def atlas_figure(
    graph: nx.DiGraph, sizes: Mapping[int, int], *, title: str = "", dpi: float = 100.0
) -> Figure:
    """The atlas as the robot knows it: neighbourhoods as nodes (area by their number of
    RVs, coloured as in :func:`supervisor_figure`), links as arrows from exit to entrance.

    The layout is a force-directed one (seeded): the atlas has no coordinates. An atlas of
    more than :data:`ATLAS_DRAWN` neighbourhoods (a recorded log's, say) is drawn by its
    largest ones, as the title says: beyond that a drawing is unreadable, and networkx's
    layout of a large graph needs scipy, which viewatlas does not depend on.
    """
    fig, _ = _new_figure((6.0, 6.0), dpi)
    ax = fig.add_subplot()
    total = graph.number_of_nodes()
    if total > ATLAS_DRAWN:
        largest = sorted(graph.nodes, key=lambda n: (-sizes.get(n, 1), n))[:ATLAS_DRAWN]
        graph = graph.subgraph(largest)
        title = f"{title or 'ATLAS'} (the {ATLAS_DRAWN} largest of {total} neighbourhoods)"
    nodes = sorted(graph.nodes)
    if nodes:
        layout = nx.spring_layout(graph.to_undirected(), seed=0)
        xy = np.array([layout[n] for n in nodes]).reshape(-1, 2)
        for u, v in graph.edges:
            ax.annotate(
                "",
                xy=layout[v],
                xytext=layout[u],
                arrowprops={"arrowstyle": "->", "color": "#444444", "linewidth": 0.8},
            )
        area = np.array([20.0 + 12.0 * sizes.get(n, 1) for n in nodes])
        ax.scatter(xy[:, 0], xy[:, 1], s=area, c=group_colours(nodes), zorder=3)
        for n, (x, y) in zip(nodes, xy, strict=True):
            ax.annotate(str(n), (x, y), ha="center", va="center", fontsize=7, zorder=4)
    ax.set_axis_off()
    ax.set_title(title or f"ATLAS: {len(nodes)} neighbourhoods, {graph.number_of_edges()} links")
    return fig


def range_figure(view: View, *, title: str = "", dpi: float = 100.0) -> Figure:
    """The range image: range against bearing, like the paper's Fig. 1c.

    The bearing axis runs from the robot's left (positive bearings) to its right, as the
    robot's camera would see the same scene. No-return beams are marked with crosses at the
    max range.

    Args:
        view: the view to draw.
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
    ax.set_title(f"{title or 'range image'}: {view.beams} beams{compass}")
    ax.grid(True, linewidth=0.3)
    ax.legend(loc="best", fontsize="small", framealpha=0.8)
    return fig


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
        fig.savefig(tmp, format="png", dpi=fig.dpi)
    return target


def statistics_figure(statistics: LapStatistics, *, dpi: float = 100.0) -> Figure:
    """The paper's Fig. 3 (``stats.png``): the five statistics of learning against the number
    of full revolutions.

    Views, introduced, merged and active neighbourhoods share the left axis; commands,
    much larger, are on the right axis (the legend says so). A partial last lap is
    labelled as such; a dotted line marks the lap after which the active neighbourhoods are
    stable (:meth:`~viewatlas.learning.statistics.LapStatistics.stabilized_at_lap`).

    Returns:
        The figure, on an Agg canvas (no display, no pyplot).
    """
    fig = Figure(figsize=(7.5, 5.0), dpi=dpi, layout="constrained")
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    ax.set_title("Statistics of learning per lap (the paper's Fig. 3)")
    ax.set_xlabel("full revolutions (laps)")
    ax.set_ylabel("views, neighbourhoods")
    rows = statistics.rows
    if not rows:
        ax.text(0.5, 0.5, "no lap recorded", transform=ax.transAxes, ha="center")
        return fig
    laps = [r.lap for r in rows]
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
    ax.set_xticks(laps, [f"{r.lap}\n(partial)" if r.partial else str(r.lap) for r in rows])
    stable = statistics.stabilized_at_lap()
    if stable is not None and len(statistics.complete_rows) > 1:
        handles.append(
            ax.axvline(stable, color="k", ls=":", lw=1, label=f"active stable after lap {stable}")
        )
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
    "robot_triangle",
    "save_figure",
    "statistics_figure",
    "supervisor_figure",
    "sweep_figure",
]
