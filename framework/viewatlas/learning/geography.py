"""The GT-model {G, T} over a learned atlas (paper, section 2.1; ``docs/navigation.md``).

G is the view graph: RVs as nodes, the command transitions recorded while learning as edges
weighted by their number of commands. T is the geography over G: its source is the root
``world``; below it are the regions, then the neighbourhoods, then G's nodes (the RVs).

There are two kinds of regions:

- **districts**, made automatically by grouping neighbourhoods with networkx's Louvain
  community detection on the neighbourhood graph (weighted by the number of links), so that
  every atlas has a hierarchy. They partition the neighbourhoods, and the espp dynamic
  programme (:class:`~viewatlas.learning.espp.BorderTables`) works over them.
- **named regions**, given by a user ("kitchen", "corridor") as sets of neighbourhoods. They
  may overlap districts and each other: T is then the rooted directed graph of the paper's
  definition rather than a tree.

A node of T is written ``world``, ``n<id>`` (a neighbourhood), ``v<id>`` (an RV) or a region's
name; :meth:`GTModel.resolve` turns it into the RVs under it.
"""

from __future__ import annotations

import math
import re
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, replace
from typing import Any

import networkx as nx

from viewatlas.core.errors import UserError
from viewatlas.learning.atlas import Atlas
from viewatlas.learning.espp import BorderTables, Route, espp_baseline
from viewatlas.learning.model import CORRUPT_CONTENT, Model, ModelError

ROOT = "world"
"""The name of T's source: the whole workspace."""

DISTRICT_PREFIX = "district-"
"""Automatic regions are named ``district-1``, ``district-2``, ... in order of their smallest
neighbourhood id."""

GEOGRAPHY_KEY = "geography"
"""The key of T's regions in the model file's ``extra`` table."""

WEIGHTS = {"commands": "weight", "transitions": "transitions"}
"""What an edge of G costs in espp: its number of commands (the default), or 1 per
transition; never a coordinate. Maps each choice to the edge attribute that holds it."""

GEOGRAPHY_VERSION = 1
"""The version of :meth:`Geography.to_dict`'s layout (kept in the model's ``extra``)."""

_RESERVED = re.compile(r"^(?:[nv]\d+|world|district-\d+)$")
_NODE = re.compile(r"^([nv])(\d+)$")


class GeographyError(UserError):
    """A node of T is unknown, a region name is invalid, or a route cannot be asked."""


@dataclass(frozen=True)
class Region:
    """A node of T above the neighbourhoods.

    Attributes:
        name: its name (a district's is ``district-<k>``).
        neighbourhoods: the neighbourhood ids it holds, sorted.
        named: whether a user named it (``False`` for a district).
    """

    name: str
    neighbourhoods: tuple[int, ...]
    named: bool


@dataclass(frozen=True)
class RouteAnswer:
    """The answer to an espp query: the cheapest path in G from a node under A to one under B.

    Attributes:
        cost: the sum of the edge weights (commands, by default).
        views: the RVs along the path.
        neighbourhoods: the neighbourhoods the path passes through, in order.
        commands: per edge of the path, the commands recorded on it, as ``(turn, move)``.
    """

    cost: float
    views: tuple[int, ...]
    neighbourhoods: tuple[int, ...]
    commands: tuple[tuple[tuple[float, float], ...], ...]

    def to_dict(self) -> dict[str, Any]:
        """The answer as JSON-compatible data (turns in degrees)."""
        return {
            "cost": self.cost,
            "neighbourhoods": list(self.neighbourhoods),
            "views": list(self.views),
            "commands": [
                [{"turn_deg": math.degrees(t), "move": m} for t, m in edge]
                for edge in self.commands
            ],
        }


def group_neighbourhoods(
    graph: nx.DiGraph, seed: int, resolution: float = 1.0
) -> list[tuple[int, ...]]:
    """Group the neighbourhoods of ``graph`` (ATLAS's neighbourhood graph) into districts.

    Louvain community detection on the undirected graph weighted by the number of links
    between two neighbourhoods; a neighbourhood without links is a district of its own.

    Returns:
        The districts as sorted tuples of neighbourhood ids, in order of their smallest id.
    """
    undirected = nx.Graph()
    undirected.add_nodes_from(graph.nodes)
    for source, target, data in graph.edges(data=True):
        weight = len(data.get("pairs", ())) or 1
        if undirected.has_edge(source, target):
            undirected.edges[source, target]["weight"] += weight
        else:
            undirected.add_edge(source, target, weight=weight)
    if not undirected.number_of_nodes():
        return []
    communities = nx.community.louvain_communities(
        undirected, weight="weight", resolution=resolution, seed=seed
    )
    return sorted((tuple(sorted(int(n) for n in c)) for c in communities), key=lambda c: c[0])


