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

The baseline is networkx's Dijkstra. The tables are numpy arrays, and their searches are
compiled (numba) to take networkx's steps, ties included, so they give the routes networkx's
Dijkstra and bidirectional Dijkstra would over the same tables. Weights must be
non-negative; RVs are ints. ``docs/espp.md`` gives the complexity and the measured figures.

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
import sys
import time
from collections.abc import Collection, Container, Hashable, Iterable, Mapping
from dataclasses import dataclass
from typing import Any, TypeVar

import networkx as nx
import numpy as np
import numpy.typing as npt
from numba import njit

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


_Csr = tuple[npt.NDArray[np.int64], npt.NDArray[np.int64], npt.NDArray[np.float64]]
"""An adjacency: node i's neighbours are ``index[start[i]:start[i + 1]]`` with the weights
``weight[start[i]:start[i + 1]]``, as ``(start, index, weight)``."""


@dataclass(eq=False)
class _Region:
    """The precomputed tables of one region R, in local indices (a node's position in
    ``labels``). Both adjacencies list each node's neighbours in the order networkx's copy
    G[R] held them (the order of G's edges), so the searches tie as networkx's did."""

    labels: npt.NDArray[np.int64]
    """R's RVs, sorted."""
    succ: _Csr
    """G[R]: each node's successors and the edges' weights."""
    pred: _Csr
    """G[R] reversed: each node's predecessors."""
    entrances: npt.NDArray[np.int64]
    exits: npt.NDArray[np.int64]
    hops: tuple[npt.NDArray[np.int64], npt.NDArray[np.int64], npt.NDArray[np.float64]]
    """The entrance -> exit edges of the border graph (entrance, exit, the distance inside R),
    for each entrance in order, each exit it reaches in order."""
    trees: npt.NDArray[np.int32]
    """Row i: the predecessor of each node on the shortest paths from entrance i (-1 at the
    entrance and where it does not reach): the within-R path of each hop."""

    @property
    def nbytes(self) -> int:
        arrays = (self.labels, *self.succ, *self.pred, self.entrances, self.exits, *self.hops)
        return sum(a.nbytes for a in arrays) + self.trees.nbytes


_Fingerprint = tuple[bytes, bytes, bytes, bytes, bytes]


@dataclass(frozen=True, eq=False)
class _Tables:
    """Every region's tables joined into global indices (region by region, each region's RVs
    sorted), and the border graph H. These are the arrays :func:`_query` reads."""

    labels: npt.NDArray[np.int64]
    region: npt.NDArray[np.int64]
    offset: npt.NDArray[np.int64]
    """Region r's RVs have the indices ``offset[r]`` to ``offset[r + 1] - 1``."""
    succ: _Csr
    pred: _Csr
    exits: tuple[npt.NDArray[np.int64], npt.NDArray[np.int64]]
    """Region r's exits are ``exits[1][exits[0][r]:exits[0][r + 1]]``, in order."""
    entrances: tuple[npt.NDArray[np.int64], npt.NDArray[np.int64]]
    border: npt.NDArray[np.int64]
    """Each RV's index in H, or -1."""
    border_succ: _Csr
    border_pred: _Csr
    border_rv: npt.NDArray[np.int64]
    """Each node of H's RV."""
    tree_start: npt.NDArray[np.int64]
    """Where each entrance's row of ``trees`` begins (by its index in H), or -1."""
    trees: npt.NDArray[np.int32]

    def arrays(self) -> tuple[Any, ...]:
        """The arguments of :func:`_query` after the sources and targets."""
        return (
            self.region,
            self.offset,
            *self.succ,
            *self.pred,
            *self.exits,
            *self.entrances,
            self.border,
            *self.border_succ,
            *self.border_pred,
            self.border_rv,
            self.tree_start,
            self.trees,
        )

    @property
    def nbytes(self) -> int:
        return int(self.labels.nbytes + sum(a.nbytes for a in self.arrays()))


