"""The default heavy-change test ``levenshtein``: how it analyses the editorial prescription of
hand-built codes (veto, re-pairing, compatible replacements, the edge zone, the weights), its
options, its batch form ``compare_many`` against ``compare``, a real flow of the paper world,
and the heavy-change checks of the conformance kit (which must pass it and reject broken
tests with the message their author needs)."""

from __future__ import annotations

import importlib
import itertools
import math
import re
import subprocess
import sys
from typing import Any

import numpy as np
import pytest

from codes import code_of, heavy_change_codes, perturbed_codes
from viewatlas.core.contracts import (
    Code,
    CodeSelection,
    CommandLimits,
    ComponentContext,
    HeavyChange,
)
from viewatlas.core.errors import ConfigError
from viewatlas.host import PluginHost
from viewatlas.testing import check_plugin
from viewatlas_plugins import levenshtein
from viewatlas_plugins.levenshtein import Levenshtein, LevenshteinOptions

LIMITS = CommandLimits.for_world(100.0, 4.0, 0.03)  # |turn| < 4 degrees, move < 3
CONTEXT = ComponentContext(LIMITS, np.random.default_rng(0))
EMPTY = code_of("", [])


def thc(**options: Any) -> Levenshtein:
    """The test with the default options, or with some changed."""
    return Levenshtein(LevenshteinOptions(**options), CONTEXT)


def score(a: Code, b: Code, **options: Any) -> float:
    return thc(**options).compare(a, b).score


# -- the analysis ----------------------------------------------------------------------------------


def test_a_code_against_itself_or_an_equal_copy_is_not_heavy() -> None:
    for code in heavy_change_codes():
        copy = Code(code.symbols, np.array(code.descriptors), code.fov, code.max_range)
        assert thc().compare(code, code) == HeavyChange(False, 0.0, ())
        assert thc().compare(code, copy) == HeavyChange(False, 0.0, ())


def test_a_near_object_vanishing_is_heavy_a_far_one_is_not() -> None:
    near = code_of("DU", [(-12, 5, 40), (12, 5, 40)])
    far = code_of("DU", [(-12, 120, 140), (12, 120, 140)])
    vanish = thc().compare(near, EMPTY)
    assert vanish.heavy and vanish.score == 2.0
    assert vanish.prescription == (("delete", 0, 0), ("delete", 1, 0))
    appear = thc().compare(EMPTY, near)
    assert appear.heavy and appear.prescription == (("insert", 0, 0), ("insert", 0, 1))
    far_vanish = thc().compare(far, EMPTY)
    assert not far_vanish.heavy
    assert far_vanish.score == pytest.approx(2 * 24.0 / 120.0, rel=1e-6)  # near_range / r each


def test_one_small_command_changes_nothing() -> None:
    before = code_of("ODUT", [(-40, 45), (-8, 9, 30), (12, 9, 40), (50, 70)])
    # Turned 3 degrees and moved 2 ahead: bearings shift, ranges shrink.
    after = code_of("ODUT", [(-43, 43.5), (-12, 7.5, 29), (8, 7.4, 39), (47.5, 68.8)])
    assert thc().compare(before, after) == HeavyChange(False, 0.0, ())


def test_descriptors_veto_a_match_of_letters_only() -> None:
    a = code_of("D", [(-30, 10)])
    moved_far = code_of("D", [(30, 10)])  # same letter, 60 degrees away
    result = thc().compare(a, moved_far)
    assert result.score == 2.0 and result.heavy
    assert sorted(op for op, _, _ in result.prescription) == ["delete", "insert"]
    assert thc().compare(a, code_of("D", [(-28, 10.2)])).score == 0.0
    assert score(a, code_of("D", [(-30, 20)])) == 2.0  # range 10 against 20: vetoed


def test_vertex_angles_veto_vertices_that_only_share_a_letter() -> None:
    sharp = code_of("T", [(20, 15)])
    rows = np.array(sharp.descriptors)
    rows[0, 4] = math.radians(150.0)  # the faces turn by 30 degrees instead of 90
    flat = Code("T", rows, sharp.fov, sharp.max_range)
    assert score(sharp, flat) > 0.0
    assert score(sharp, flat, vertex_angle_column=-1) == 0.0


def test_leftovers_of_the_same_letter_are_re_paired_by_their_descriptors() -> None:
    # Levenshtein aligns a's first D with b's only D; the descriptors say it is a's second.
    a = code_of("DD", [(-20, 10), (20, 10)])
    b = code_of("D", [(21, 9.8)])
    result = thc().compare(a, b)
    assert result.score == 1.0  # only the D at -20 vanished
    assert result.prescription == (("delete", 0, 0), ("replace", 1, 0))
    assert score(a, b, repair=False) == 3.0