def check_region_name(name: str) -> str:
    """Return ``name`` if a user may give it to a region.

    Raises:
        GeographyError: it is empty, has surrounding spaces, or looks like another node of T
            (``world``, ``n<id>``, ``v<id>``, ``district-<k>``).
    """
    if not name or name != name.strip():
        raise GeographyError(f"region name {name!r} must be non-empty, without outer spaces.")
    if _RESERVED.match(name):
        raise GeographyError(
            f"region name {name!r} is reserved: world, n<id>, v<id> and district-<k> name "
            "other nodes of T."
        )
    return name


class Geography:
    """T's regions: the districts (a partition of the neighbourhoods) and the named regions."""

    def __init__(self, districts: Sequence[Region], named: Sequence[Region] = ()) -> None:
        self.districts = list(districts)
        self.named = list(named)

    @classmethod
    def automatic(cls, atlas: Atlas, seed: int, resolution: float = 1.0) -> Geography:
        """Districts grouped by :func:`group_neighbourhoods`, no named region."""
        groups = group_neighbourhoods(atlas.graph, seed, resolution)
        return cls(
            [Region(f"{DISTRICT_PREFIX}{k}", g, False) for k, g in enumerate(groups, start=1)]
        )

    @property
    def regions(self) -> list[Region]:
        """Every region: the districts, then the named regions."""
        return [*self.districts, *self.named]

    def region(self, name: str) -> Region | None:
        """The region called ``name``, or ``None``."""
        for r in self.regions:
            if r.name == name:
                return r
        return None

    def with_named(self, name: str, neighbourhoods: Iterable[int]) -> Geography:
        """A copy with the named region ``name`` holding ``neighbourhoods`` (replacing any
        region of that name).

        Raises:
            GeographyError: the name is reserved, or no neighbourhood is given.
        """
        check_region_name(name)
        ids = tuple(sorted({int(n) for n in neighbourhoods}))
        if not ids:
            raise GeographyError(f"region {name!r} would hold no neighbourhood.")
        named = [r for r in self.named if r.name != name]
        named.append(Region(name, ids, True))
        return Geography(self.districts, named)

    def fitted(self, atlas: Atlas, seed: int) -> Geography:
        """The regions brought up to date with ``atlas`` (after it grew or merged).

        Neighbourhoods that no longer exist are dropped from every region. If that leaves
        the districts no longer a partition of the atlas (a new neighbourhood, an emptied
        district), the districts are grouped again.
        """
        alive = set(atlas.neighbourhoods)
        named = [
            Region(r.name, kept, True)
            for r in self.named
            if (kept := tuple(n for n in r.neighbourhoods if n in alive))
        ]
        districts = [
            Region(r.name, kept, False)
            for r in self.districts
            if (kept := tuple(n for n in r.neighbourhoods if n in alive))
        ]
        covered = [n for r in districts for n in r.neighbourhoods]
        if len(districts) != len(self.districts) or set(covered) != alive:
            districts = Geography.automatic(atlas, seed).districts
        return Geography(districts, named)

    def tree(self, atlas: Atlas) -> nx.DiGraph:
        """T as a networkx ``DiGraph`` of inclusions, from ``world`` down to the RVs.

        Nodes are ``world``, the region names, ``n<id>`` and ``v<id>``.
        """
        t = nx.DiGraph()
        t.add_node(ROOT)
        for r in self.regions:
            t.add_edge(ROOT, r.name)
            for nid in r.neighbourhoods:
                t.add_edge(r.name, f"n{nid}")
        for n in atlas:
            for vid in n.views:
                t.add_edge(f"n{n.id}", f"v{vid}")
        return t

    def to_dict(self) -> dict[str, Any]:
        """The regions as JSON-compatible data."""
        return {
            "version": GEOGRAPHY_VERSION,
            "districts": [
                {"name": r.name, "neighbourhoods": list(r.neighbourhoods)} for r in self.districts
            ],
            "named": [
                {"name": r.name, "neighbourhoods": list(r.neighbourhoods)} for r in self.named
            ],
        }

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> Geography:
        """The regions :meth:`to_dict` described.

        Raises:
            KeyError, TypeError, ValueError: ``data`` is not such a description.
        """
        if data.get("version") != GEOGRAPHY_VERSION:
            raise ValueError(f"geography version {data.get('version')!r}")

        def regions(key: str, named: bool) -> list[Region]:
            return [
                Region(str(r["name"]), tuple(sorted(int(n) for n in r["neighbourhoods"])), named)
                for r in data[key]
            ]

        return cls(regions("districts", False), regions("named", True))


