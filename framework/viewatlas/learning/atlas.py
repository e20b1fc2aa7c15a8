"""VIEWS and ATLAS: the robot's inner model of its workspace (paper, section 3).

VIEWS stores the reference views (RVs) as codes. ATLAS imposes a topology on them: a set of
neighbourhoods, each holding RVs with no heavy change between them, plus its entrances (where
the robot can come from, by one command) and exits (where it can go). An entrance or an exit
is a pair ``{neighbourhood id, RV id}``; a link is one exit and its matching entrance.

ATLAS is a networkx ``DiGraph`` of neighbourhoods (an edge ``A -> B`` for each exit of ``A`` to
``B``); the view graph (RVs as nodes, the command transitions recorded while learning as edges
weighted by their number of commands) is a second ``DiGraph``: G of the GT-model.
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import networkx as nx
import numpy as np
from numpy.typing import NDArray

from viewatlas.core.contracts import Candidates, Code, CodeSelection, Command

FORMAT_VERSION = 1
"""The version of the ``to_dict`` layout; model files record it."""


@dataclass(frozen=True, order=True, slots=True)
class Link:
    """An entrance or an exit: the pair ``{neighbourhood id, RV id}``."""

    neighbourhood: int
    view: int


@dataclass
class Neighbourhood:
    """A set of RVs with no heavy change between them, with its entrances and exits.

    ``views[0]`` is the anchor: the first RV the neighbourhood got.
    """

    id: int
    views: list[int]
    entrances: set[Link] = field(default_factory=set)
    exits: set[Link] = field(default_factory=set)

    @property
    def anchor(self) -> int:
        """The neighbourhood's first RV."""
        return self.views[0]


class AtlasInvariantError(AssertionError):
    """The atlas broke one of its invariants (a bug in the learner, never a user's mistake)."""


class Views:
    """VIEWS: the store of reference views. View ids are never reused.

    Beside each RV's code it keeps, as growable numpy arrays for the batched loop-closure
    search, the neighbourhood that owns it, its compass reading (NaN without one) and the step
    of the flow at which it was read.
    """

    def __init__(self) -> None:
        self.codes: list[Code] = []
        self._owner = np.empty(64, dtype=np.int64)
        self._compass = np.empty(64, dtype=np.float64)
        self._steps = np.empty(64, dtype=np.int64)

    def __len__(self) -> int:
        return len(self.codes)

    def add(self, code: Code, step: int, neighbourhood: int) -> int:
        """Store ``code`` as a new RV owned by ``neighbourhood``; return its id."""
        vid = len(self.codes)
        if vid == self._owner.shape[0]:
            grow = max(64, vid)
            self._owner = np.concatenate([self._owner, np.empty(grow, np.int64)])
            self._compass = np.concatenate([self._compass, np.empty(grow, np.float64)])
            self._steps = np.concatenate([self._steps, np.empty(grow, np.int64)])
        self.codes.append(code)
        self._owner[vid] = neighbourhood
        self._compass[vid] = np.nan if code.compass is None else code.compass
        self._steps[vid] = step
        return vid

    @property
    def owner(self) -> NDArray[np.int64]:
        """The neighbourhood owning each RV (a read-only view of the array)."""
        out = self._owner[: len(self.codes)]
        out.flags.writeable = False
        return out

    @property
    def compass(self) -> NDArray[np.float64]:
        """The compass reading of each RV (radians; NaN without one)."""
        return self._compass[: len(self.codes)]

    @property
    def steps(self) -> NDArray[np.int64]:
        """The step of the flow at which each RV was read."""
        return self._steps[: len(self.codes)]

    def step_of(self, view: int) -> int:
        """The step of the flow at which RV ``view`` was read."""
        return int(self._steps[view])

    def owner_of(self, view: int) -> int:
        """The neighbourhood that owns RV ``view``."""
        return int(self._owner[view])

    def reassign(self, removed: int, kept: int) -> None:
        """Give every RV of neighbourhood ``removed`` to ``kept``."""
        n = len(self.codes)
        owner = self._owner[:n]
        owner[owner == removed] = kept

    def candidates(self, mask: NDArray[np.bool_]) -> Candidates:
        """The RVs selected by ``mask`` as :class:`~viewatlas.core.contracts.Candidates`."""
        ids = np.flatnonzero(mask)
        n = len(self.codes)
        return Candidates(
            ids.astype(np.int64),
            CodeSelection(self.codes, ids),
            self._compass[:n][ids],
            self._steps[:n][ids],
        )

    def nbytes(self) -> int:
        """Bytes held per the codes and arrays (an estimate of the model's memory)."""
        per_code = sum(len(c.symbols) + c.descriptors.nbytes + 64 for c in self.codes)
        return per_code + 24 * len(self.codes)