def test_a_transposition_costs_nothing() -> None:
    # A near step and a far vertex swap order in the scan (parallax): two edits for
    # Levenshtein, the same two objects for the descriptors.
    a = code_of("UT", [(10, 20, 40), (12, 50)])
    b = code_of("TU", [(11, 50), (13, 19.5, 40)])
    result = thc().compare(a, b)
    assert result.score == 0.0 and not result.heavy
    # Levenshtein keeps the vertices aligned; the steps are re-paired across them.
    assert result.prescription == (("replace", 0, 1),)


def test_a_vertex_becoming_a_step_at_the_same_point_is_a_compatible_replacement() -> None:
    corner = code_of("T", [(30, 15)])
    edge = code_of("U", [(31, 15, 40)])  # one face of the corner turned out of sight
    assert thc().compare(corner, edge) == HeavyChange(False, 0.0, (("replace", 0, 0),))
    assert score(corner, edge, compatible_replace=False) == pytest.approx(0.5 + 1.0)
    assert score(code_of("O", [(30, 15)]), edge) > 0.0  # a concave vertex is not its near point


def test_objects_entering_at_the_field_of_view_edge_cost_nothing() -> None:
    # The edge zone grows for near objects: one command swings them far.
    assert score(EMPTY, code_of("U", [(85, 30)])) == 0.0
    assert score(EMPTY, code_of("U", [(60, 5)])) == 0.0  # 5 away: the zone starts near 53 deg
    assert score(EMPTY, code_of("U", [(60, 10)])) == 1.0
    assert score(EMPTY, code_of("U", [(-60, 10)])) == 1.0
    assert score(EMPTY, code_of("U", [(80, 100)])) == pytest.approx(0.24)
    wider = score(EMPTY, code_of("U", [(60, 10)]), edge_margin_deg=20.0)
    assert wider == 0.0


def test_a_full_circle_view_has_no_edge_and_wraps_bearings() -> None:
    full = 2 * math.pi
    behind = code_of("U", [(179, 10)], fov=full)
    assert score(EMPTY, behind) == 1.0
    assert score(behind, code_of("U", [(-179, 10)], fov=full)) == 0.0


def test_vertices_weigh_less_than_steps_and_weak_vertices_least() -> None:
    step = score(EMPTY, code_of("U", [(0, 10)]))
    vertex = score(EMPTY, code_of("T", [(0, 10)]))
    rows = np.array(code_of("T", [(0, 10)]).descriptors)
    rows[0, 4] = math.radians(160.0)  # faces turning by 20 degrees: noise makes such vertices
    weak = score(EMPTY, Code("T", rows.copy(), math.pi, 141.4))
    rows[0, 4] = math.radians(90.0)
    rows[0, 5] = 0.2  # a face of 0.2 units seen from 10: about one degree
    tiny_face = score(EMPTY, Code("T", rows.copy(), math.pi, 141.4))
    assert step == 1.0
    assert vertex == 0.5
    assert weak == pytest.approx(0.5 * 0.2)
    assert tiny_face == pytest.approx(0.5 * 0.2)


def test_the_cost_falls_with_range_beyond_the_near_range() -> None:
    costs = [score(EMPTY, code_of("D", [(0, r)])) for r in (5, 24, 48, 96)]
    assert costs == pytest.approx([1.0, 1.0, 0.5, 0.25])
    assert score(EMPTY, code_of("D", [(0, 48)]), range_power=2.0) == pytest.approx(0.25)
    assert score(EMPTY, code_of("D", [(0, 48)]), near_range=48.0) == 1.0


def test_the_threshold_decides() -> None:
    pair = (code_of("DU", [(-12, 30), (12, 30)]), EMPTY)  # scores 2 * 0.8
    assert thc().compare(*pair).heavy
    assert not thc(threshold=1.7).compare(*pair).heavy


def test_the_decision_is_symmetric_and_the_prescription_mirrored() -> None:
    codes = heavy_change_codes()
    pool = codes + perturbed_codes(codes, 16, seed=9)
    mirror = {"delete": "insert", "insert": "delete", "replace": "replace"}
    for a in pool:
        for b in pool:
            ab = thc().compare(a, b)
            ba = thc().compare(b, a)
            assert (ab.heavy, ab.score) == (ba.heavy, ba.score)
            assert sorted(ab.prescription) == sorted(
                (mirror[o], j, i) for o, i, j in ba.prescription
            )


