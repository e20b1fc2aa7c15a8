"""espp: the baseline and the dynamic programme over T agree, on synthetic atlases with the
structure of learned ones, as the atlas changes, and on bad input; the compiled dynamic
programme gives the very routes of its networkx version (``tests/espp_reference.py``)."""

from __future__ import annotations

import doctest
import itertools
import random
from collections.abc import Collection, Iterable
from functools import cache

import networkx as nx
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from espp_reference import ReferenceBorderTables
from viewatlas.learning import espp
from viewatlas.learning.espp import BorderTables, Route, espp_baseline
from viewatlas.testing import atlases
from viewatlas.testing.atlases import SyntheticAtlas, synthetic_atlas

ATLASES = {
    "building-400": dict(views=400, seed=0),
    "building-1500-one-way": dict(views=1500, seed=1, one_way=0.3),
    "lattice-800": dict(views=800, seed=2, layout="lattice"),
    "building-900-three-parts": dict(views=900, seed=3, components=3),
    "lattice-1200-half-one-way": dict(views=1200, seed=4, layout="lattice", one_way=0.5),
}
QUERIES_PER_ATLAS = 450


@cache
def atlas(name: str) -> SyntheticAtlas:
    return synthetic_atlas(**ATLASES[name])  # type: ignore[arg-type]


def check_route(
    graph: nx.DiGraph, route: Route, sources: Collection[int], targets: Collection[int]
) -> None:
    """``route`` is a path of G from a source to a target whose weights sum to its cost."""
    assert route.views[0] in sources and route.views[-1] in targets
    for u, v in itertools.pairwise(route.views):
        assert graph.has_edge(u, v), f"{u} -> {v} is not an edge of G"
    total = sum(graph.edges[u, v].get("weight", 1) for u, v in itertools.pairwise(route.views))
    assert total == pytest.approx(route.cost)


def check_agree(
    graph: nx.DiGraph, tables: BorderTables, sources: Iterable[int], targets: Iterable[int]
) -> Route | None:
    """Both solvers give the same cost (or both ``None``) and valid routes; the baseline's."""
    src, tgt = set(sources), set(targets)
    expected = espp_baseline(graph, src, tgt)
    got = tables.route(src, tgt)
    if expected is None or got is None:
        assert expected is None and got is None, (sorted(src)[:5], sorted(tgt)[:5], expected, got)
        return None
    assert got.cost == pytest.approx(expected.cost)
    check_route(graph, expected, src, tgt)
    check_route(graph, got, src, tgt)
    return expected


def random_queries(
    a: SyntheticAtlas, count: int, rng: random.Random
) -> list[tuple[set[int], set[int]]]:
    """A mix of single RVs, whole neighbourhoods, whole regions and random subsets."""
    views = sorted(a.graph)
    hoods = [sorted(h) for _, h in sorted(a.neighbourhoods().items())]
    regions = [sorted(r) for _, r in sorted(a.regions.items())]

    def pick(kind: int) -> set[int]:
        if kind == 0:
            return {rng.choice(views)}
        if kind == 1:
            return set(rng.choice(hoods))
        if kind == 2:
            return set(rng.choice(regions))
        return set(rng.sample(views, rng.randint(2, 12)))

    return [(pick(rng.randrange(4)), pick(rng.randrange(4))) for _ in range(count)]


@pytest.mark.parametrize("name", ATLASES)
def test_the_solvers_agree_on_random_queries(name: str) -> None:
    a = atlas(name)
    tables = BorderTables(a.graph, a.regions)
    assert tables.borders > 0 and tables.stats()["regions"] == len(a.regions) > 1
    rng = random.Random(name)
    found = [check_agree(a.graph, tables, s, t) for s, t in random_queries(a, 400, rng)]
    rv_pairs = [({rng.choice(list(a.graph))}, {rng.choice(list(a.graph))}) for _ in range(50)]
    found += [check_agree(a.graph, tables, s, t) for s, t in rv_pairs]
    assert len(found) == QUERIES_PER_ATLAS
    assert sum(r is not None for r in found) > 100
    assert any(r is not None and r.cost > 0 and len(r.views) > 20 for r in found)


