"""The loop-closure filters uniformity, compass and supervisor, and the kit's filter checks
(passing the defaults, rejecting each broken filter of tests/broken_plugins with its message)."""

from __future__ import annotations

import importlib
import inspect
import math
import re
import subprocess
import sys
import types

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import viewatlas.testing.filter_checks as filter_checks
from viewatlas.core.contracts import Candidates, Code, CommandLimits, LoopFilterContext
from viewatlas.core.errors import ConfigError
from viewatlas.host import PluginHost
from viewatlas.testing import ConformanceError, check_plugin, registered_implementations
from viewatlas.testing.checks import slot_checks
from viewatlas.testing.filter_checks import FilterKit
from viewatlas_plugins import filters
from viewatlas_plugins.filters import (
    CompassFilter,
    CompassOptions,
    Supervisor,
    SupervisorOptions,
    Uniformity,
    UniformityOptions,
    bearing_span,
)

LIMITS = CommandLimits(math.radians(4.0), 3.0)


def context(oracle: object = None) -> LoopFilterContext:
    return LoopFilterContext(LIMITS, np.random.default_rng(0), oracle)  # type: ignore[arg-type]


def code(
    symbols: str,
    *,
    compass_deg: float | None = None,
    bearings_deg: list[float] | None = None,
    fov_deg: float = 180.0,
) -> Code:
    """A code with ``symbols`` at ``bearings_deg`` (evenly over -60..60 by default)."""
    n = len(symbols)
    if bearings_deg is None:
        bearings_deg = list(np.linspace(-60.0, 60.0, n)) if n > 1 else [0.0] * n
    rows = np.column_stack([np.radians(bearings_deg), np.full(n, 5.0)]).astype(np.float32)
    compass = None if compass_deg is None else math.radians(compass_deg)
    return Code(symbols, rows.reshape(n, 2), math.radians(fov_deg), 50.0, compass)


def candidates(codes: list[Code], *, first_id: int = 0) -> Candidates:
    compass = [math.nan if c.compass is None else c.compass for c in codes]
    n = len(codes)
    return Candidates(
        np.arange(first_id, first_id + n, dtype=np.int64),
        codes,
        np.array(compass, dtype=np.float64),
        np.arange(n, dtype=np.int64) * 10,
    )


VARIED = "UDTOUD"  # 6 symbols, 4 kinds
KIT = FilterKit()  # shared by the tests, as the kit's runs share it


# -- uniformity ------------------------------------------------------------------------------


def test_uniformity_keeps_varied_codes_and_drops_too_uniform_ones() -> None:
    pool = candidates(
        [
            code(VARIED),  # 0: kept
            code("UD"),  # 1: 2 symbols < min_symbols 3
            code("TTTTTT"),  # 2: one kind < min_kinds 2
            code("UDTOUD", bearings_deg=[0, 2, 4, 6, 8, 10]),  # 3: span 10 deg < 20
            code("UDT"),  # 4: exactly the minimums, span 120: kept
            code(""),  # 5: nothing at all
            code("UDTOUD", bearings_deg=[-10, -5, 0, 5, 8, 10.5]),  # 6: span 20.5: kept
        ]
    )
    selected = Uniformity(UniformityOptions(), context()).select(code(VARIED), 50, pool)
    assert selected.tolist() == [0, 4, 6]
    assert selected.dtype == np.intp


def test_uniformity_of_a_code_with_2_symbols_against_one_with_6() -> None:
    f = Uniformity(UniformityOptions(), context())
    assert not f.reliable(code("UD"))
    assert f.reliable(code(VARIED))
    relaxed = Uniformity(UniformityOptions(min_symbols=2), context())
    assert relaxed.reliable(code("UD"))


def test_a_too_uniform_current_view_keeps_no_candidate() -> None:
    pool = candidates([code(VARIED), code(VARIED)])
    f = Uniformity(UniformityOptions(), context())
    assert f.select(code("UD"), 9, pool).tolist() == []
    assert f.select(code(VARIED), 9, pool).tolist() == [0, 1]