def test_wider_motion_tolerances_keep_views_several_commands_apart_matched() -> None:
    before = code_of("DU", [(-12, 20, 40), (12, 20, 40)])
    later = code_of("DU", [(-37, 17, 40), (-13, 17, 40)])  # four commands later: 25 deg, 3 closer
    assert thc().compare(before, later).heavy
    assert not thc(motion_commands=4.0).compare(before, later).heavy


# -- compare_many ----------------------------------------------------------------------------------


def random_code(rng: np.random.Generator, letters: str = "UDTO") -> Code:
    n = int(rng.integers(0, 12))
    fov = 2 * math.pi if rng.random() < 0.1 else math.pi
    rows = np.zeros((n, 7))
    rows[:, 0] = np.sort(rng.uniform(-fov / 2, fov / 2, n))
    rows[:, 1] = np.exp(rng.uniform(math.log(2.0), math.log(140.0), n))
    rows[:, 2] = rows[:, 1]
    rows[:, 3] = rows[:, 1] * 2
    rows[:, 4] = np.radians(rng.uniform(30.0, 170.0, n))
    rows[:, 5:7] = rng.uniform(0.1, 20.0, (n, 2))
    symbols = "".join(rng.choice(list(letters), n))
    return Code(symbols, rows.astype(np.float32), fov, 141.4)


def damaged(code: Code, rng: np.random.Generator) -> Code:
    """``code`` with one descriptor made infinite, zero or NaN (what a faulty encoder gives)."""
    rows = np.array(code.descriptors, dtype=np.float64)
    if len(code):
        row = rng.integers(len(code))
        column, value = [(1, math.inf), (1, 0.0), (4, math.nan), (5, math.nan), (0, math.nan)][
            rng.integers(5)
        ]
        rows[row, column] = value
    return Code(code.symbols, rows.astype(np.float32), code.fov, code.max_range)


def jittered(code: Code, rng: np.random.Generator) -> Code:
    rows = np.array(code.descriptors, dtype=np.float64)
    rows[:, 0] += np.radians(rng.normal(0.0, 3.0, rows.shape[0]))
    rows[:, 1:4] *= rng.uniform(0.9, 1.1, (rows.shape[0], 1))
    keep = rng.random(len(code)) > 0.15
    symbols = "".join(c for c, k in zip(code.symbols, keep, strict=True) if k)
    return Code(symbols, rows[keep].astype(np.float32), code.fov, code.max_range)


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_compare_many_gives_the_decisions_of_compare(seed: int) -> None:
    rng = np.random.default_rng(seed)
    queries = [random_code(rng) for _ in range(6)] + [random_code(rng, "UDTOX")]
    queries.append(damaged(random_code(rng), rng))
    store = [random_code(rng) for _ in range(300)]
    store += [jittered(q, rng) for q in queries for _ in range(20)]
    store += [damaged(random_code(rng), rng) for _ in range(30)]
    store += [Code(c.symbols, np.array(c.descriptors[:, :2]), c.fov, 50.0) for c in store[:20]]
    store += [random_code(rng, "UDTX"), EMPTY, queries[0]]
    test = thc()
    skipped = 0
    for query in queries:
        many = test.compare_many(query, store)
        for other, got in zip(store, many, strict=True):
            single = test.compare(query, other)
            assert got.heavy == single.heavy
            if got.score == math.inf:
                skipped += 1
            else:
                assert got == single
    assert skipped > 0.5 * len(queries) * len(store)  # the bound does skip most pairs


def test_compare_many_indexes_each_code_once() -> None:
    rng = np.random.default_rng(4)
    store = [random_code(rng) for _ in range(200)]
    test = thc()
    test.compare_many(store[0], store)
    assert len(test.index) == 200
    test.compare_many(store[1], store[::-1])
    assert len(test.index) == 200
    test.compare_many(store[1], [*store, EMPTY])
    assert len(test.index) == 201


