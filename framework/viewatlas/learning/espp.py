"""espp, the extended shortest path problem of the GT-model (paper, section 2.1).

G is the view graph (RVs as nodes, the command transitions as edges weighted by their number of
commands); T is the geography over it (RVs, then neighbourhoods, then regions). For two nodes
``α`` and ``β`` of T, espp asks for a path in G of least summary weight that begins under ``α``
and ends under ``β``. Both solvers here take the RVs under ``α`` and ``β`` as ``sources`` and
``targets`` and give the same answer, a :class:`Route`:

- :func:`espp_baseline`: one Dijkstra from a virtual source joined by zero-weight edges to
  every source, stopped at the first target settled. Its cost grows with the part of G within
  the route's cost.
- :class:`BorderTables`: the dynamic programme over T. G is partitioned into regions; each
  region keeps the within-region distances from its entrances to its exits (its borders), and
  a query searches the small border graph between the regions of the sources and the targets.
  :meth:`BorderTables.update` keeps the tables true as the atlas grows, recomputing only the
  regions that changed.

Every shortest path is networkx's (Dijkstra and bidirectional Dijkstra); weights must be
non-negative. ``docs/espp.md`` gives the complexity and the measured figures.

Example:
    >>> import networkx as nx
    >>> g = nx.DiGraph()
    >>> g.add_weighted_edges_from([(0, 1, 2), (1, 2, 1), (2, 3, 1), (3, 0, 5)])
    >>> espp_baseline(g, [0], [2, 3])
    Route(cost=3.0, views=(0, 1, 2))
    >>> tables = BorderTables(g, {"west": {0, 1}, "east": {2, 3}})
    >>> tables.route([0], [2, 3]) == espp_baseline(g, [0], [2, 3])
    True
    >>> print(tables.route([2], [3]), espp_baseline(g, [3], [3]).cost)
    Route(cost=1.0, views=(2, 3)) 0.0
"""

from __future__ import annotations

import itertools
import math
import time
from collections.abc import Collection, Container, Hashable, Iterable, Mapping
from dataclasses import dataclass
from typing import Any, TypeVar

import networkx as nx
import numpy as np

__all__ = ["BorderTables", "Route", "espp_baseline"]

_K = TypeVar("_K", bound=Hashable)


@dataclass(frozen=True)
class Route:
    """A cheapest path in G from a node under A to a node under B.

    Attributes:
        cost: the sum of the edge weights (0.0 when A and B share a node).
        views: the RVs along the path, first under A, last under B.
    """

    cost: float
    views: tuple[int, ...]


class _Virtual:
    """A node that equals no RV: the virtual source or sink of one query."""

    __slots__ = ("name",)

    def __init__(self, name: str) -> None:
        self.name = name

    def __repr__(self) -> str:
        return f"<virtual {self.name}>"


def espp_baseline(
    graph: nx.DiGraph, sources: Iterable[int], targets: Iterable[int], weight: str = "weight"
) -> Route | None:
    """One Dijkstra from a virtual source joined by zero-weight edges to every node of sources,
    stopped at the first node of targets settled.

    The virtual sink the search stops at is joined to the targets for the length of the call
    and removed afterwards, so ``graph`` is left as it was. A frozen graph (a networkx view)
    cannot take it: then the search runs to the end and the nearest target is picked.

    Args:
        graph: G; edges without ``weight`` weigh 1, weights must be non-negative.
        sources: the RVs under A.
        targets: the RVs under B.
        weight: the edge attribute holding the weight.

    Returns:
        The cheapest route, or ``None`` when no node of targets is reachable.

    Raises:
        ValueError: sources or targets is empty or names a node not in graph.
    """
    src = _checked(sources, "sources", graph, "the graph")
    tgt = _checked(targets, "targets", graph, "the graph")
    shared = _shared(src, tgt)
    if shared is not None:
        return Route(0.0, (shared,))
    if nx.is_frozen(graph):
        lengths = nx.multi_source_dijkstra_path_length(graph, src, weight=weight)
        reached = [t for t in tgt if t in lengths]
        if not reached:
            return None
        nearest = min(reached, key=lengths.__getitem__)
        cost, path = nx.multi_source_dijkstra(graph, src, target=nearest, weight=weight)
        return Route(float(cost), tuple(path))
    sink = _Virtual("sink")
    graph.add_edges_from((t, sink, {weight: 0}) for t in tgt)
    try:
        cost, path = nx.multi_source_dijkstra(graph, src, target=sink, weight=weight)
    except nx.NetworkXNoPath:
        return None
    finally:
        graph.remove_node(sink)
    return Route(float(cost), tuple(path[:-1]))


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


class BorderTables:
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


def _checked(items: Iterable[int], what: str, known: Container[Any], where: str) -> list[int]:
    """``items`` without repeats, in order.

    Raises:
        ValueError: ``items`` is empty or names a node not in ``known``.
    """
    nodes = list(dict.fromkeys(items))
    if not nodes:
        raise ValueError(f"espp: {what} is empty: give at least one RV")
    unknown = [v for v in nodes if v not in known]
    if unknown:
        raise ValueError(f"espp: {what} names RV(s) not in {where}: {_shown(unknown)}")
    return nodes


def _shown(nodes: list[Any]) -> str:
    """The first few of ``nodes``, for a message."""
    head = ", ".join(repr(v) for v in nodes[:5])
    return head + (f" and {len(nodes) - 5} more" if len(nodes) > 5 else "")


def _shared(sources: list[int], targets: list[int]) -> int | None:
    """The first source that is also a target, or ``None``."""
    wanted = set(targets)
    return next((s for s in sources if s in wanted), None)


def _group(nodes: list[int], region_of: Mapping[int, int]) -> dict[int, list[int]]:
    """``nodes`` grouped by region index."""
    groups: dict[int, list[int]] = {}
    for v in nodes:
        groups.setdefault(region_of[v], []).append(v)
    return groups
