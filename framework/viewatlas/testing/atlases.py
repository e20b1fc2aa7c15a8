"""Synthetic atlases with the structure of learned ones, for the espp tests and benchmark.

A learned atlas is a view graph G of reference views (RVs) grouped into neighbourhoods of 3 to
10 RVs. Inside a neighbourhood the RVs form a directed chain (the robot drove through them),
some steps recorded both ways, some chains closed into a loop, a few shortcuts. Neighbourhoods
are joined by links (an exit RV in the later half of one chain to an entrance RV in the earlier
half of the next, 1 to 3 commands), most both ways, some one-way (never a link the robot must
have crossed back, such as a dead end's door). The neighbourhoods lie on a plan of cells:

- ``"building"``: a corridor grid (every :data:`CORRIDOR_PERIOD`-th row and column of cells is
  corridor) with suites of rooms between the corridors; a suite is a random tree of rooms with
  one or two doors onto the corridors, so most neighbourhoods have 2 to 4 links;
- ``"lattice"``: every cell a neighbourhood, each joined to each of its four lattice
  neighbours with probability 0.75 (about 3 links a neighbourhood): no corridors, so the cuts
  between regions are larger.

The atlas is the connected block of cells nearest the plan's centre, grown in breadth-first
order, so it is one piece (or ``components`` pieces). Regions group neighbourhoods with
``nx.community.louvain_communities`` over the undirected neighbourhood graph, as a learned
atlas's geography does; at the default resolution they hold about ``sqrt(views)`` RVs.
Everything is deterministic from the seed.

Example:
    >>> atlas = synthetic_atlas(500, seed=1)
    >>> atlas.graph.number_of_nodes(), len(set(atlas.neighbourhood.values())) > 40
    (500, True)
    >>> sorted(set().union(*atlas.regions.values())) == sorted(atlas.graph)
    True
"""

from __future__ import annotations

import itertools
import math
from typing import NamedTuple

import networkx as nx
import numpy as np

LAYOUTS = ("building", "lattice")
"""The plans :func:`synthetic_atlas` lays neighbourhoods out on."""

CORRIDOR_PERIOD = 4
"""In a building, every fourth row and column of cells is corridor."""

MIN_VIEWS, MAX_VIEWS = 3, 10
"""RVs a neighbourhood holds."""

DEFAULT_RESOLUTION = 8.0
"""Louvain's resolution for grouping neighbourhoods into regions: about ``sqrt(views)`` RVs a
region, the fastest espp queries measured (``docs/espp.md``)."""

Cell = tuple[int, int]


class SyntheticAtlas(NamedTuple):
    """A synthetic atlas: G, the neighbourhood of each RV, and the regions of T.

    Attributes:
        graph: the view graph, RV ids ``0 .. n-1``, each edge with an int ``"weight"`` (1-3).
        neighbourhood: the neighbourhood id of each RV.
        regions: region name to the set of its RVs, a partition of the RVs.
    """

    graph: nx.DiGraph
    neighbourhood: dict[int, int]
    regions: dict[str, set[int]]

    def neighbourhoods(self) -> dict[int, set[int]]:
        """Neighbourhood id to the set of its RVs."""
        out: dict[int, set[int]] = {}
        for view, nid in self.neighbourhood.items():
            out.setdefault(nid, set()).add(view)
        return out