def test_uniformity_span_wraps_round_a_full_circle() -> None:
    # Bearings at 179 and -179 degrees are 2 degrees apart on a 360-degree scan.
    tight = code("UDT", bearings_deg=[-179.0, 178.0, 179.0], fov_deg=360.0)
    assert math.degrees(bearing_span(tight)) == pytest.approx(3.0, abs=1e-3)
    wide = code("UDT", bearings_deg=[-120.0, 0.0, 120.0], fov_deg=360.0)
    assert math.degrees(bearing_span(wide)) == pytest.approx(240.0, abs=1e-3)
    f = Uniformity(UniformityOptions(), context())
    assert not f.reliable(tight) and f.reliable(wide)


def test_uniformity_caches_per_rv_id_and_handles_ids_it_cannot_cache() -> None:
    f = Uniformity(UniformityOptions(), context())
    pool = candidates([code(VARIED), code("UD"), code(VARIED)], first_id=5000)
    assert f.select(code(VARIED), 1, pool).tolist() == [0, 2]
    assert f.select(code(VARIED), 2, pool.take([1, 2])).tolist() == [1]  # from the cache
    odd = Candidates(
        np.array([-4, 1 << 40], dtype=np.int64),
        [code(VARIED), code("UD")],
        np.zeros(2),
        np.zeros(2, dtype=np.int64),
    )
    assert f.select(code(VARIED), 3, odd).tolist() == [0]


def test_uniformity_criteria_at_zero_are_off() -> None:
    f = Uniformity(UniformityOptions(0, 0, 0.0), context())
    pool = candidates([code(""), code("T"), code(VARIED)])
    assert f.select(code(""), 1, pool).tolist() == [0, 1, 2]


@pytest.mark.parametrize(
    ("options", "message"),
    [
        (UniformityOptions(min_symbols=-1), "option 'min_symbols' must be an integer >= 0"),
        (UniformityOptions(min_kinds=1.5), "option 'min_kinds' must be an integer >= 0"),  # type: ignore[arg-type]
        (
            UniformityOptions(min_bearing_span_deg=400.0),
            "option 'min_bearing_span_deg' must be a number",
        ),
    ],
)
def test_uniformity_options_out_of_range_are_config_errors(
    options: UniformityOptions, message: str
) -> None:
    with pytest.raises(ConfigError, match=rf"^loop_filters 'uniformity': {message}"):
        Uniformity(options, context())


# -- compass ---------------------------------------------------------------------------------


def test_compass_keeps_headings_within_the_limit_wrapping_at_180() -> None:
    headings = [-179.0, 150.0, 160.0, 158.5, 179.0, 539.0, -181.0, 0.0, -161.5, None]
    pool = candidates([code(VARIED, compass_deg=h) for h in headings])
    f = CompassFilter(CompassOptions(), context())
    # From 179: -179 is 2 apart, 150 is 29, 160 is 19, 158.5 is 20.5, 539 is 0, -181 is 0,
    # 0 is 179, -161.5 is 19.5; the last has no reading.
    assert f.select(code(VARIED, compass_deg=179.0), 7, pool).tolist() == [0, 2, 4, 5, 6, 8]
    # From -179: 160 is 21 apart and 158.5 is 22.5; -161.5 is 17.5.
    assert f.select(code(VARIED, compass_deg=-179.0), 7, pool).tolist() == [0, 4, 5, 6, 8]


def test_compass_limit_is_an_option() -> None:
    pool = candidates([code(VARIED, compass_deg=h) for h in (10.0, 40.0, -44.0, 50.0)])
    f = CompassFilter(CompassOptions(limit_deg=45.0), context())
    assert f.select(code(VARIED, compass_deg=0.0), 1, pool).tolist() == [0, 1, 2]


def test_compass_without_a_reading_is_a_config_error_naming_the_setting() -> None:
    f = CompassFilter(CompassOptions(), context())
    pool = candidates([code(VARIED, compass_deg=0.0)])
    with pytest.raises(ConfigError, match=r"needs the compass on \(compass\.enabled = true\)"):
        f.select(code(VARIED), 1, pool)