class Atlas:
    """ATLAS over VIEWS: neighbourhoods, their links, and the view graph G."""

    def __init__(self) -> None:
        self.views = Views()
        self.neighbourhoods: dict[int, Neighbourhood] = {}
        self.graph: nx.DiGraph = nx.DiGraph()
        self.view_graph: nx.DiGraph = nx.DiGraph()
        self.revision = 0
        """Counts the changes to ATLAS and the view graph (what is built on them can tell
        whether it is stale)."""
        self._next_id = 0

    # -- queries ----------------------------------------------------------------------

    def __contains__(self, neighbourhood: object) -> bool:
        return neighbourhood in self.neighbourhoods

    def __iter__(self) -> Iterator[Neighbourhood]:
        return iter(self.neighbourhoods.values())

    def __len__(self) -> int:
        return len(self.neighbourhoods)

    def neighbourhood(self, nid: int) -> Neighbourhood:
        """The neighbourhood ``nid``."""
        return self.neighbourhoods[nid]

    def code(self, view: int) -> Code:
        """The code of RV ``view``."""
        return self.views.codes[view]

    def links(self) -> set[tuple[int, int, int, int]]:
        """Every link as ``(source, source_view, target, target_view)``.

        A link is an exit of ``source`` to ``{target, target_view}`` whose matching entrance of
        ``target`` is ``{source, source_view}``.
        """
        return {
            (source, sv, target, tv)
            for (source, target), data in self.graph.edges.items()
            for sv, tv in data["pairs"]
        }

    # -- changes ----------------------------------------------------------------------

    def new_neighbourhood(self, code: Code, step: int) -> tuple[int, int]:
        """Introduce a neighbourhood whose only RV is ``code``; return (neighbourhood, view)."""
        nid = self._next_id
        self._next_id += 1
        vid = self.views.add(code, step, nid)
        self.neighbourhoods[nid] = Neighbourhood(nid, [vid])
        self.graph.add_node(nid)
        self.view_graph.add_node(vid)
        self.revision += 1
        return nid, vid

    def add_view(self, nid: int, code: Code, step: int) -> int:
        """Add ``code`` to VIEWS as an RV of neighbourhood ``nid``; return its id."""
        vid = self.views.add(code, step, nid)
        self.neighbourhoods[nid].views.append(vid)
        self.view_graph.add_node(vid)
        self.revision += 1
        return vid

    def record_transition(
        self, source_view: int, target_view: int, commands: Sequence[Command] = ()
    ) -> None:
        """Record in the view graph that ``commands`` led the robot from one RV to another.

        The edge keeps the shortest sequence seen: its ``weight`` is the number of commands
        (at least 1; never a coordinate) and ``commands`` holds them as ``(turn, move)`` pairs.
        """
        if source_view == target_view:
            return
        weight = max(1, len(commands))
        edge = self.view_graph.get_edge_data(source_view, target_view)
        if edge is None or weight < edge["weight"]:
            trail = tuple((float(c.turn), float(c.move)) for c in commands)
            self.view_graph.add_edge(source_view, target_view, weight=weight, commands=trail)
            self.revision += 1

    def link(self, source: int, source_view: int, target: int, target_view: int) -> bool:
        """Add an exit of ``source`` to ``{target, target_view}`` and the matching entrance of
        ``target`` from ``{source, source_view}``. Returns whether the link is new."""
        if source == target:
            return False
        exit_, entrance = Link(target, target_view), Link(source, source_view)
        src = self.neighbourhoods[source]
        if exit_ in src.exits and entrance in self.neighbourhoods[target].entrances:
            pairs = self.graph.get_edge_data(source, target, {}).get("pairs", set())
            if (source_view, target_view) in pairs:
                return False
        src.exits.add(exit_)
        self.neighbourhoods[target].entrances.add(entrance)
        if self.graph.has_edge(source, target):
            self.graph.edges[source, target]["pairs"].add((source_view, target_view))
        else:
            self.graph.add_edge(source, target, pairs={(source_view, target_view)})
        self.revision += 1
        return True

    def merge(self, kept: int, removed: int) -> None:
        """Merge neighbourhood ``removed`` into ``kept`` and rewrite every reference to it.

        Links between the two become internal and are dropped.
        """
        if kept == removed:
            raise ValueError("cannot merge a neighbourhood with itself")
        gone = self.neighbourhoods.pop(removed)
        keep = self.neighbourhoods[kept]
        keep.views.extend(gone.views)
        self.views.reassign(removed, kept)
        old_links = self.links()
        for n in self.neighbourhoods.values():
            n.entrances = {_rewrite(link, removed, kept) for link in n.entrances}
            n.exits = {_rewrite(link, removed, kept) for link in n.exits}
        keep.entrances |= {_rewrite(link, removed, kept) for link in gone.entrances}
        keep.exits |= {_rewrite(link, removed, kept) for link in gone.exits}
        keep.entrances = {link for link in keep.entrances if link.neighbourhood != kept}
        keep.exits = {link for link in keep.exits if link.neighbourhood != kept}
        self.graph.remove_node(removed)
        for source, sv, target, tv in old_links:
            source = kept if source == removed else source
            target = kept if target == removed else target
            if source == target:
                continue
            if self.graph.has_edge(source, target):
                self.graph.edges[source, target]["pairs"].add((sv, tv))
            else:
                self.graph.add_edge(source, target, pairs={(sv, tv)})
        self.graph.remove_edges_from([(kept, kept)])
        self.revision += 1

    # -- invariants -------------------------------------------------------------------

    def check(self) -> None:
        """Check every invariant of VIEWS and ATLAS.

        Every entrance and exit refers to an existing neighbourhood and to an RV of it; every
        exit has its matching entrance and the other way round; every RV belongs to exactly one
        neighbourhood, and VIEWS' owner of it agrees; the graph mirrors the links.

        Raises:
            AtlasInvariantError: naming the first broken invariant.
        """
        seen: dict[int, int] = {}
        for nid, n in self.neighbourhoods.items():
            if n.id != nid:
                raise AtlasInvariantError(f"neighbourhood {nid} holds id {n.id}")
            if not n.views:
                raise AtlasInvariantError(f"neighbourhood {nid} has no RV")
            for vid in n.views:
                if vid in seen:
                    raise AtlasInvariantError(f"RV {vid} is in neighbourhoods {seen[vid]}, {nid}")
                seen[vid] = nid
                if self.views.owner_of(vid) != nid:
                    raise AtlasInvariantError(f"RV {vid} of {nid} is owned by another in VIEWS")
        if set(seen) != set(range(len(self.views))):
            missing = sorted(set(range(len(self.views))) - set(seen))
            raise AtlasInvariantError(f"RVs {missing[:5]} belong to no neighbourhood")
        links = self.links()
        for nid, n in self.neighbourhoods.items():
            for link in n.exits | n.entrances:
                if link.neighbourhood not in self.neighbourhoods:
                    raise AtlasInvariantError(f"{nid} refers to missing neighbourhood {link}")
                if seen.get(link.view) != link.neighbourhood:
                    raise AtlasInvariantError(f"{nid} refers to RV {link.view} outside {link}")
                if link.neighbourhood == nid:
                    raise AtlasInvariantError(f"neighbourhood {nid} links to itself")
            for ex in n.exits:
                if not any(
                    s == nid and t == ex.neighbourhood and tv == ex.view for s, _, t, tv in links
                ):
                    raise AtlasInvariantError(f"exit {ex} of {nid} has no matching entrance")
            for en in n.entrances:
                if not any(
                    t == nid and s == en.neighbourhood and sv == en.view for s, sv, t, _ in links
                ):
                    raise AtlasInvariantError(f"entrance {en} of {nid} has no matching exit")
        for source, sv, target, tv in links:
            if Link(target, tv) not in self.neighbourhoods[source].exits:
                raise AtlasInvariantError(f"link {source}->{target} is not an exit of {source}")
            if Link(source, sv) not in self.neighbourhoods[target].entrances:
                raise AtlasInvariantError(f"link {source}->{target} is no entrance of {target}")
        if set(self.graph.nodes) != set(self.neighbourhoods):
            raise AtlasInvariantError("the neighbourhood graph's nodes differ from ATLAS")

    # -- serialisation ----------------------------------------------------------------

    def to_dict(self) -> dict[str, Any]:
        """VIEWS and ATLAS as JSON-compatible data."""
        return {
            "format": FORMAT_VERSION,
            "next_neighbourhood": self._next_id,
            "views": [
                {**c.to_dict(), "step": self.views.step_of(i)}
                for i, c in enumerate(self.views.codes)
            ],
            "neighbourhoods": [
                {
                    "id": n.id,
                    "views": list(n.views),
                    "entrances": sorted([link.neighbourhood, link.view] for link in n.entrances),
                    "exits": sorted([link.neighbourhood, link.view] for link in n.exits),
                }
                for n in self.neighbourhoods.values()
            ],
            "links": sorted(list(link) for link in self.links()),
            "view_graph": sorted(
                [u, v, int(d["weight"]), [list(c) for c in d.get("commands", ())]]
                for u, v, d in self.view_graph.edges(data=True)
            ),
            "view_nodes": sorted(int(v) for v in self.view_graph.nodes),
        }

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> Atlas:
        """The atlas :meth:`to_dict` described.

        Raises:
            KeyError, TypeError, ValueError, IndexError: the data is not such a description,
                or its references do not hold (:func:`_check_references`).
        """
        atlas = cls()
        owner: dict[int, int] = {}
        for n in data["neighbourhoods"]:
            for vid in n["views"]:
                owner[int(vid)] = int(n["id"])
        for i, v in enumerate(data["views"]):
            atlas.views.add(Code.from_dict(v), int(v["step"]), owner[i])
        for n in data["neighbourhoods"]:
            nid = int(n["id"])
            atlas.neighbourhoods[nid] = Neighbourhood(
                nid,
                [int(v) for v in n["views"]],
                {Link(int(a), int(b)) for a, b in n["entrances"]},
                {Link(int(a), int(b)) for a, b in n["exits"]},
            )
            atlas.graph.add_node(nid)
        for source, sv, target, tv in data["links"]:
            if atlas.graph.has_edge(source, target):
                atlas.graph.edges[source, target]["pairs"].add((int(sv), int(tv)))
            else:
                atlas.graph.add_edge(int(source), int(target), pairs={(int(sv), int(tv))})
        atlas.view_graph.add_nodes_from(int(v) for v in data["view_nodes"])
        for u, v, w, *rest in data["view_graph"]:
            trail = tuple((float(t), float(m)) for t, m in rest[0]) if rest else ()
            atlas.view_graph.add_edge(int(u), int(v), weight=int(w), commands=trail)
        atlas._next_id = int(data["next_neighbourhood"])
        _check_references(atlas)
        return atlas