def test_unreachable_pairs_are_none_for_both() -> None:
    # Across separate parts and against one-way links: counted over the random queries of
    # the atlases that have them, so the agreement test above cannot pass vacuously.
    unreachable = 0
    for name in ("building-900-three-parts", "lattice-1200-half-one-way"):
        a = atlas(name)
        tables = BorderTables(a.graph, a.regions)
        for s, t in random_queries(a, 150, random.Random(7)):
            if check_agree(a.graph, tables, s, t) is None:
                unreachable += 1
    assert unreachable >= 30


def one_way_chain(length: int = 30, region: int = 5) -> tuple[nx.DiGraph, dict[str, set[int]]]:
    graph = nx.DiGraph()
    graph.add_weighted_edges_from((i, i + 1, 1 + i % 3) for i in range(length - 1))
    regions = {f"r{k}": set(range(k, min(k + region, length))) for k in range(0, length, region)}
    return graph, regions


def test_a_one_way_chain_is_routed_forwards_only() -> None:
    graph, regions = one_way_chain()
    tables = BorderTables(graph, regions)
    for i, j in itertools.product(range(30), repeat=2):
        route = check_agree(graph, tables, [i], [j])
        if i <= j:
            assert route is not None and route.views == tuple(range(i, j + 1))
        else:
            assert route is None


def test_sources_and_targets_sharing_a_node_cost_nothing() -> None:
    a = atlas("building-400")
    tables = BorderTables(a.graph, a.regions)
    region = sorted(a.regions[min(a.regions)])
    outside = min(set(a.graph) - set(region))
    for solver in (tables.route, lambda s, t: espp_baseline(a.graph, s, t)):
        assert solver(region, [outside, region[3]]) == Route(0.0, (region[3],))


def test_a_region_without_borders_routes_inside_only() -> None:
    graph, regions = one_way_chain(10, 5)
    graph.add_weighted_edges_from([(100, 101, 2), (101, 102, 2), (102, 100, 2)])
    regions["island"] = {100, 101, 102}
    tables = BorderTables(graph, regions)
    assert tables.borders == 2  # 4 -> 5 only
    assert check_agree(graph, tables, [101], [100]) == Route(4.0, (101, 102, 100))
    assert check_agree(graph, tables, [100], [0, 9]) is None
    assert check_agree(graph, tables, range(10), [101]) is None


def test_sources_and_targets_spanning_many_regions() -> None:
    a = atlas("lattice-800")
    tables = BorderTables(a.graph, a.regions)
    views = sorted(a.graph)
    rng = random.Random(3)
    for _ in range(20):
        sources, targets = rng.sample(views, 150), rng.sample(views, 150)
        check_agree(a.graph, tables, sources, set(targets) - set(sources))


# -- update ----------------------------------------------------------------------------------


def three_regions() -> tuple[nx.DiGraph, dict[str, set[int]]]:
    """A -> B -> C in a line: A = {0, 1}, B = {2, 3, 4} (two steps of 10), C = {5, 6}."""
    graph = nx.DiGraph()
    graph.add_weighted_edges_from(
        [(0, 1, 1), (1, 2, 1), (2, 3, 10), (3, 4, 10), (4, 5, 1), (5, 6, 1), (6, 0, 1)]
    )
    return graph, {"A": {0, 1}, "B": {2, 3, 4}, "C": {5, 6}}


def test_tables_stay_stale_until_update() -> None:
    graph, regions = three_regions()
    tables = BorderTables(graph, regions)
    assert tables.route([0], [6]) == Route(24.0, (0, 1, 2, 3, 4, 5, 6))
    graph.edges[2, 3]["weight"] = 1  # a cheaper way found through B
    assert espp_baseline(graph, [0], [6]) == Route(15.0, (0, 1, 2, 3, 4, 5, 6))
    assert tables.route([0], [6]).cost == 24.0  # type: ignore[union-attr]
    assert tables.route([2], [4]).cost == 20.0  # type: ignore[union-attr]
    assert tables.update() == 1
    assert check_agree(graph, tables, [0], [6]) == Route(15.0, (0, 1, 2, 3, 4, 5, 6))
    assert check_agree(graph, tables, [2], [4]) == Route(11.0, (2, 3, 4))