def test_compass_nan_current_reading_keeps_nothing() -> None:
    f = CompassFilter(CompassOptions(), context())
    pool = candidates([code(VARIED, compass_deg=0.0)])
    current = Code(VARIED, code(VARIED).descriptors, math.pi, 50.0, math.nan)
    assert f.select(current, 1, pool).tolist() == []


@pytest.mark.parametrize("limit", [0.0, -5.0, 181.0, math.inf])
def test_compass_limit_out_of_range_is_a_config_error(limit: float) -> None:
    with pytest.raises(ConfigError, match=r"option 'limit_deg' must be a number of degrees"):
        CompassFilter(CompassOptions(limit_deg=limit), context())


# -- supervisor ------------------------------------------------------------------------------


class Oracle:
    """Same place exactly for the candidate steps in ``yes``; logs every call."""

    def __init__(self, yes: set[int]) -> None:
        self.yes = yes
        self.asked: list[tuple[int, int]] = []

    def __call__(self, current_step: int, candidate_step: int) -> bool:
        self.asked.append((current_step, candidate_step))
        return candidate_step in self.yes


def test_supervisor_asks_in_doubt_keeps_confirmed_and_counts_calls() -> None:
    oracle = Oracle({10, 30, 70})
    f = Supervisor(SupervisorOptions(), context(oracle))
    pool = candidates([code(VARIED) for _ in range(8)])  # steps 0, 10, ..., 70
    assert f.select(code(VARIED), 99, pool).tolist() == [1, 3]  # 70 is never asked about
    assert oracle.asked == [(99, 0), (99, 10), (99, 20), (99, 30), (99, 40)]
    assert f.calls == 5
    # The same step again asks nothing new; the next step asks again.
    assert f.select(code(VARIED), 99, pool.take([1, 3])).tolist() == [0, 1]
    assert f.calls == 5
    assert f.select(code(VARIED), 100, pool.take([1, 3])).tolist() == [0, 1]
    assert f.calls == 7


def test_supervisor_keeps_a_single_candidate_without_asking_unless_always() -> None:
    oracle = Oracle(set())
    pool = candidates([code(VARIED)])
    f = Supervisor(SupervisorOptions(), context(oracle))
    assert f.select(code(VARIED), 5, pool).tolist() == [0]
    assert f.calls == 0 and oracle.asked == []
    always = Supervisor(SupervisorOptions(always_ask=True), context(oracle))
    assert always.select(code(VARIED), 5, pool).tolist() == []
    assert always.calls == 1


def test_supervisor_max_calls_per_search() -> None:
    oracle = Oracle({0, 10, 20})
    f = Supervisor(SupervisorOptions(max_calls_per_search=2), context(oracle))
    pool = candidates([code(VARIED) for _ in range(4)])
    assert f.select(code(VARIED), 9, pool).tolist() == [0, 1]
    assert f.calls == 2


def test_supervisor_without_an_oracle_is_a_config_error() -> None:
    with pytest.raises(
        ConfigError,
        match=r"^loop_filters 'supervisor' needs the simulator's oracle; it cannot run on "
        r"replayed logs\.$",
    ):
        Supervisor(SupervisorOptions(), context(None))
    with pytest.raises(ConfigError, match="option 'max_calls_per_search' must be an integer >= 1"):
        Supervisor(SupervisorOptions(max_calls_per_search=0), context(Oracle(set())))


# -- every filter: a subset, idempotent, on random candidate sets ------------------------------

_CODES = st.builds(
    lambda s, span, h: code(
        s, compass_deg=h, bearings_deg=list(np.linspace(-span / 2, span / 2, len(s)))
    ),
    st.text(alphabet="UDTO", max_size=8),
    st.floats(0.0, 170.0),
    st.one_of(st.none(), st.floats(-720.0, 720.0)),
)


def _all_filters(oracle: object) -> list[object]:
    return [
        Uniformity(UniformityOptions(), context()),
        CompassFilter(CompassOptions(), context()),
        Supervisor(SupervisorOptions(), context(oracle)),
    ]


