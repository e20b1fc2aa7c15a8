"""The dynamic programme over T as it was before its searches were compiled: every search is
networkx's (Dijkstra, bidirectional Dijkstra) over networkx copies of the regions. Kept to
check :class:`viewatlas.learning.espp.BorderTables` against, route for route
(``tests/unit/learning/test_espp.py``); not used by the product.
"""

from __future__ import annotations

import itertools
import math
import time
from collections.abc import Collection, Hashable, Iterable, Mapping
from dataclasses import dataclass
from typing import Any, TypeVar

import networkx as nx
import numpy as np

from viewatlas.learning.espp import Route, _checked, _shared, _shown, _Virtual

_K = TypeVar("_K", bound=Hashable)


@dataclass(eq=False)
class _Region:
    """The precomputed tables of one region R."""

    nodes: frozenset[int]
    sub: nx.DiGraph
    """G[R], a copy holding only the weights (attribute ``"weight"``)."""
    rev: nx.DiGraph
    """A reversed view of ``sub``."""
    entrances: tuple[int, ...]
    exits: tuple[int, ...]
    hops: list[tuple[int, int, float]]
    """The entrance -> exit edges of the border graph, weighted by the distance inside R."""
    paths: dict[tuple[int, int], tuple[int, ...]]
    """The within-R path of each hop."""


_Fingerprint = tuple[
    frozenset[int], frozenset[tuple[int, int, float]], frozenset[int], frozenset[int]
]