class GTModel:
    """G, T, and the two espp solvers over them.

    The dynamic programme's tables follow the atlas: a query first checks
    :attr:`Atlas.revision` and brings the regions and the tables up to date if it changed.

    Args:
        atlas: the learned atlas (G is its view graph).
        geography: T's regions; by default districts grouped automatically.
        seed: the seed of the automatic grouping.
        weight: what an edge costs, a key of :data:`WEIGHTS`.

    Raises:
        GeographyError: the atlas is empty, or ``weight`` is unknown.
    """

    def __init__(
        self,
        atlas: Atlas,
        geography: Geography | None = None,
        seed: int = 0,
        weight: str = "commands",
    ) -> None:
        if not len(atlas.views):
            raise GeographyError("the atlas is empty: it has no reference view.")
        if weight not in WEIGHTS:
            raise GeographyError(
                f"unknown edge weight {weight!r}: use {' or '.join(sorted(WEIGHTS))}."
            )
        self.atlas = atlas
        self.seed = seed
        self.weight = WEIGHTS[weight]
        self._mark_transitions()
        self.geography = (geography or Geography.automatic(atlas, seed)).fitted(atlas, seed)
        self._tables = BorderTables(atlas.view_graph, self._partition(), self.weight)
        self._revision = atlas.revision

    def _mark_transitions(self) -> None:
        if self.weight == WEIGHTS["transitions"]:
            nx.set_edge_attributes(self.atlas.view_graph, 1, self.weight)

    @property
    def graph(self) -> nx.DiGraph:
        """G: the view graph."""
        return self.atlas.view_graph

    def _partition(self) -> dict[str, set[int]]:
        atlas = self.atlas
        return {
            r.name: {v for nid in r.neighbourhoods for v in atlas.neighbourhood(nid).views}
            for r in self.geography.districts
        }

    def refresh(self) -> int:
        """Bring T's regions and the DP's tables up to date with the atlas.

        Returns:
            How many districts' tables were recomputed (0 when nothing changed).
        """
        if self.atlas.revision == self._revision:
            return 0
        self.geography = self.geography.fitted(self.atlas, self.seed)
        self._revision = self.atlas.revision
        self._mark_transitions()
        return self._tables.update(self.atlas.view_graph, self._partition())

    def name_region(self, name: str, neighbourhoods: Iterable[int]) -> Region:
        """Name a region holding ``neighbourhoods``; return it.

        Raises:
            GeographyError: the name is reserved, or a neighbourhood does not exist.
        """
        ids = sorted({int(n) for n in neighbourhoods})
        missing = [n for n in ids if n not in self.atlas]
        if missing:
            raise GeographyError(f"the atlas has no neighbourhood {missing[0]}.")
        self.geography = self.geography.with_named(name, ids)
        region = self.geography.region(name)
        assert region is not None
        return region

    def resolve(self, node: str) -> frozenset[int]:
        """The RVs under ``node`` of T (``world``, a region's name, ``n<id>`` or ``v<id>``).

        Raises:
            GeographyError: no such node, naming what exists.
        """
        self.refresh()
        atlas = self.atlas
        if node == ROOT:
            return frozenset(range(len(atlas.views)))
        match = _NODE.match(node)
        if match:
            kind, number = match.group(1), int(match.group(2))
            if kind == "v":
                if number >= len(atlas.views):
                    raise GeographyError(
                        f"there is no RV {number}: the atlas holds RVs v0 to "
                        f"v{len(atlas.views) - 1}."
                    )
                return frozenset({number})
            if number not in atlas:
                raise GeographyError(
                    f"there is no neighbourhood {number} (it may have been merged): the atlas "
                    f"has n{', n'.join(str(n) for n in sorted(atlas.neighbourhoods))}."
                )
            return frozenset(atlas.neighbourhood(number).views)
        region = self.geography.region(node)
        if region is None:
            names = ", ".join(r.name for r in self.geography.regions)
            raise GeographyError(
                f"{node!r} is not a node of T: give world, n<id>, v<id> or a region ({names})."
            )
        return frozenset(v for nid in region.neighbourhoods for v in atlas.neighbourhood(nid).views)

    def route(self, source: str, target: str, solver: str = "dp") -> RouteAnswer | None:
        """espp(source, target): the cheapest path in G from any RV under ``source`` to any
        RV under ``target``; ``None`` when there is none.

        Args:
            source: a node of T (see :meth:`resolve`): where the route may start.
            target: a node of T: where it may end.
            solver: ``"dp"`` (the dynamic programme over T) or ``"baseline"`` (one Dijkstra
                from a virtual source).

        Raises:
            GeographyError: an unknown node or solver.
        """
        return self.route_views(self.resolve(source), self.resolve(target), solver)

    def route_views(
        self, sources: Iterable[int], targets: Iterable[int], solver: str = "dp"
    ) -> RouteAnswer | None:
        """espp between two sets of RVs (see :meth:`route`)."""
        self.refresh()
        if solver == "dp":
            found = self._tables.route(sources, targets)
        elif solver == "baseline":
            found = espp_baseline(self.graph, sources, targets, self.weight)
        else:
            raise GeographyError(f"unknown espp solver {solver!r}: use dp or baseline.")
        return None if found is None else self._answer(found)

    def _answer(self, route: Route) -> RouteAnswer:
        owner = self.atlas.views.owner
        neighbourhoods: list[int] = []
        for v in route.views:
            nid = int(owner[v])
            if not neighbourhoods or neighbourhoods[-1] != nid:
                neighbourhoods.append(nid)
        graph = self.graph
        commands = tuple(
            tuple(graph.edges[u, v].get("commands", ()))
            for u, v in zip(route.views, route.views[1:], strict=False)
        )
        return RouteAnswer(route.cost, tuple(route.views), tuple(neighbourhoods), commands)

    def describe(self) -> dict[str, Any]:
        """The model as ``viewatlas atlas --json`` prints it."""
        self.refresh()
        return {
            "neighbourhoods": [
                {
                    "id": n.id,
                    "views": len(n.views),
                    "entrances": sorted([e.neighbourhood, e.view] for e in n.entrances),
                    "exits": sorted([e.neighbourhood, e.view] for e in n.exits),
                }
                for n in sorted(self.atlas, key=lambda n: n.id)
            ],
            "regions": [
                {"name": r.name, "named": r.named, "neighbourhoods": list(r.neighbourhoods)}
                for r in self.geography.regions
            ],
        }