def test_update_recomputes_only_the_regions_that_changed() -> None:
    graph, regions = three_regions()
    tables = BorderTables(graph, regions)
    assert tables.update() == 0
    graph.edges[1, 2]["weight"] = 0  # an edge between regions: only the border graph changes
    assert tables.update() == 0
    assert check_agree(graph, tables, [0], [6]).cost == 23.0  # type: ignore[union-attr]
    graph.add_weighted_edges_from([(3, 7, 1), (7, 4, 1)])  # B grows inside
    regions["B"].add(7)
    assert tables.update() == 1
    assert check_agree(graph, tables, [0], [6]).cost == 15.0  # type: ignore[union-attr]
    graph.add_edge(0, 3, weight=1)  # a new link: A's exits and B's entrances change
    assert tables.update() == 2
    assert check_agree(graph, tables, [0], [6]).cost == 5.0  # type: ignore[union-attr]
    moved = {"A": {0, 1}, "B": {2, 3, 7}, "C": {4, 5, 6}}  # 4 moves from B to C
    assert tables.update(regions=moved) == 2
    merged = {"AB": {0, 1, 2, 3, 7}, "C": {4, 5, 6}}  # neighbourhoods merge
    assert tables.update(regions=merged) == 1
    assert tables.update(regions={"renamed": merged["AB"], "C": {4, 5, 6}}) == 0
    for i, j in itertools.product(graph, repeat=2):
        check_agree(graph, tables, [i], [j])


def test_update_follows_a_growing_atlas() -> None:
    a = atlas("building-1500-one-way")
    graph, regions = a.graph.copy(), {k: set(v) for k, v in a.regions.items()}
    tables = BorderTables(graph, regions)
    rng = random.Random(5)
    names = sorted(regions)

    def agree(count: int) -> None:
        for s, t in random_queries(SyntheticAtlas(graph, a.neighbourhood, regions), count, rng):
            check_agree(graph, tables, s, t)

    # A new neighbourhood inside one region: a chain between two of its RVs.
    home = sorted(regions[names[0]])
    new = list(range(10_000, 10_006))
    nx.add_path(graph, [home[0], *new, home[-1]], weight=1)
    regions[names[0]] |= set(new)
    assert tables.update() == 1
    assert check_agree(graph, tables, [home[0]], [home[-1]]).cost <= 7  # type: ignore[union-attr]
    # Weights go down inside another region.
    inner = regions[names[1]]
    for u, v, d in graph.edges(data=True):
        if u in inner and v in inner:
            d["weight"] = 1
    assert tables.update() == 1
    agree(100)
    # Two neighbouring regions merge.
    first = names[2]
    second = next(
        n for n in names[3:] if any(v in regions[n] for u in regions[first] for v in graph[u])
    )
    regions[first] |= regions.pop(second)
    assert tables.update() == 1
    agree(100)

    # A neighbourhood moves from one region to a neighbouring one.
    def near(hood: set[int]) -> set[int]:
        return {v for u in hood for v in nx.all_neighbors(graph, u)} - regions[first]

    hood = next(h for _, h in sorted(a.neighbourhoods().items()) if h <= regions[first] and near(h))
    other = next(n for n in sorted(regions) if near(hood) & regions[n])
    regions[first] -= hood
    regions[other] |= hood
    assert tables.update() == 2
    agree(100)


def test_update_takes_a_new_graph() -> None:
    graph, regions = three_regions()
    tables = BorderTables(graph, regions)
    shorter = graph.copy()
    shorter.add_edge(0, 6, weight=2)
    assert tables.update(shorter) == 2
    assert check_agree(shorter, tables, [0], [6]) == Route(2.0, (0, 6))


def test_a_failed_update_keeps_the_tables() -> None:
    graph, regions = three_regions()
    tables = BorderTables(graph, regions)
    with pytest.raises(ValueError, match="in no region"):
        tables.update(regions={"A": {0, 1}})
    assert tables.route([0], [6]) == Route(24.0, (0, 1, 2, 3, 4, 5, 6))
    assert tables.update() == 0


# -- the baseline ----------------------------------------------------------------------------


def test_the_baseline_leaves_the_graph_as_it_was() -> None:
    a = atlas("building-900-three-parts")
    graph = a.graph.copy()
    rng = random.Random(1)
    for s, t in random_queries(a, 40, rng):
        espp_baseline(graph, s, t)
    assert nx.utils.graphs_equal(graph, a.graph)