@settings(max_examples=40, deadline=None)
@given(st.lists(_CODES, max_size=20), st.floats(-180.0, 180.0), st.text(alphabet="UDTO"))
def test_every_filter_returns_an_idempotent_subset(
    codes: list[Code], heading: float, symbols: str
) -> None:
    pool = candidates(codes)
    current = code(symbols, compass_deg=heading)
    for f in _all_filters(lambda a, b: (a + b) % 20 != 0):
        kept = f.select(current, 7, pool)  # type: ignore[attr-defined]
        assert kept.dtype.kind == "i"
        assert np.all(np.diff(kept) > 0) and np.all((kept >= 0) & (kept < len(pool)))
        again = f.select(current, 7, pool.take(kept))  # type: ignore[attr-defined]
        assert again.tolist() == list(range(len(kept)))


# -- registration and the host ---------------------------------------------------------------


def test_the_filters_are_registered_with_their_capabilities() -> None:
    host = PluginHost()
    registry = host.registry("loop_filters")
    assert {"uniformity", "compass", "supervisor"} <= set(registry.names())
    assert registry.get("compass").capabilities == {"needs-compass", "heading-filter"}
    assert registry.get("supervisor").capabilities == {"needs-oracle"}
    built = host.build("loop_filters", "compass", {"limit_deg": 30.0}, context())
    assert built.options.limit_deg == 30.0
    with pytest.raises(ConfigError, match="needs the simulator's oracle"):
        host.build("loop_filters", "supervisor", {}, context(None))


# -- the kit ---------------------------------------------------------------------------------


def test_the_default_filters_pass_every_check_that_applies() -> None:
    report = check_plugin(filters)
    assert report.ok, report.failed
    ran = {(r.subject, r.check) for r in report.passed}
    assert ("loop_filters:compass", "check_filter_heading_limit") in ran
    assert ("loop_filters:compass", "check_filter_needs_compass") in ran
    assert ("loop_filters:supervisor", "check_filter_needs_oracle") in ran
    assert ("loop_filters:uniformity", "check_filter_idempotent") in ran
    skipped = {(r.subject, r.check) for r in report.skipped}
    assert ("loop_filters:uniformity", "check_filter_heading_limit") in skipped


# module of tests/broken_plugins -> {the checks that must fail: a pattern of the message}
BROKEN: dict[str, dict[str, str]] = {
    "filter_superset": {
        "check_filter_returns_subset": r"returned position 64, which is not a candidate \(there "
        r"are 64\); return a subset of the positions it was given",
        "check_filter_idempotent": r"returned position 64, which is not a candidate",
    },
    "filter_unsorted": {
        "check_filter_returns_subset": r"returned positions that are not strictly increasing "
        r"\(index 0 is 62, index 1 is 61\); return them sorted and without repeats",
        "check_filter_idempotent": r"not strictly increasing",
    },
    "filter_not_idempotent": {
        "check_filter_idempotent": r"select\(\) is not idempotent: on the 64 mixed candidates it "
        r"kept \d+, and on those it kept only \d+ \(it dropped the ids \[\d+\]\); a filter must "
        r"keep every candidate it kept before",
    },
    "filter_mutates": {
        "check_filter_does_not_mutate": r"select\(\) on the 64 mixed candidates changed "
        r"candidates\.compass; a filter must not change what it is given: work on a copy",
    },
    "filter_empty_crash": {
        "check_filter_handles_empty": r"select\(\) on an empty candidate set raised IndexError: "
        r"list index out of range; a filter must handle any candidates it is given",
        "check_filter_idempotent": r"on the 0 candidates it kept of .* raised IndexError",
    },
    "filter_heading_no_wrap": {
        "check_filter_heading_limit": r"with limit_deg = 20, candidate 5 at heading 557 deg, 18 "
        r"deg from the current 179 deg, was dropped; keep candidates within limit_deg, wrapping "
        r"differences to \[-180, 180\] degrees",
    },
    "filter_silent_no_compass": {
        "check_filter_needs_compass": r"select\(\) accepted a current view without compass "
        r"reading \(compass=None\), but the filter declares 'needs-compass'; raise "
        r"viewatlas\.core\.errors\.ConfigError",
    },
    "filter_undeclared_compass": {
        "check_filter_returns_subset": r"with the compass off raised ConfigError: .*needs the "
        r"compass on.* must declare the capability 'needs-compass'",
        "check_filter_idempotent": r"must declare the capability 'needs-compass'",
        "check_filter_does_not_mutate": r"must declare the capability 'needs-compass'",
    },
    "filter_uncounted_oracle": {
        "check_filter_needs_oracle": r"called the oracle 5 times but its attribute 'calls' says "
        r"0; count every call",
    },
}