class ReferenceBorderTables:
    """The dynamic programme over T: G partitioned into regions (the level of T above the
    neighbourhoods); per region, border-to-border distances inside it (borders = the nodes
    with an edge to or from another region: the entrances and exits).

    It holds references to ``graph`` and ``regions``; after either changed,
    :meth:`update` brings the tables up to date (until then :meth:`route` answers for the
    graph as it was).

    Args:
        graph: G; edges without ``weight`` weigh 1, weights must be non-negative.
        regions: a partition of graph's nodes: region key to its RVs (every node in exactly
            one region; empty regions are ignored).
        weight: the edge attribute holding the weight.

    Raises:
        ValueError: regions is not a partition of graph's nodes, or a weight is negative.
    """

    def __init__(
        self,
        graph: nx.DiGraph,
        regions: Mapping[_K, Collection[int]],
        weight: str = "weight",
    ) -> None:
        self._graph = graph
        self._regions: Mapping[Any, Collection[int]] = regions
        self._weight = weight
        self._cache: dict[_Fingerprint, _Region] = {}
        self._tables: list[_Region] = []
        self._region_of: dict[int, int] = {}
        self._border = nx.DiGraph()
        self._build_seconds = 0.0
        self.update()

    def update(
        self,
        graph: nx.DiGraph | None = None,
        regions: Mapping[_K, Collection[int]] | None = None,
    ) -> int:
        """Bring the tables up to date after G or the partition changed (the atlas grows,
        neighbourhoods merge).

        Each region's fingerprint is its nodes, its internal edges with their weights, and its
        entrances and exits; a region whose fingerprint is unchanged (even under another key)
        keeps its tables. The border graph is rebuilt, so a changed weight of an edge between
        two regions is taken up without recomputing either.

        Args:
            graph: the new G, or ``None`` for the graph held (as it is now).
            regions: the new partition, or ``None`` for the one held (as it is now).

        Returns:
            How many regions were recomputed.

        Raises:
            ValueError: regions is not a partition of graph's nodes, or a weight is negative;
                the tables are left as they were.
        """
        started = time.perf_counter()
        graph = self._graph if graph is None else graph
        partition = self._regions if regions is None else regions
        region_of, groups = _partition(graph, partition)
        internal: list[list[tuple[int, int, float]]] = [[] for _ in groups]
        entrances: list[set[int]] = [set() for _ in groups]
        exits: list[set[int]] = [set() for _ in groups]
        cross: list[tuple[int, int, float]] = []
        for u, v, w in graph.edges(data=self._weight, default=1):
            if not w >= 0:
                raise ValueError(f"espp needs non-negative weights: edge {u!r} -> {v!r} has {w!r}")
            ru, rv = region_of[u], region_of[v]
            if ru == rv:
                internal[ru].append((u, v, w))
            else:
                cross.append((u, v, w))
                exits[ru].add(u)
                entrances[rv].add(v)
        cache: dict[_Fingerprint, _Region] = {}
        tables: list[_Region] = []
        recomputed = 0
        for i, nodes in enumerate(groups):
            key: _Fingerprint = (
                nodes,
                frozenset(internal[i]),
                frozenset(entrances[i]),
                frozenset(exits[i]),
            )
            table = self._cache.get(key)
            if table is None:
                table = _region_tables(nodes, internal[i], entrances[i], exits[i])
                recomputed += 1
            cache[key] = table
            tables.append(table)
        self._graph, self._regions = graph, partition
        self._cache = cache
        self._tables = tables
        self._region_of = region_of
        border = nx.DiGraph()
        border.add_weighted_edges_from(cross)
        for table in self._tables:
            border.add_weighted_edges_from(table.hops)
        self._border = border
        self._build_seconds = time.perf_counter() - started
        return recomputed

    def route(self, sources: Iterable[int], targets: Iterable[int]) -> Route | None:
        """The same answer as :func:`espp_baseline` (same cost; a valid path of that cost).

        Within each region holding sources, one multi-source Dijkstra gives the distance to
        its exits (and to the targets in it); within each region holding targets, one on the
        reversed region gives the distance from its entrances. A Dijkstra over the border
        graph, from a virtual source joined to those exits to a virtual sink joined from those
        entrances, finds the best route that leaves a region; the answer is the cheaper of it
        and the best route inside one region.

        Args:
            sources: the RVs under A.
            targets: the RVs under B.

        Returns:
            The cheapest route, or ``None`` when no node of targets is reachable.

        Raises:
            ValueError: sources or targets is empty or names a node not in the tables.
        """
        where = "the tables (call update() after G changed)"
        src = _checked(sources, "sources", self._region_of, where)
        tgt = _checked(targets, "targets", self._region_of, where)
        shared = _shared(src, tgt)
        if shared is not None:
            return Route(0.0, (shared,))
        src_groups = _group(src, self._region_of)
        tgt_groups = _group(tgt, self._region_of)
        best, inside, nearest = math.inf, -1, -1
        leave: dict[int, float] = {}
        for r, nodes in src_groups.items():
            table = self._tables[r]
            dist = nx.multi_source_dijkstra_path_length(table.sub, nodes)
            leave.update((x, dist[x]) for x in table.exits if x in dist)
            for t in tgt_groups.get(r, ()):
                if t in dist and dist[t] < best:
                    best, inside, nearest = dist[t], r, t
        arrive: dict[int, float] = {}
        for r, nodes in tgt_groups.items():
            table = self._tables[r]
            dist = nx.multi_source_dijkstra_path_length(table.rev, nodes)
            arrive.update((y, dist[y]) for y in table.entrances if y in dist)
        found = self._border_search(leave, arrive) if leave and arrive else None
        if found is not None and found[0] < best:
            cost, borders = found
            first, last = borders[0], borders[-1]
            head = self._inside(src_groups, first, forward=True)
            tail = self._inside(tgt_groups, last, forward=False)
            return Route(float(cost), tuple(head[:-1] + self._hops(borders) + tail[1:]))
        if inside < 0:
            return None
        path = nx.multi_source_dijkstra(self._tables[inside].sub, src_groups[inside], nearest)[1]
        return Route(float(best), tuple(path))

    def _border_search(
        self, leave: Mapping[int, float], arrive: Mapping[int, float]
    ) -> tuple[float, list[int]] | None:
        """The cheapest path over the border graph from the exits (at their distance from the
        sources) to the entrances (at their distance to the targets): its cost and borders."""
        border = self._border
        source, sink = _Virtual("source"), _Virtual("sink")
        border.add_weighted_edges_from((source, x, d) for x, d in leave.items())
        border.add_weighted_edges_from((y, sink, d) for y, d in arrive.items())
        try:
            cost, path = nx.bidirectional_dijkstra(border, source, sink)
        except nx.NetworkXNoPath:
            return None
        finally:
            border.remove_node(source)
            border.remove_node(sink)
        return cost, path[1:-1]

    def _inside(self, groups: Mapping[int, list[int]], border: int, forward: bool) -> list[int]:
        """The within-region path from the sources to exit ``border`` (``forward``), or from
        entrance ``border`` to the targets."""
        r = self._region_of[border]
        table = self._tables[r]
        graph = table.sub if forward else table.rev
        path: list[int] = nx.multi_source_dijkstra(graph, groups[r], target=border)[1]
        return path if forward else path[::-1]

    def _hops(self, borders: list[int]) -> list[int]:
        """The RV path along a path of the border graph: its region hops expanded."""
        views = [borders[0]]
        for a, b in itertools.pairwise(borders):
            r = self._region_of[a]
            if r == self._region_of[b]:
                views.extend(self._tables[r].paths[a, b][1:])
            else:
                views.append(b)
        return views

    @property
    def borders(self) -> int:
        """The total number of border nodes (entrances and exits, each counted once)."""
        return int(self._border.number_of_nodes())

    def stats(self) -> dict[str, float]:
        """Figures of the tables.

        Returns:
            ``regions``, ``borders``, ``mean_region_size`` (RVs), ``border_edges`` (the edges
            of the border graph) and ``build_seconds`` (the last build or update).
        """
        sizes = [len(t.nodes) for t in self._tables]
        return {
            "regions": float(len(sizes)),
            "borders": float(self.borders),
            "mean_region_size": float(np.mean(sizes)) if sizes else 0.0,
            "border_edges": float(self._border.number_of_edges()),
            "build_seconds": self._build_seconds,
        }