def synthetic_atlas(
    views: int,
    seed: int = 0,
    *,
    layout: str = "building",
    one_way: float = 0.1,
    components: int = 1,
    resolution: float = DEFAULT_RESOLUTION,
) -> SyntheticAtlas:
    """A synthetic atlas of exactly ``views`` RVs.

    Args:
        views: the number of RVs, at least ``MIN_VIEWS * components``.
        seed: drives every random choice (the plan, the chains, the weights, Louvain).
        layout: ``"building"`` or ``"lattice"`` (see the module's docstring).
        one_way: the share of links recorded in one direction only.
        components: how many separate atlases of about ``views / components`` RVs to join
            into one graph with no edge between them (unreachable pairs).
        resolution: Louvain's resolution; above 1 gives smaller regions.

    Returns:
        The graph, the neighbourhood of each RV and the regions.

    Raises:
        ValueError: an unknown layout, or too few views for the components.
    """
    if layout not in LAYOUTS:
        raise ValueError(f"unknown layout {layout!r}: choose one of {', '.join(LAYOUTS)}")
    if components < 1 or views < MIN_VIEWS * components:
        raise ValueError(f"{views} views cannot make {components} atlases of 3 RVs or more")
    rng = np.random.default_rng(seed)
    graph = nx.DiGraph()
    neighbourhood: dict[int, int] = {}
    plan = nx.Graph()
    share = [views // components + (i < views % components) for i in range(components)]
    for part in share:
        _add_component(graph, neighbourhood, plan, part, layout, one_way, rng)
    communities = nx.community.louvain_communities(plan, resolution=resolution, seed=seed)
    members: dict[int, set[int]] = {}
    for view, nid in neighbourhood.items():
        members.setdefault(nid, set()).add(view)
    ordered = sorted(communities, key=min)
    width = len(str(len(ordered)))
    regions = {
        f"region-{i:0{width}d}": set().union(*(members[nid] for nid in group))
        for i, group in enumerate(ordered)
    }
    return SyntheticAtlas(graph, neighbourhood, regions)


def _add_component(
    graph: nx.DiGraph,
    neighbourhood: dict[int, int],
    plan: nx.Graph,
    views: int,
    layout: str,
    one_way: float,
    rng: np.random.Generator,
) -> None:
    """Add one connected atlas of ``views`` RVs to ``graph`` (ids after those already there)."""
    count = max(1, min(views // MIN_VIEWS, round(views / 6.5)))
    cells = _plan(count, layout, rng)
    sizes = _sizes(len(cells), views, rng)
    first_nid = len(plan)
    nid_of = {cell: first_nid + i for i, cell in enumerate(cells)}
    views_of: dict[int, list[int]] = {}
    next_view = graph.number_of_nodes()
    for cell, size in zip(cells, sizes, strict=True):
        nid = nid_of[cell]
        ids = list(range(next_view, next_view + int(size)))
        next_view += int(size)
        views_of[nid] = ids
        plan.add_node(nid)
        for v in ids:
            neighbourhood[v] = nid
        _chain(graph, ids, rng)
    # The robot crossed a bridge of the plan (the door of a dead end) both ways, or it could
    # not have come back: only links on a cycle of the plan may be one-way.
    bridges = {frozenset(edge) for edge in nx.bridges(cells)}
    for a, b in cells.edges:
        na, nb = nid_of[a], nid_of[b]
        plan.add_edge(na, nb)
        if rng.random() < one_way and frozenset((a, b)) not in bridges:
            if rng.random() < 0.5:
                na, nb = nb, na
            _link(graph, views_of[na], views_of[nb], rng)
        else:
            _link(graph, views_of[na], views_of[nb], rng)
            _link(graph, views_of[nb], views_of[na], rng)


def _chain(graph: nx.DiGraph, ids: list[int], rng: np.random.Generator) -> None:
    """The RVs of one neighbourhood: a directed chain, some steps both ways, maybe a loop."""
    graph.add_nodes_from(ids)
    for a, b in itertools.pairwise(ids):
        graph.add_edge(a, b, weight=int(rng.integers(1, 4)))
        if rng.random() < 0.6:
            graph.add_edge(b, a, weight=int(rng.integers(1, 4)))
    if len(ids) > 2 and rng.random() < 0.5:
        graph.add_edge(ids[-1], ids[0], weight=int(rng.integers(1, 4)))
    if len(ids) > 3 and rng.random() < 0.3:
        i = int(rng.integers(0, len(ids) - 2))
        graph.add_edge(ids[i], ids[i + 2], weight=int(rng.integers(1, 4)))


def _link(
    graph: nx.DiGraph, source: list[int], target: list[int], rng: np.random.Generator
) -> None:
    """A link from an exit RV of one neighbourhood to an entrance RV of another.

    The robot leaves a neighbourhood from the later half of its chain and enters the next in
    the earlier half, so the chain's forward steps lead from any entrance to any exit.
    """
    late, early = source[len(source) // 2 :], target[: (len(target) + 1) // 2]
    exit_ = late[int(rng.integers(0, len(late)))]
    entrance = early[int(rng.integers(0, len(early)))]
    graph.add_edge(exit_, entrance, weight=int(rng.integers(1, 4)))


def _plan(count: int, layout: str, rng: np.random.Generator) -> nx.Graph:
    """``count`` connected cells of a plan and their adjacencies, grown from the centre."""
    side = 3 * math.isqrt(count) + 2 * CORRIDOR_PERIOD + 4
    full = _building(side, rng) if layout == "building" else _lattice(side, rng)
    middle = (side // 2 // CORRIDOR_PERIOD) * CORRIDOR_PERIOD
    largest = max(nx.connected_components(full), key=len)
    start = min(largest, key=lambda c: (abs(c[0] - middle) + abs(c[1] - middle), c))
    chosen = [start, *(v for _, v in nx.bfs_edges(full, start))][:count]
    if len(chosen) < count:  # pragma: no cover - the plan is sized to hold them
        raise AssertionError(f"plan of {side}^2 cells holds only {len(chosen)} of {count}")
    result: nx.Graph = full.subgraph(chosen).copy()
    return result


def _lattice(side: int, rng: np.random.Generator) -> nx.Graph:
    """A square lattice of cells, each adjacency kept with probability 0.75."""
    plan = nx.Graph()
    for x in range(side):
        for y in range(side):
            plan.add_node((x, y))
            if x and rng.random() < 0.75:
                plan.add_edge((x - 1, y), (x, y))
            if y and rng.random() < 0.75:
                plan.add_edge((x, y - 1), (x, y))
    return plan


def _building(side: int, rng: np.random.Generator) -> nx.Graph:
    """Corridors on every :data:`CORRIDOR_PERIOD`-th row and column, suites of rooms between.

    Each suite (the room cells between four corridors) is a random spanning tree of its cells
    with one door onto a corridor, two doors for 40 % of the suites.
    """
    p = CORRIDOR_PERIOD

    def corridor(c: Cell) -> bool:
        return c[0] % p == 0 or c[1] % p == 0

    plan = nx.Graph()
    for x in range(side):
        for y in range(side):
            plan.add_node((x, y))
            if x and corridor((x, y)) and corridor((x - 1, y)):
                plan.add_edge((x - 1, y), (x, y))
            if y and corridor((x, y)) and corridor((x, y - 1)):
                plan.add_edge((x, y - 1), (x, y))
    for bx in range(0, side - p, p):
        for by in range(0, side - p, p):
            rooms = [(bx + i, by + j) for i in range(1, p) for j in range(1, p)]
            suite = nx.Graph()
            suite.add_nodes_from(rooms)
            for x, y in rooms:
                for other in ((x + 1, y), (x, y + 1)):
                    if other in suite:
                        suite.add_edge((x, y), other, weight=float(rng.random()))
            plan.add_edges_from(nx.minimum_spanning_edges(suite, data=False))
            doors = [
                (room, near)
                for room in rooms
                for near in (
                    (room[0] - 1, room[1]),
                    (room[0] + 1, room[1]),
                    (room[0], room[1] - 1),
                    (room[0], room[1] + 1),
                )
                if corridor(near)
            ]
            picks = rng.choice(len(doors), size=2 if rng.random() < 0.4 else 1, replace=False)
            plan.add_edges_from(doors[int(i)] for i in picks)
    return plan


def _sizes(count: int, views: int, rng: np.random.Generator) -> list[int]:
    """``count`` neighbourhood sizes in ``[MIN_VIEWS, MAX_VIEWS]`` that sum to ``views``."""
    sizes = rng.integers(MIN_VIEWS, MAX_VIEWS + 1, size=count)
    while (excess := int(sizes.sum()) - views) != 0:
        room = sizes > MIN_VIEWS if excess > 0 else sizes < MAX_VIEWS
        candidates = np.flatnonzero(room)
        picks = rng.choice(candidates, size=min(abs(excess), len(candidates)), replace=False)
        sizes[picks] += -1 if excess > 0 else 1
    return [int(s) for s in sizes]