def broken(name: str) -> types.ModuleType:
    return importlib.import_module(f"broken_plugins.{name}")


@pytest.mark.parametrize("module", sorted(BROKEN))
def test_the_kit_fails_exactly_the_checks_each_defect_breaks(module: str) -> None:
    report = check_plugin(broken(module))
    failed = {r.check: r.message for r in report.failed}
    assert set(failed) == set(BROKEN[module]), failed
    for check, pattern in BROKEN[module].items():
        assert re.search(pattern, failed[check]), failed[check]


@pytest.mark.parametrize(
    ("module", "check"), [(m, c) for m, checks in sorted(BROKEN.items()) for c in checks]
)
def test_each_plain_check_raises_conformance_error_with_the_message(
    module: str, check: str
) -> None:
    (impl,) = list(registered_implementations(broken(module))["loop_filters"])
    with pytest.raises(ConformanceError, match=BROKEN[module][check]):
        getattr(filter_checks, check)(impl, KIT)


def test_plain_checks_take_a_bare_factory_with_its_options() -> None:
    filter_checks.check_filter_heading_limit(
        CompassFilter, FilterKit(CompassOptions(limit_deg=10.0))
    )
    filter_checks.check_filter_idempotent(Uniformity, FilterKit({"min_symbols": 5}))
    with pytest.raises(ConformanceError, match="unknown option 'min_symbol'"):
        filter_checks.check_filter_idempotent(Uniformity, FilterKit({"min_symbol": 5}))
    with pytest.raises(ConformanceError, match="does not build: factory"):
        filter_checks.check_filter_builds(
            Supervisor, FilterKit(SupervisorOptions(max_calls_per_search=0))
        )


def test_the_kit_gives_fresh_candidates_every_time() -> None:
    first, second = KIT.mixed, KIT.mixed
    assert len(first) == filter_checks.CANDIDATES
    assert first.compass is not second.compass and first.codes[0] is not second.codes[0]
    np.mod(first.compass, 1.0, out=first.compass)  # what filter_mutates does to its candidates
    assert np.array_equal(KIT.mixed.compass, second.compass, equal_nan=True)
    off = KIT.no_compass
    assert np.isnan(off.compass).all() and all(c.compass is None for c in off.codes)
    assert [c.symbols for c in off.codes] == [c.symbols for c in second.codes]
    assert KIT.scenarios[0].candidates is not KIT.scenarios[0].candidates


def test_a_filter_that_changes_its_candidates_does_not_change_the_next_checks() -> None:
    (mutating,) = list(registered_implementations(broken("filter_mutates"))["loop_filters"])
    with pytest.raises(ConformanceError):
        filter_checks.check_filter_does_not_mutate(mutating, KIT)
    compass = PluginHost().implementation("loop_filters", "compass")
    for check in slot_checks("loop_filters"):
        if check.skip_reason(compass) is None:
            check.run(compass, KIT)


def test_every_filter_check_is_documented_and_registered() -> None:
    names = [c.name for c in slot_checks("loop_filters")]
    public = [
        n
        for n, f in inspect.getmembers(filter_checks, inspect.isfunction)
        if n.startswith("check_") and f.__module__ == filter_checks.__name__
    ]
    assert sorted(names) == sorted(public)
    assert all(getattr(filter_checks, n).__doc__ for n in names)


def test_the_filters_stay_on_the_learning_side_of_the_firewall() -> None:
    code = (
        "POSE_SIDE = tuple('viewatlas.' + p for p in ('world', 'truth', 'runs', 'drawing'))\n"
        "import sys\n"
        "import viewatlas_plugins.filters\n"
        "print(sorted(m for m in sys.modules if m.startswith(POSE_SIDE)))\n"
    )
    proc = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=60, check=True
    )
    assert proc.stdout.strip() == "[]"