def test_the_baseline_on_a_frozen_graph() -> None:
    a = atlas("lattice-800")
    frozen = nx.freeze(a.graph.copy())
    tables = BorderTables(frozen, a.regions)
    rng = random.Random(2)
    for s, t in random_queries(a, 60, rng):
        check_agree(frozen, tables, s, t)


# -- bad input -------------------------------------------------------------------------------


def test_bad_queries_are_value_errors() -> None:
    graph, regions = three_regions()
    tables = BorderTables(graph, regions)
    for solve in (tables.route, lambda s, t: espp_baseline(graph, s, t)):
        with pytest.raises(ValueError, match="sources is empty: give at least one RV"):
            solve([], [1])
        with pytest.raises(ValueError, match="targets is empty"):
            solve([1], iter(()))
        with pytest.raises(ValueError, match=r"targets names RV\(s\) not in the .*: 99, 98"):
            solve([1], [99, 98, 2])
    with pytest.raises(ValueError, match=r"not in the tables \(call update\(\) after G changed\)"):
        graph.add_edge(6, 8)
        tables.route([8], [0])


def test_a_partition_must_be_one() -> None:
    graph, _ = three_regions()
    cases: dict[str, dict[str, Collection[int]]] = {
        r"2 RV\(s\) in no region \(5, 6\)": {"A": {0, 1}, "B": {2, 3, 4}},
        r"RV 4 is in both 'B' and 'C'": {"A": {0, 1}, "B": {2, 3, 4}, "C": {4, 5, 6}},
        r"'C' names RV 9, which is not in the graph": {"A": {0, 1, 2, 3, 4}, "C": {5, 6, 9}},
        r"'A' lists an RV twice": {"A": [0, 1, 1], "B": {2, 3, 4, 5, 6}},
    }
    for message, regions in cases.items():
        with pytest.raises(ValueError, match="regions must partition the graph's RVs: " + message):
            BorderTables(graph, regions)
    graph.edges[0, 1]["weight"] = -1
    with pytest.raises(ValueError, match="non-negative weights: edge 0 -> 1 has -1"):
        BorderTables(graph, {"all": set(graph)})


# -- properties ------------------------------------------------------------------------------


@st.composite
def small_problems(draw: st.DrawFn) -> tuple[nx.DiGraph, dict[int, set[int]], set[int], set[int]]:
    n = draw(st.integers(1, 10))
    weights = st.integers(0, 4) | st.floats(0.0, 5.0, allow_nan=False)
    graph = nx.DiGraph()
    graph.add_nodes_from(range(n))
    pairs = st.tuples(st.integers(0, n - 1), st.integers(0, n - 1), weights)
    for u, v, w in draw(st.lists(pairs, max_size=30)):
        graph.add_edge(u, v, weight=w)
    owner = draw(st.lists(st.integers(0, 3), min_size=n, max_size=n))
    regions: dict[int, set[int]] = {}
    for v, r in enumerate(owner):
        regions.setdefault(r, set()).add(v)
    nodes = st.sets(st.integers(0, n - 1), min_size=1)
    return graph, regions, draw(nodes), draw(nodes)


@settings(max_examples=300, deadline=None)
@given(small_problems())
def test_both_solvers_find_the_cheapest_route(
    problem: tuple[nx.DiGraph, dict[int, set[int]], set[int], set[int]],
) -> None:
    graph, regions, sources, targets = problem
    lengths = nx.multi_source_dijkstra_path_length(graph, sources)
    best = min((lengths[t] for t in targets if t in lengths), default=None)
    tables = BorderTables(graph, regions)
    for route in (espp_baseline(graph, sources, targets), tables.route(sources, targets)):
        if best is None:
            assert route is None
        else:
            assert route is not None and route.cost == pytest.approx(best)
            check_route(graph, route, sources, targets)


# -- the networkx version --------------------------------------------------------------------