def _check_references(atlas: Atlas) -> None:
    """The references of a restored atlas, each in linear time: every RV belongs to one
    neighbourhood and was read at a step >= 0, every link joins existing neighbourhoods and
    RVs, the view graph's nodes are RVs, and new neighbourhood ids come after the existing.

    Raises:
        ValueError: naming the first reference that does not hold.
    """
    count = len(atlas.views)
    seen: set[int] = set()
    for nid, n in atlas.neighbourhoods.items():
        if not n.views:
            raise ValueError(f"neighbourhood {nid} has no RV")
        for vid in n.views:
            if not 0 <= vid < count or vid in seen:
                raise ValueError(f"neighbourhood {nid} lists RV {vid}, which is not its own")
            seen.add(vid)
        for link in n.exits | n.entrances:
            other = atlas.neighbourhoods.get(link.neighbourhood)
            if other is None or link.view not in other.views:
                raise ValueError(f"neighbourhood {nid} links to a missing RV {link}")
    if len(seen) != count:
        raise ValueError(f"{count - len(seen)} RVs belong to no neighbourhood")
    steps = atlas.views.steps
    if count and int(steps.min()) < 0:
        raise ValueError(f"an RV was read at step {int(steps.min())}")
    for source, target in atlas.graph.edges:
        if source not in atlas.neighbourhoods or target not in atlas.neighbourhoods:
            raise ValueError(f"the link {source}->{target} joins a missing neighbourhood")
    if any(not 0 <= int(v) < count for v in atlas.view_graph.nodes):
        raise ValueError("the view graph holds an RV that VIEWS does not")
    if atlas.neighbourhoods and atlas._next_id <= max(atlas.neighbourhoods):
        raise ValueError(f"next_neighbourhood {atlas._next_id} is an existing id or below")


def _rewrite(link: Link, removed: int, kept: int) -> Link:
    return Link(kept, link.view) if link.neighbourhood == removed else link