def test_compare_many_over_a_growing_store_selection_matches_the_plain_list() -> None:
    # The learner hands its candidates as a CodeSelection of VIEWS, which only grows: the
    # index keeps the rows of the store's positions, and must give what a list gives.
    rng = np.random.default_rng(5)
    store: list[Code] = [random_code(rng) for _ in range(150)]
    fast, plain = thc(), thc()
    for round_ in range(4):
        positions = np.sort(rng.choice(len(store), size=len(store) // 2, replace=False))
        selection = CodeSelection(store, positions)
        query = store[int(rng.integers(len(store)))] if round_ % 2 else random_code(rng)
        assert fast.compare_many(query, selection) == plain.compare_many(query, list(selection))
        assert fast.index.lookup(selection).tolist() == fast.index.lookup(list(selection)).tolist()
        store += [random_code(rng) for _ in range(60)]  # VIEWS grows between searches
    assert len(fast.index) <= len(store)


def test_compare_many_of_few_codes_and_of_none() -> None:
    codes = heavy_change_codes()
    assert thc().compare_many(codes[0], []) == []
    assert thc().compare_many(codes[0], codes) == [thc().compare(codes[0], c) for c in codes]


def test_codes_with_only_bearing_and_range_columns_are_compared() -> None:
    def bare(symbols: str, points: list[tuple[float, float]]) -> Code:
        rows = np.array([[math.radians(b), r] for b, r in points], dtype=np.float32)
        return Code(symbols, rows.reshape(len(points), 2), math.pi, 50.0)

    a = bare("TU", [(0.0, 10.0), (20.0, 12.0)])
    assert thc().compare(a, bare("TU", [(1.0, 10.1), (21.0, 12.0)])).score == 0.0
    assert thc().compare(a, bare("T", [(1.0, 10.1)])).score == 1.0
    assert thc().compare_many(a, [a] * 60)[0] == HeavyChange(False, 0.0, ())


def test_a_symbol_at_an_infinite_range_matches_nothing() -> None:
    lost = code_of("D", [(10, math.inf)])
    assert thc().compare(lost, code_of("D", [(10, 30)])).prescription == (
        ("delete", 0, 0),
        ("insert", 0, 0),
    )
    assert thc().compare(lost, lost) == HeavyChange(False, 0.0, ())


def test_a_code_whose_descriptors_do_not_match_its_symbols_is_an_error() -> None:
    broken = Code("UD", np.zeros((1, 7), dtype=np.float32), math.pi, 10.0)
    with pytest.raises(ValueError, match="a code of 2 symbols has descriptors of shape"):
        thc().compare(broken, EMPTY)


# -- options ---------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("table", "message"),
    [
        ({"threshold": -1.0}, "option 'threshold' must be >= 0, not -1.0."),
        ({"angle_weight": math.nan}, "option 'angle_weight' must be a finite number, not nan."),
        ({"range_tol_rel": 1.0}, "option 'range_tol_rel' must be below 1, not 1.0."),
        ({"angle_floor": 1.5}, "option 'angle_floor' must be in [0, 1], not 1.5."),
        ({"motion_commands": 0.0}, "option 'motion_commands' must be > 0, not 0.0."),
        ({"vertex_angle_column": -2}, "option 'vertex_angle_column' must be an integer >= -1"),
        ({"face_columns": [5]}, "option 'face_columns' must be two column numbers >= 0 or empty"),
        (
            {"angle_weak_deg": 70.0},
            "option 'angle_weak_deg' (70.0) must be below 'angle_sharp_deg' (60.0).",
        ),
    ],
)
def test_invalid_options_are_config_errors_naming_the_option(
    table: dict[str, Any], message: str
) -> None:
    with pytest.raises(ConfigError, match=re.escape(f"heavy_change 'levenshtein': {message}")):
        PluginHost().build("heavy_change", "levenshtein", table, CONTEXT)


def test_the_plugin_is_registered_with_its_options_and_capability() -> None:
    host = PluginHost()
    impl = host.implementation("heavy_change", "levenshtein")
    assert impl.options is LevenshteinOptions
    assert impl.capabilities == frozenset({"symmetric"})
    built = host.build("heavy_change", "levenshtein", {"threshold": 2.5}, CONTEXT)
    built = built.component  # the host hands it out behind the slot's contract guard
    assert isinstance(built, Levenshtein) and built.threshold == 2.5
    by_attr = host.implementation("heavy_change", "viewatlas_plugins.levenshtein:Levenshtein")
    assert by_attr.options is LevenshteinOptions


def test_the_plugin_never_imports_the_simulator() -> None:
    code = (
        "POSE_SIDE = tuple('viewatlas.' + p for p in ('world', 'truth', 'runs', 'drawing'))\n"
        "import sys, viewatlas_plugins.levenshtein\n"
        "print(sorted(m for m in sys.modules if m.startswith(POSE_SIDE)))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"


# -- a real flow -----------------------------------------------------------------------------------


def test_on_a_lap_of_the_paper_world_heavy_changes_are_few_and_at_real_changes() -> None:
    from viewatlas.core.config import load_config
    from viewatlas.runs.session import Session
    from viewatlas.world.drivers import make_driver
    from viewatlas.world.world import load_world

    config = load_config(None, ["observers.use=[]", "driver.laps=1"])
    host = PluginHost()
    session = Session(config, host, load_world("paper"))
    driver = make_driver(config, session.world, session.simulator, session.limits)
    encoder = host.build(
        "view_encoder",
        "singular-points",
        {},
        ComponentContext(session.limits, np.random.default_rng(1)),
    )
    test = host.build(
        "heavy_change",
        "levenshtein",
        {},
        ComponentContext(session.limits, np.random.default_rng(1)),
    )
    codes = [encoder.encode(session.sense())]
    while (command := driver.next_command(session.pose)) is not None:
        codes.append(encoder.encode(session.step(command)[1]))
    results = [test.compare(a, b) for a, b in itertools.pairwise(codes)]
    heavy = [r for r in results if r.heavy]
    # docs/heavy_change.md: a first attempt called 40 % of neighbouring pairs heavy.
    assert 2 <= len(heavy) <= 0.15 * len(results)
    assert all(r.prescription for r in heavy)
    batch = test.compare_many(codes[0], codes)
    assert [r.heavy for r in batch] == [test.compare(codes[0], c).heavy for c in codes]


# -- the conformance kit ---------------------------------------------------------------------------

# module of tests/broken_plugins -> {the checks that must fail: a pattern of the message}
BROKEN: dict[str, dict[str, str]] = {
    "heavy_self_heavy": {
        "check_heavy_change_self_is_not_heavy": r"compare\(\) of code 0 \('\w+'\) against itself "
        r"gives heavy=True, score=0.0, prescription=\(\); a code against itself is never a heavy "
        r"change: return HeavyChange\(False, 0.0, \(\)\)",
    },
    "heavy_many_disagrees": {
        "check_heavy_change_many_matches_single": r"compare_many\(\) of code 0 \('\w+'\) gives "
        r"HeavyChange\(heavy=True.* but compare\(\) gives HeavyChange\(heavy=False.*compare_many "
        r"must give the decisions of compare",
    },
    "heavy_asymmetric": {
        "check_heavy_change_symmetric": r"compare\(a, b\) gives heavy=\w+, score=[\d.]+ but "
        r"compare\(b, a\) gives heavy=\w+, score=[\d.]+ .*the test declares 'symmetric': analyse "
        r"each pair in one canonical order",
    },
    "heavy_length_only": {
        "check_heavy_change_uses_the_prescription": r"a near block \(range 5\) that vanishes "
        r"scores 2.0 and the same block far away \(range 120\) scores 2.0, with the same "
        r"Levenshtein distance \(2\); weigh the edits of the prescription",
    },
    "heavy_mutates": {
        "check_heavy_change_does_not_mutate": r"code 0 \('\w+'\) changed while being compared "
        r".*must not change the codes it compares",
    },
    "heavy_numpy_types": {
        "check_heavy_change_result_types": r"heavy is a numpy.bool; give a Python bool",
    },
    "heavy_hysteresis": {
        "check_heavy_change_deterministic": r"two tests built with the same seed give .* when the "
        r"pairs come in another order; a result must depend only on the two codes",
        "check_heavy_change_decision_follows_score": r"is not heavy with score [\d.]+ but the pair "
        r".* is heavy with score [\d.]+; a heavy change is a score above a threshold",
    },
}


def test_the_default_test_passes_every_heavy_change_check() -> None:
    report = check_plugin(levenshtein)
    assert report.ok, report.failed
    checks = {r.check for r in report}
    assert "check_heavy_change_symmetric" in checks
    assert not report.skipped


@pytest.mark.parametrize("module", sorted(BROKEN))
def test_the_kit_rejects_each_broken_test_with_the_message(module: str) -> None:
    report = check_plugin(importlib.import_module(f"broken_plugins.{module}"))
    failed = {r.check: r.message for r in report.failed}
    assert set(failed) == set(BROKEN[module]), failed
    for check, pattern in BROKEN[module].items():
        assert re.search(pattern, failed[check]), failed[check]


def test_a_test_without_the_symmetric_capability_skips_that_check() -> None:
    from viewatlas.core.hookspecs import hookimpl
    from viewatlas.core.registry import Registry

    class Plugin:
        @hookimpl
        def viewatlas_register_heavy_change(self, registry: Registry) -> None:
            registry.add("plain", Levenshtein, options=LevenshteinOptions)

    report = check_plugin(Plugin())
    assert report.ok
    skipped = report.result("check_heavy_change_symmetric")
    assert skipped.status == "skipped"
    assert "does not declare capability 'symmetric'" in skipped.message


def test_the_module_examples_run() -> None:
    import doctest

    result = doctest.testmod(levenshtein)
    assert result.attempted > 0 and result.failed == 0