@pytest.mark.parametrize("name", ATLASES)
def test_the_routes_are_those_of_the_networkx_version(name: str) -> None:
    # Route for route, ties included: the compiled searches take networkx's steps.
    a = atlas(name)
    tables, reference = BorderTables(a.graph, a.regions), ReferenceBorderTables(a.graph, a.regions)
    assert tables.stats()["border_edges"] == reference.stats()["border_edges"]
    assert tables.borders == reference.borders
    queries = random_queries(a, 300, random.Random(name + "-reference"))
    routes = [(tables.route(s, t), reference.route(s, t)) for s, t in queries]
    assert all(got == expected for got, expected in routes)
    assert sum(got is not None and len(got.views) > 20 for got, _ in routes) > 20


def test_the_routes_stay_those_of_the_networkx_version_through_updates() -> None:
    a = atlas("building-1500-one-way")
    graph, regions = a.graph.copy(), {k: set(v) for k, v in a.regions.items()}
    tables, reference = BorderTables(graph, regions), ReferenceBorderTables(graph, regions)
    rng = random.Random(11)
    names = sorted(regions)
    for step in range(4):
        if step == 1:  # weights change inside a region and between regions
            for _, _, d in graph.edges(data=True):
                if rng.random() < 0.2:
                    d["weight"] = rng.choice([0, 1, 2.5])
        elif step == 2:  # two regions merge
            first, second = names[step], names[step + 1]
            regions[first] |= regions.pop(second)
        elif step == 3:  # a new graph whose edges come in another order
            shuffled = nx.DiGraph()
            shuffled.add_nodes_from(sorted(graph, reverse=True))
            shuffled.add_edges_from(sorted(graph.edges(data=True), key=lambda e: -e[0]))
            graph = shuffled
        assert tables.update(graph, regions) == reference.update(graph, regions)
        view = SyntheticAtlas(graph, a.neighbourhood, regions)
        for s, t in random_queries(view, 60, rng):
            assert tables.route(s, t) == reference.route(s, t)


@settings(max_examples=300, deadline=None)
@given(small_problems())
def test_small_problems_route_as_the_networkx_version(
    problem: tuple[nx.DiGraph, dict[int, set[int]], set[int], set[int]],
) -> None:
    # Zero and float weights: many ties, and sums whose rounding depends on the path.
    graph, regions, sources, targets = problem
    tables, reference = BorderTables(graph, regions), ReferenceBorderTables(graph, regions)
    assert tables.route(sources, targets) == reference.route(sources, targets)


# -- the generator ---------------------------------------------------------------------------


@pytest.mark.parametrize("layout", ["building", "lattice"])
def test_synthetic_atlases_look_learned(layout: str) -> None:
    a = synthetic_atlas(700, seed=9, layout=layout)
    assert a.graph.number_of_nodes() == 700
    sizes = [len(h) for h in a.neighbourhoods().values()]
    assert min(sizes) >= 3 and max(sizes) <= 10
    assert all(type(w) is int and 1 <= w <= 3 for _, _, w in a.graph.edges(data="weight"))
    members = [v for r in a.regions.values() for v in r]
    assert sorted(members) == sorted(a.graph)
    links = {
        (a.neighbourhood[u], a.neighbourhood[v])
        for u, v in a.graph.edges
        if a.neighbourhood[u] != a.neighbourhood[v]
    }
    per_hood = len({frozenset(link) for link in links}) * 2 / len(sizes)
    assert 1.5 <= per_hood <= 4.0
    strongly = max(map(len, nx.strongly_connected_components(a.graph)))
    assert strongly > 0.6 * 700  # mostly navigable, as a learned atlas is
    again = synthetic_atlas(700, seed=9, layout=layout)
    assert nx.utils.graphs_equal(a.graph, again.graph) and a.regions == again.regions


def test_the_generator_rejects_what_it_cannot_build() -> None:
    with pytest.raises(ValueError, match="unknown layout 'maze': choose one of building"):
        synthetic_atlas(100, layout="maze")
    with pytest.raises(ValueError, match="5 views cannot make 2 atlases"):
        synthetic_atlas(5, components=2)


@pytest.mark.parametrize("module", [espp, atlases], ids=lambda m: m.__name__)
def test_the_examples_in_the_docstrings_run(module: object) -> None:
    result = doctest.testmod(module)  # type: ignore[arg-type]
    assert result.attempted > 0 and result.failed == 0