class BorderTables:
    """The dynamic programme over T: G partitioned into regions (the level of T above the
    neighbourhoods); per region, border-to-border distances inside it (borders = the nodes
    with an edge to or from another region: the entrances and exits).

    The tables are numpy arrays and the searches over them are compiled (numba); each search
    takes the same steps as networkx's, so the routes are the ones the networkx version of
    these tables found (``tests/espp_reference.py``), not only their costs.

    It holds references to ``graph`` and ``regions``; after either changed,
    :meth:`update` brings the tables up to date (until then :meth:`route` answers for the
    graph as it was).

    Args:
        graph: G, whose RVs are ints; edges without ``weight`` weigh 1, weights must be
            non-negative.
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
        self._index: dict[int, int] = {}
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
        index, groups = _partition(graph, partition)
        sizes = np.array([len(g) for g in groups], dtype=np.int64)
        offset = np.zeros(len(groups) + 1, dtype=np.int64)
        np.cumsum(sizes, out=offset[1:])
        region = np.repeat(np.arange(len(groups), dtype=np.int64), sizes)
        tail, head, weights = _edges(graph, index, self._weight)
        inner = region[tail] == region[head]
        cross = ~inner
        exits = np.unique(tail[cross])
        entrances = np.unique(head[cross])
        # The internal edges region by region, each region's in G's order.
        order = np.flatnonzero(inner)
        order = order[np.argsort(region[tail[order]], kind="stable")]
        bounds = np.searchsorted(region[tail[order]], np.arange(len(groups) + 1))
        exit_bounds = np.searchsorted(exits, offset)
        entrance_bounds = np.searchsorted(entrances, offset)
        cache: dict[_Fingerprint, _Region] = {}
        tables: list[_Region] = []
        recomputed = 0
        for r, nodes in enumerate(groups):
            lo, n = offset[r], sizes[r]
            edges = order[bounds[r] : bounds[r + 1]]
            u, v, w = tail[edges] - lo, head[edges] - lo, weights[edges]
            ins = entrances[entrance_bounds[r] : entrance_bounds[r + 1]] - lo
            outs = exits[exit_bounds[r] : exit_bounds[r + 1]] - lo
            labels = np.array(nodes, dtype=np.int64)
            pair = u * n + v
            by_pair = np.argsort(pair)
            key: _Fingerprint = (
                labels.tobytes(),
                pair[by_pair].tobytes(),
                w[by_pair].tobytes(),
                ins.tobytes(),
                outs.tobytes(),
            )
            table = self._cache.get(key)
            if table is None:
                table = _region_tables(labels, u, v, w, ins, outs)
                recomputed += 1
            cache[key] = table
            tables.append(table)
        self._graph, self._regions = graph, partition
        self._cache = cache
        self._index = index
        self._tables = _join(tables, offset, region, tail[cross], head[cross], weights[cross])
        self._build_seconds = time.perf_counter() - started
        return recomputed

    def route(self, sources: Iterable[int], targets: Iterable[int]) -> Route | None:
        """The same answer as :func:`espp_baseline` (same cost; a valid path of that cost).

        Within each region holding sources, one multi-source Dijkstra gives the distance to
        its exits (and to the targets in it); within each region holding targets, one on the
        reversed region gives the distance from its entrances. A bidirectional Dijkstra over
        the border graph, from a virtual source joined to those exits to a virtual sink joined
        from those entrances, finds the best route that leaves a region; the answer is the
        cheaper of it and the best route inside one region. All of it is one compiled call.

        Args:
            sources: the RVs under A.
            targets: the RVs under B.

        Returns:
            The cheapest route, or ``None`` when no node of targets is reachable.

        Raises:
            ValueError: sources or targets is empty or names a node not in the tables.
        """
        where = "the tables (call update() after G changed)"
        index = self._index
        src = _checked(sources, "sources", index, where)
        tgt = _checked(targets, "targets", index, where)
        shared = _shared(src, tgt)
        if shared is not None:
            return Route(0.0, (shared,))
        tables = self._tables
        cost, path = _query(
            np.fromiter(map(index.__getitem__, src), np.int64, len(src)),
            np.fromiter(map(index.__getitem__, tgt), np.int64, len(tgt)),
            *tables.arrays(),
        )
        if not path.size:
            return None
        return Route(float(cost), tuple(tables.labels[path].tolist()))

    @property
    def borders(self) -> int:
        """The total number of border nodes (entrances and exits, each counted once)."""
        return int(self._tables.border_rv.size)

    def stats(self) -> dict[str, float]:
        """Figures of the tables.

        Returns:
            ``regions``, ``borders``, ``mean_region_size`` (RVs), ``border_edges`` (the edges
            of the border graph), ``build_seconds`` (the last build or update) and
            ``table_bytes`` (the arrays the queries read, the regions' own tables and their
            fingerprints, and the RV index).
        """
        tables = self._tables
        sizes = np.diff(tables.offset)
        held = tables.nbytes + sum(t.nbytes + sum(map(len, k)) for k, t in self._cache.items())
        index = sys.getsizeof(self._index) + sum(map(sys.getsizeof, self._index))
        return {
            "regions": float(sizes.size),
            "borders": float(self.borders),
            "mean_region_size": float(np.mean(sizes)) if sizes.size else 0.0,
            "border_edges": float(tables.border_succ[1].size),
            "build_seconds": self._build_seconds,
            "table_bytes": float(held + index),
        }


def _edges(
    graph: nx.DiGraph, index: Mapping[int, int], weight: str
) -> tuple[npt.NDArray[np.int64], npt.NDArray[np.int64], npt.NDArray[np.float64]]:
    """G's edges in its order: their tails' and heads' indices and their weights.

    Raises:
        ValueError: a weight is negative (or not a number).
    """
    edges = list(graph.edges(data=weight, default=1))
    count = len(edges)
    tail = np.fromiter((index[u] for u, _, _ in edges), np.int64, count)
    head = np.fromiter((index[v] for _, v, _ in edges), np.int64, count)
    weights = np.fromiter((w for _, _, w in edges), np.float64, count)
    bad = np.flatnonzero(~(weights >= 0))
    if bad.size:
        u, v, w = edges[bad[0]]
        raise ValueError(f"espp needs non-negative weights: edge {u!r} -> {v!r} has {w!r}")
    return tail, head, weights + 0.0  # -0.0 as 0.0, as the fingerprints compare them


def _csr(nodes: int, tail: npt.NDArray[np.int64], head: npt.NDArray[np.int64], weight: Any) -> _Csr:
    """The adjacency of the edges ``tail -> head``: each node's heads in the edges' order."""
    start = np.zeros(nodes + 1, dtype=np.int64)
    np.cumsum(np.bincount(tail, minlength=nodes), out=start[1:])
    order = np.argsort(tail, kind="stable")
    return start, head[order], np.asarray(weight, dtype=np.float64)[order]


def _region_tables(
    labels: npt.NDArray[np.int64],
    tail: npt.NDArray[np.int64],
    head: npt.NDArray[np.int64],
    weight: npt.NDArray[np.float64],
    entrances: npt.NDArray[np.int64],
    exits: npt.NDArray[np.int64],
) -> _Region:
    """The tables of one region from its internal edges (local indices, in G's order): G[R]
    both ways, and the distance and path inside it from each entrance to each exit it reaches
    (one Dijkstra from each entrance)."""
    succ = _csr(labels.size, tail, head, weight)
    pred = _csr(labels.size, head, tail, weight)
    hop_in, hop_out, hop_cost, trees = _region_hops(*succ, entrances, exits)
    return _Region(labels, succ, pred, entrances, exits, (hop_in, hop_out, hop_cost), trees)


def _join(
    tables: list[_Region],
    offset: npt.NDArray[np.int64],
    region: npt.NDArray[np.int64],
    tail: npt.NDArray[np.int64],
    head: npt.NDArray[np.int64],
    weight: npt.NDArray[np.float64],
) -> _Tables:
    """The regions' tables in global indices, and H: the edges between regions (``tail ->
    head``, in G's order), then each region's hops; each node's neighbours in H in that order,
    as networkx's border graph held them."""
    views = int(offset[-1])

    def joined(parts: list[npt.NDArray[Any]], shift: bool = False) -> npt.NDArray[Any]:
        if shift:
            parts = [p + o for p, o in zip(parts, offset, strict=False)]
        return np.concatenate(parts) if parts else np.zeros(0, dtype=np.int64)

    def adjacency(which: str) -> _Csr:
        lists = [getattr(t, which) for t in tables]
        counts = [np.diff(s) for s, _, _ in lists]
        start = np.zeros(views + 1, dtype=np.int64)
        np.cumsum(joined(counts), out=start[1:])
        return start, joined([i for _, i, _ in lists], True), joined([w for _, _, w in lists])

    def bounded(which: str) -> tuple[npt.NDArray[np.int64], npt.NDArray[np.int64]]:
        lists = [getattr(t, which) for t in tables]
        start = np.zeros(len(tables) + 1, dtype=np.int64)
        np.cumsum([x.size for x in lists], out=start[1:])
        return start, joined(lists, True)

    hop_in = joined([t.hops[0] for t in tables], True)
    hop_out = joined([t.hops[1] for t in tables], True)
    hop_cost = joined([t.hops[2] for t in tables])
    is_border = np.zeros(views, dtype=bool)
    is_border[tail] = True
    is_border[head] = True
    border_rv = np.flatnonzero(is_border).astype(np.int64)
    border = np.full(views, -1, dtype=np.int64)
    border[border_rv] = np.arange(border_rv.size)
    h_tail = border[np.concatenate([tail, hop_in])]
    h_head = border[np.concatenate([head, hop_out])]
    h_weight = np.concatenate([weight, hop_cost])
    tree_start = np.full(border_rv.size, -1, dtype=np.int64)
    first = 0
    for t, lo in zip(tables, offset, strict=False):
        rows, width = t.trees.shape
        tree_start[border[t.entrances + lo]] = first + width * np.arange(rows)
        first += rows * width
    trees = joined([t.trees.ravel() for t in tables]).astype(np.int32)
    return _Tables(
        labels=joined([t.labels for t in tables]),
        region=region,
        offset=offset,
        succ=adjacency("succ"),
        pred=adjacency("pred"),
        exits=bounded("exits"),
        entrances=bounded("entrances"),
        border=border,
        border_succ=_csr(border_rv.size, h_tail, h_head, h_weight),
        border_pred=_csr(border_rv.size, h_head, h_tail, h_weight),
        border_rv=border_rv,
        tree_start=tree_start,
        trees=trees,
    )


def _partition(
    graph: nx.DiGraph, regions: Mapping[Any, Collection[int]]
) -> tuple[dict[int, int], list[list[int]]]:
    """Each node's index (region by region, each region's nodes sorted), and each non-empty
    region's nodes, sorted.

    Raises:
        ValueError: regions is not a partition of graph's nodes.
    """
    owner: dict[int, Hashable] = {}
    groups: list[list[int]] = []
    for key, members in regions.items():
        nodes = frozenset(members)
        if len(nodes) < len(members):
            raise ValueError(f"regions must partition the graph's RVs: {key!r} lists an RV twice")
        if not nodes:
            continue
        for v in nodes:
            if v in owner:
                raise ValueError(
                    f"regions must partition the graph's RVs: RV {v!r} is in both "
                    f"{owner[v]!r} and {key!r}"
                )
            if v not in graph:
                raise ValueError(
                    f"regions must partition the graph's RVs: {key!r} names RV {v!r}, "
                    "which is not in the graph"
                )
            owner[v] = key
        groups.append(sorted(nodes))
    if len(owner) != graph.number_of_nodes():
        missing = [v for v in graph if v not in owner]
        raise ValueError(
            f"regions must partition the graph's RVs: {len(missing)} RV(s) in no region "
            f"({_shown(missing)})"
        )
    ordered = itertools.chain.from_iterable(groups)
    return dict(zip(ordered, range(len(owner)), strict=True)), groups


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


# -- the compiled searches ---------------------------------------------------------------------
#
# Each search takes networkx's steps (networkx 3.6, ``_dijkstra_multisource`` and
# ``bidirectional_dijkstra``), so it finds the route networkx finds, ties included: a heap of
# (distance, push count, node), a node settled when first popped, a neighbour's predecessor
# replaced only by a strictly shorter distance, each node's neighbours in the order networkx's
# adjacency held them. The heap's entries are unique (the push count), so any heap pops them
# in the same order as heapq.


@njit(cache=True)
def _push(dist, count, base, size, d, c):  # type: ignore[no-untyped-def]
    """Add (d, c) to the heap of ``size`` entries from ``base`` on; the new size. A push count
    names its node through the caller's ``node[c]``, which keeps the heap to two arrays."""
    i = size
    while i > 0:
        p = (i - 1) >> 1
        dp = dist[base + p]
        if d < dp or (d == dp and c < count[base + p]):
            dist[base + i], count[base + i] = dp, count[base + p]
            i = p
        else:
            break
    dist[base + i], count[base + i] = d, c
    return size + 1


@njit(cache=True)
def _pop(dist, count, base, size):  # type: ignore[no-untyped-def]
    """Remove the least entry of the heap from ``base`` on: its distance, its push count and
    the new size."""
    d0, c0 = dist[base], count[base]
    size -= 1
    d, c = dist[base + size], count[base + size]
    i = 0
    while True:
        k = 2 * i + 1
        if k >= size:
            break
        if k + 1 < size:
            dk, dj = dist[base + k], dist[base + k + 1]
            if dj < dk or (dj == dk and count[base + k + 1] < count[base + k]):
                k += 1
        dk = dist[base + k]
        if dk < d or (dk == d and count[base + k] < c):
            dist[base + i], count[base + i] = dk, count[base + k]
            i = k
        else:
            break
    if size > 0:
        dist[base + i], count[base + i] = d, c
    return d0, c0, size


@njit(cache=True)
def _search(start, index, weight, lo, hi, sources, target):  # type: ignore[no-untyped-def]
    """Dijkstra over the nodes ``lo`` to ``hi - 1`` (a region: its edges stay inside it) from
    ``sources`` (in order) until ``target`` is settled (-1: all). Per node of the region: its
    distance, its predecessor (-1 at a source or where not reached), whether it was reached."""
    n = hi - lo
    dist = np.full(n, np.inf)
    pred = np.full(n, -1, np.int64)
    done = np.zeros(n, np.bool_)
    seen = np.zeros(n, np.bool_)
    best = np.empty(n)
    capacity = sources.size + start[hi] - start[lo]
    heap_d = np.empty(capacity)
    heap_c = np.empty(capacity, np.int64)
    node = np.empty(capacity, np.int64)
    size = 0
    pushed = 0
    for s in sources:
        seen[s - lo] = True
        best[s - lo] = 0.0
        node[pushed] = s
        size = _push(heap_d, heap_c, 0, size, 0.0, pushed)
        pushed += 1
    while size > 0:
        d, c, size = _pop(heap_d, heap_c, 0, size)
        v = node[c]
        if done[v - lo]:
            continue
        done[v - lo] = True
        dist[v - lo] = d
        if v == target:
            break
        for k in range(start[v], start[v + 1]):
            u = index[k]
            j = u - lo
            if done[j]:
                continue
            du = d + weight[k]
            if not seen[j] or du < best[j]:
                seen[j] = True
                best[j] = du
                pred[j] = v
                node[pushed] = u
                size = _push(heap_d, heap_c, 0, size, du, pushed)
                pushed += 1
    return dist, pred, done


@njit(cache=True)
def _walk(pred, lo, node):  # type: ignore[no-untyped-def]
    """``node``, its predecessor, and so on to a node without one."""
    n = 1
    v = node
    while pred[v - lo] >= 0:
        v = pred[v - lo]
        n += 1
    out = np.empty(n, np.int64)
    out[0] = node
    for i in range(1, n):
        out[i] = pred[out[i - 1] - lo]
    return out


@njit(cache=True)
def _region_hops(start, index, weight, entrances, exits):  # type: ignore[no-untyped-def]
    """One Dijkstra inside a region (local indices) from each entrance: the hops (entrance,
    exit, distance) to each exit reached but itself, in order, and each entrance's tree of
    predecessors (a row each)."""
    n = start.size - 1
    trees = np.empty((entrances.size, n), np.int32)
    hop_in = np.empty(entrances.size * exits.size, np.int64)
    hop_out = np.empty(entrances.size * exits.size, np.int64)
    hop_cost = np.empty(entrances.size * exits.size)
    hops = 0
    source = np.empty(1, np.int64)
    for i in range(entrances.size):
        a = entrances[i]
        source[0] = a
        dist, pred, done = _search(start, index, weight, 0, n, source, -1)
        trees[i] = pred
        for x in exits:
            if done[x] and x != a:
                hop_in[hops], hop_out[hops], hop_cost[hops] = a, x, dist[x]
                hops += 1
    return hop_in[:hops], hop_out[:hops], hop_cost[:hops], trees


@njit(cache=True)
def _groups(nodes, region, regions):  # type: ignore[no-untyped-def]
    """``nodes`` grouped by region: the regions in order of first appearance, where each
    group begins in ``members`` (group g is ``members[begin[g]:begin[g + 1]]``, in the order
    of ``nodes``), and each region's group (-1: none)."""
    group = np.full(regions, -1, np.int64)
    order = np.empty(nodes.size, np.int64)
    sizes = np.zeros(nodes.size, np.int64)
    k = 0
    for v in nodes:
        r = region[v]
        if group[r] < 0:
            group[r] = k
            order[k] = r
            k += 1
        sizes[group[r]] += 1
    begin = np.zeros(k + 1, np.int64)
    for g in range(k):
        begin[g + 1] = begin[g] + sizes[g]
    fill = begin[:k].copy()
    members = np.empty(nodes.size, np.int64)
    for v in nodes:
        g = group[region[v]]
        members[fill[g]] = v
        fill[g] += 1
    return order[:k], begin, members, group


@njit(cache=True, inline="always")
def _relax(  # type: ignore[no-untyped-def]
    way, v, w, length, m, done, seen, best, pred, heap_d, heap_c, heap_v, size, pushed, meet, final
):
    """One edge of the bidirectional search, as networkx relaxes it. The state of direction
    ``way`` for node w is at ``way * m + w``; the heaps of the two directions are the two halves
    of ``heap_*``. The new heap size, push count, meeting node (-1: none yet) and its cost."""
    here, there = way * m + w, (1 - way) * m + w
    if done[here]:
        return size, pushed, meet, final
    if not seen[here] or length < best[here]:
        seen[here] = True
        best[here] = length
        pred[here] = v
        heap_v[pushed] = w
        size = _push(heap_d, heap_c, way * (heap_d.size // 2), size, length, pushed)
        pushed += 1
        if seen[there]:
            through = length + best[there]
            if meet < 0 or final > through:
                meet, final = w, through
    return size, pushed, meet, final


@njit(cache=True)
def _bidirectional(  # type: ignore[no-untyped-def]
    fstart, findex, fweight, bstart, bindex, bweight, leave, leave_d, arrive, arrive_d
):
    """networkx's bidirectional Dijkstra over H, from a virtual source with an edge to each
    node of ``leave`` (at ``leave_d``) to a virtual sink with an edge from each node of
    ``arrive``; the virtual edges come after a node's own in its adjacency, as networkx's
    added last. Its cost and the nodes of H along it, or (inf, none)."""
    nb = fstart.size - 1
    m = nb + 2
    source, sink = nb, nb + 1
    to_sink = np.full(nb, -1.0)
    from_source = np.full(nb, -1.0)
    for i in range(arrive.size):
        to_sink[arrive[i]] = arrive_d[i]
    for i in range(leave.size):
        from_source[leave[i]] = leave_d[i]
    done = np.zeros(2 * m, np.bool_)
    seen = np.zeros(2 * m, np.bool_)
    best = np.empty(2 * m)
    pred = np.full(2 * m, -1, np.int64)
    capacity = 1 + findex.size + leave.size + arrive.size
    heap_d = np.empty(2 * capacity)
    heap_c = np.empty(2 * capacity, np.int64)
    heap_v = np.empty(2 * capacity, np.int64)  # the node of each push
    seen[source] = seen[m + sink] = True
    best[source] = best[m + sink] = 0.0
    heap_v[0], heap_v[1] = source, sink
    forward = _push(heap_d, heap_c, 0, 0, 0.0, 0)
    backward = _push(heap_d, heap_c, capacity, 0, 0.0, 1)
    pushed = 2
    meet, final = -1, np.inf
    way = 1
    while forward > 0 and backward > 0:
        way = 1 - way
        if way == 0:
            d, c, forward = _pop(heap_d, heap_c, 0, forward)
        else:
            d, c, backward = _pop(heap_d, heap_c, capacity, backward)
        v = heap_v[c]
        if done[way * m + v]:
            continue
        done[way * m + v] = True
        if done[(1 - way) * m + v]:
            # networkx's path(meet, 0) + path(preds[1][meet], 1), without the virtual ends.
            ahead = _walk(pred[:m], 0, meet)
            after = pred[m + meet]
            behind = _walk(pred[m:], 0, after) if after >= 0 else np.zeros(0, np.int64)
            path = np.empty(ahead.size + behind.size, np.int64)
            path[: ahead.size] = ahead[::-1]
            path[ahead.size :] = behind
            return final, path[1:-1].copy()
        if way == 0:
            size = forward
            if v == source:
                for i in range(leave.size):
                    size, pushed, meet, final = _relax(
                        0, v, leave[i], d + leave_d[i], m, done, seen, best, pred,
                        heap_d, heap_c, heap_v, size, pushed, meet, final,
                    )  # fmt: skip
            elif v < nb:
                for k in range(fstart[v], fstart[v + 1]):
                    size, pushed, meet, final = _relax(
                        0, v, findex[k], d + fweight[k], m, done, seen, best, pred,
                        heap_d, heap_c, heap_v, size, pushed, meet, final,
                    )  # fmt: skip
                if to_sink[v] >= 0:
                    size, pushed, meet, final = _relax(
                        0, v, sink, d + to_sink[v], m, done, seen, best, pred,
                        heap_d, heap_c, heap_v, size, pushed, meet, final,
                    )  # fmt: skip
            forward = size
        else:
            size = backward
            if v == sink:
                for i in range(arrive.size):
                    size, pushed, meet, final = _relax(
                        1, v, arrive[i], d + arrive_d[i], m, done, seen, best, pred,
                        heap_d, heap_c, heap_v, size, pushed, meet, final,
                    )  # fmt: skip
            elif v < nb:
                for k in range(bstart[v], bstart[v + 1]):
                    size, pushed, meet, final = _relax(
                        1, v, bindex[k], d + bweight[k], m, done, seen, best, pred,
                        heap_d, heap_c, heap_v, size, pushed, meet, final,
                    )  # fmt: skip
                if from_source[v] >= 0:
                    size, pushed, meet, final = _relax(
                        1, v, source, d + from_source[v], m, done, seen, best, pred,
                        heap_d, heap_c, heap_v, size, pushed, meet, final,
                    )  # fmt: skip
            backward = size
    return np.inf, np.zeros(0, np.int64)


@njit(cache=True)
def _append(buffer, size, values):  # type: ignore[no-untyped-def]
    """``values`` after the first ``size`` entries of ``buffer`` (grown if need be)."""
    if size + values.size > buffer.size:
        grown = np.empty(max(2 * buffer.size, size + values.size), np.int64)
        grown[:size] = buffer[:size]
        buffer = grown
    buffer[size : size + values.size] = values
    return buffer, size + values.size


@njit(cache=True)
def _query(  # type: ignore[no-untyped-def]
    sources, targets, region, offset,
    start, index, weight, rstart, rindex, rweight,
    exit_start, exits, entrance_start, entrances,
    border, fstart, findex, fweight, bstart, bindex, bweight, border_rv, tree_start, trees,
):  # fmt: skip
    """One query of :meth:`BorderTables.route` over the tables (:class:`_Tables`), sources
    and targets as indices: its cost and the indices along the route (none: no route)."""
    regions = offset.size - 1
    s_order, s_begin, s_members, s_group = _groups(sources, region, regions)
    t_order, t_begin, t_members, t_group = _groups(targets, region, regions)
    size = 0
    for r in s_order:
        size += exit_start[r + 1] - exit_start[r]
    leave = np.empty(size, np.int64)
    leave_d = np.empty(size)
    left = 0
    best, inside, nearest = np.inf, -1, -1
    for g in range(s_order.size):
        r = s_order[g]
        lo = offset[r]
        group = s_members[s_begin[g] : s_begin[g + 1]]
        dist, _, done = _search(start, index, weight, lo, offset[r + 1], group, -1)
        for k in range(exit_start[r], exit_start[r + 1]):
            x = exits[k]
            if done[x - lo]:
                leave[left], leave_d[left] = border[x], dist[x - lo]
                left += 1
        tg = t_group[r]
        if tg >= 0:
            for k in range(t_begin[tg], t_begin[tg + 1]):
                t = t_members[k]
                if done[t - lo] and dist[t - lo] < best:
                    best, inside, nearest = dist[t - lo], r, t
    size = 0
    for r in t_order:
        size += entrance_start[r + 1] - entrance_start[r]
    arrive = np.empty(size, np.int64)
    arrive_d = np.empty(size)
    arrived = 0
    for g in range(t_order.size):
        r = t_order[g]
        lo = offset[r]
        group = t_members[t_begin[g] : t_begin[g + 1]]
        dist, _, done = _search(rstart, rindex, rweight, lo, offset[r + 1], group, -1)
        for k in range(entrance_start[r], entrance_start[r + 1]):
            y = entrances[k]
            if done[y - lo]:
                arrive[arrived], arrive_d[arrived] = border[y], dist[y - lo]
                arrived += 1
    if left and arrived:
        cost, hops = _bidirectional(
            fstart, findex, fweight, bstart, bindex, bweight,
            leave[:left], leave_d[:left], arrive[:arrived], arrive_d[:arrived],
        )  # fmt: skip
        if hops.size and cost < best:
            first, last = border_rv[hops[0]], border_rv[hops[-1]]
            r = region[first]
            g = s_group[r]
            group = s_members[s_begin[g] : s_begin[g + 1]]
            pred = _search(start, index, weight, offset[r], offset[r + 1], group, first)[1]
            head = _walk(pred, offset[r], first)
            route = np.empty(4 * (head.size + hops.size), np.int64)
            route, size = _append(route, 0, head[::-1])
            for i in range(hops.size - 1):
                a, b = border_rv[hops[i]], border_rv[hops[i + 1]]
                r = region[a]
                if r == region[b]:  # a hop inside r: its kept path, from a's tree
                    lo = offset[r]
                    row = trees[tree_start[hops[i]] : tree_start[hops[i]] + offset[r + 1] - lo]
                    n = 0
                    v = b
                    while v != a:
                        n += 1
                        v = lo + row[v - lo]
                    step = np.empty(n, np.int64)
                    v = b
                    for j in range(n - 1, -1, -1):
                        step[j] = v
                        v = lo + row[v - lo]
                    route, size = _append(route, size, step)
                else:
                    route, size = _append(route, size, np.full(1, b, np.int64))
            r = region[last]
            g = t_group[r]
            group = t_members[t_begin[g] : t_begin[g + 1]]
            pred = _search(rstart, rindex, rweight, offset[r], offset[r + 1], group, last)[1]
            tail = _walk(pred, offset[r], last)
            route, size = _append(route, size, tail[1:])
            return cost, route[:size]
    if inside < 0:
        return np.inf, np.zeros(0, np.int64)
    group = s_members[s_begin[s_group[inside]] : s_begin[s_group[inside] + 1]]
    pred = _search(start, index, weight, offset[inside], offset[inside + 1], group, nearest)[1]
    return best, _walk(pred, offset[inside], nearest)[::-1].copy()
