"""Shortest collision-free path lengths in a world, for the SPL of navigation (simulator side).

The shortest path of a disc among polygons bends only at the obstacles' corners, so the
lengths come from a visibility graph: its nodes are the corners of the obstacles and of the
walls, pushed out of the obstacle by a little more than the robot's radius; two nodes are
joined when the straight segment between them keeps the robot's disc clear of every edge
(open3d's distance query on points sampled along it, in one batch). networkx's Dijkstra gives
the lengths.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import networkx as nx
import numpy as np
from numpy.typing import NDArray

from viewatlas.world.scene import WorldScene
from viewatlas.world.world import World

_PUSH = 1.05
"""Corners are pushed out by this times the robot's radius."""


class FreeSpace:
    """The visibility graph of a world for a robot of its radius.

    Args:
        world: the world.
        scene: its scene (built when ``None``).
    """

    def __init__(self, world: World, scene: WorldScene | None = None) -> None:
        self.world = world
        self.scene = scene or WorldScene(world)
        self.radius = world.robot.radius
        corners = [
            _pushed(polygon, self.radius * _PUSH, outward=True) for polygon in world.obstacles
        ]
        size = world.size
        frame = np.array([[0.0, 0.0], [size, 0.0], [size, size], [0.0, size]])
        corners.append(_pushed(frame, self.radius * _PUSH, outward=False))
        points = np.concatenate(corners) if corners else np.empty((0, 2))
        inside = (points > 0.0).all(axis=1) & (points < size).all(axis=1)
        points = points[inside]
        points = points[self.scene.clearance(points) >= self.radius]
        self.nodes = points
        self.graph = nx.Graph()
        self.graph.add_nodes_from(range(len(points)))
        i, j = np.triu_indices(len(points), k=1)
        clear = self._clear(points[i], points[j])
        lengths = np.hypot(*(points[j] - points[i]).T)
        self.graph.add_weighted_edges_from(
            zip(i[clear].tolist(), j[clear].tolist(), lengths[clear].tolist(), strict=True)
        )

    def _clear(self, a: NDArray[np.float64], b: NDArray[np.float64]) -> NDArray[np.bool_]:
        """Whether the robot's disc moves clear of every edge along each segment ``a -> b``."""
        if not len(a):
            return np.zeros(0, dtype=np.bool_)
        spacing = self.radius * 0.5
        lengths = np.hypot(*(b - a).T)
        counts = np.maximum(2, np.ceil(lengths / spacing).astype(np.int64) + 1)
        owner = np.repeat(np.arange(len(a)), counts)
        starts = np.cumsum(counts) - counts
        t = (np.arange(int(counts.sum())) - starts[owner]) / (counts[owner] - 1)
        samples = a[owner] + t[:, None] * (b - a)[owner]
        clearance = self.scene.clearance(samples)
        worst = np.full(len(a), np.inf)
        np.minimum.at(worst, owner, clearance)
        result: NDArray[np.bool_] = worst >= self.radius * 0.999
        return result

    def shortest(self, start: Sequence[float], goals: NDArray[np.float64]) -> float:
        """The length of the shortest collision-free path from ``start`` to the nearest of
        ``goals`` (``(k, 2)`` positions); ``inf`` when none is reachable."""
        goals = np.asarray(goals, dtype=np.float64).reshape(-1, 2)
        origin = np.asarray(start, dtype=np.float64)[:2]
        graph = self.graph.copy()
        n = len(self.nodes)
        src, sink = "start", "goal"
        others = np.concatenate([self.nodes, goals])
        clear = self._clear(np.repeat(origin[None, :], len(others), axis=0), others)
        lengths = np.hypot(*(others - origin).T)
        for k in np.flatnonzero(clear).tolist():
            node = k if k < n else ("goal", k - n)
            graph.add_edge(src, node, weight=float(lengths[k]))
        for g, goal in enumerate(goals):
            graph.add_edge(("goal", g), sink, weight=0.0)
            clear = self._clear(np.repeat(goal[None, :], n, axis=0), self.nodes)
            to_nodes = np.hypot(*(self.nodes - goal).T)
            for k in np.flatnonzero(clear).tolist():
                graph.add_edge(("goal", g), k, weight=float(to_nodes[k]))
        try:
            return float(nx.dijkstra_path_length(graph, src, sink))
        except nx.NetworkXNoPath:
            return math.inf


def _pushed(polygon: NDArray[np.float64], distance: float, *, outward: bool) -> NDArray[np.float64]:
    """Each corner of ``polygon`` moved ``distance`` along its bisector, out of the polygon
    (``outward``) or into it."""
    p = np.asarray(polygon, dtype=np.float64)
    before = p - np.roll(p, 1, axis=0)
    after = np.roll(p, -1, axis=0) - p
    area = 0.5 * float(np.sum(p[:, 0] * np.roll(p[:, 1], -1) - np.roll(p[:, 0], -1) * p[:, 1]))
    sign = 1.0 if area > 0 else -1.0  # counter-clockwise polygons have the inside on the left

    def normal(d: NDArray[np.float64]) -> NDArray[np.float64]:
        n = np.column_stack([d[:, 1], -d[:, 0]]) * sign  # the outward normal
        return n / np.maximum(np.hypot(n[:, 0], n[:, 1]), 1e-12)[:, None]

    bisector = normal(before) + normal(after)
    norm = np.maximum(np.hypot(bisector[:, 0], bisector[:, 1]), 1e-12)
    direction = bisector / norm[:, None]
    # Push far enough that both faces are ``distance`` away (limited at very sharp corners).
    cos_half = np.clip(norm / 2.0, 0.25, 1.0)
    step = distance / cos_half
    return p + (1.0 if outward else -1.0) * direction * step[:, None]