def _region_tables(
    nodes: frozenset[int],
    internal: list[tuple[int, int, float]],
    entrances: set[int],
    exits: set[int],
) -> _Region:
    """The tables of one region: G[R], and the distance and path inside it from each entrance
    to each exit it reaches (one Dijkstra from each entrance)."""
    sub = nx.DiGraph()
    sub.add_nodes_from(sorted(nodes))
    sub.add_weighted_edges_from(internal)
    ins, outs = tuple(sorted(entrances)), tuple(sorted(exits))
    hops: list[tuple[int, int, float]] = []
    paths: dict[tuple[int, int], tuple[int, ...]] = {}
    for a in ins:
        pred, dist = nx.dijkstra_predecessor_and_distance(sub, a)
        for x in outs:
            if x in dist and x != a:
                hops.append((a, x, dist[x]))
                path = [x]
                while path[-1] != a:
                    path.append(pred[path[-1]][0])
                paths[a, x] = tuple(reversed(path))
    return _Region(nodes, sub, sub.reverse(copy=False), ins, outs, hops, paths)


def _partition(
    graph: nx.DiGraph, regions: Mapping[Any, Collection[int]]
) -> tuple[dict[int, int], list[frozenset[int]]]:
    """Each node's region index, and each non-empty region's nodes.

    Raises:
        ValueError: regions is not a partition of graph's nodes.
    """
    region_of: dict[int, int] = {}
    owner: dict[int, Hashable] = {}
    groups: list[frozenset[int]] = []
    for key, members in regions.items():
        nodes = frozenset(members)
        if len(nodes) < len(members):
            raise ValueError(f"regions must partition the graph's RVs: {key!r} lists an RV twice")
        if not nodes:
            continue
        index = len(groups)
        for v in nodes:
            if v in region_of:
                raise ValueError(
                    f"regions must partition the graph's RVs: RV {v!r} is in both "
                    f"{owner[v]!r} and {key!r}"
                )
            if v not in graph:
                raise ValueError(
                    f"regions must partition the graph's RVs: {key!r} names RV {v!r}, "
                    "which is not in the graph"
                )
            region_of[v] = index
            owner[v] = key
        groups.append(nodes)
    if len(region_of) != graph.number_of_nodes():
        missing = [v for v in graph if v not in region_of]
        raise ValueError(
            f"regions must partition the graph's RVs: {len(missing)} RV(s) in no region "
            f"({_shown(missing)})"
        )
    return region_of, groups


def _group(nodes: list[int], region_of: Mapping[int, int]) -> dict[int, list[int]]:
    """``nodes`` grouped by region index."""
    groups: dict[int, list[int]] = {}
    for v in nodes:
        groups.setdefault(region_of[v], []).append(v)
    return groups