def gt_model(model: Model, atlas: Atlas | None = None, weight: str = "commands") -> GTModel:
    """The GT-model of a model file: its atlas (or ``atlas``, already read from it), and the
    regions saved with it (districts are grouped with the model's seed when it has none).

    Raises:
        ModelError: the atlas or the saved regions are corrupt.
        GeographyError: the atlas is empty.
    """
    if atlas is None:
        try:
            atlas = Atlas.from_dict(model.learner["atlas"])
        except CORRUPT_CONTENT as exc:
            raise ModelError(f"the model's atlas is incomplete or corrupt: {exc}.") from None
    seed = model.config.get("seed", 0)
    if not isinstance(seed, int) or isinstance(seed, bool):
        raise ModelError(f"the model's config.seed is {seed!r}, not an integer.")
    saved = model.extra.get(GEOGRAPHY_KEY)
    geography = None
    if saved is not None:
        try:
            geography = Geography.from_dict(saved)
        except CORRUPT_CONTENT as exc:
            raise ModelError(f"the model's regions are corrupt: {exc}.") from None
    try:
        return GTModel(atlas, geography, seed, weight)
    except CORRUPT_CONTENT as exc:
        raise ModelError(f"the model's atlas or regions are inconsistent: {exc}.") from None


def with_geography(model: Model, gt: GTModel) -> Model:
    """``model`` with ``gt``'s regions saved in it."""
    return replace(model, extra={**model.extra, GEOGRAPHY_KEY: gt.geography.to_dict()})
