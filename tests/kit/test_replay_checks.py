"""The conformance kit's replay checks: ``carmen`` and ``rosbag`` pass them, and small broken
replay sources (below, each one defect away from ``carmen``) are rejected by the check that
should catch them, with the message their author needs."""

from __future__ import annotations

import dataclasses
import io
import math
import re
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from viewatlas.core.contracts import View
from viewatlas.core.hookspecs import hookimpl
from viewatlas.core.registry import Registry
from viewatlas.testing import ConformanceError, check_plugin, replay_checks, run_cli, slot_checks
from viewatlas.testing.replay_checks import ReplayKit, check_replay_repeatable, check_replay_scans
from viewatlas.world.protocols import ReplayContext, Scan
from viewatlas_plugins.carmen import CarmenLog, CarmenOptions
from viewatlas_plugins.rosbag import RosBag

REPLAY_CHECKS = [
    "check_replay_contract",
    "check_replay_scans",
    "check_replay_repeatable",
    "check_replay_missing_file",
    "check_replay_malformed",
]


# -- broken replay sources: carmen with one defect each -------------------------------------------


class NanRanges(CarmenLog):
    """Gives no-return readings as NaN instead of inf."""

    def scans(self) -> Iterator[Scan]:
        """The scans, with every inf reading made NaN."""
        for scan in super().scans():
            v = scan.view
            ranges = np.where(np.isinf(v.ranges), np.nan, v.ranges)
            view = View(ranges, v.bearings.copy(), v.max_range, v.no_return, v.compass)
            yield dataclasses.replace(scan, view=view)


class FirstOdometryNotZero(CarmenLog):
    """Gives the first scan the log's first odometry pose instead of a zero increment."""

    def scans(self) -> Iterator[Scan]:
        """The scans, the first one's odometry being a pose."""
        for scan in super().scans():
            yield dataclasses.replace(scan, odometry=(2.0, 2.0, 0.2)) if scan.index == 0 else scan


class MissingFileNotFound(CarmenLog):
    """Measures the log when built, so that a missing log raises FileNotFoundError."""

    def __init__(self, options: CarmenOptions, context: ReplayContext) -> None:
        self.size = Path(context.path).stat().st_size
        super().__init__(options, context)


class IgnoresSkipBad(CarmenLog):
    """Stops at a malformed line even with skip_bad."""

    def __init__(self, options: CarmenOptions, context: ReplayContext) -> None:
        super().__init__(options, ReplayContext(context.path))


class NoSampleWriter(CarmenLog):
    """Declares 'sample' but has no write_sample."""

    write_sample = None  # type: ignore[assignment]


class NoSample(CarmenLog):
    """Declares no capability: only the checks that need no sample apply."""

    capabilities = ()


def replay_plugin(factory: type[CarmenLog], name: str = "broken") -> object:
    """A plugin object registering ``factory`` as the replay source ``name``."""

    class Plugin:
        @hookimpl
        def viewatlas_register_replay(self, registry: Registry) -> None:
            registry.add(name, factory, options=CarmenOptions, capabilities=factory.capabilities)

    return Plugin()


# broken source -> {the checks that must fail: a pattern of the message}
BROKEN: dict[type[CarmenLog], dict[str, str]] = {
    NanRanges: {
        "check_replay_scans": r"scan 0 \(line 3\): the ranges hold NaN at beams \[0, 90\]; a "
        r"reading that is NaN, negative or at or beyond the max range is a no return: make it "
        r"inf\.",
    },
    FirstOdometryNotZero: {
        "check_replay_scans": r"the first scan \(scan 0 \(line 3\)\) has odometry \(2.0, 2.0, "
        r"0.2\); it has no previous scan, so its increment is \(0.0, 0.0, 0.0\)",
    },
    MissingFileNotFound: {
        "check_replay_missing_file": r"replay '\w+': building a log that does not exist "
        r"raised FileNotFoundError: .*viewatlas-kit-no-such-log.*; raise "
        r"viewatlas.core.errors.UserError \(LogError\) naming the path instead",
    },
    IgnoresSkipBad: {
        "check_replay_malformed": r"with skip_bad, the malformed record of its sample raised "
        r"LogError: .*line \d+: FLASER readings hold 'oops', not a number; with skip_bad, skip "
        r"a malformed record and count it in skipped instead of stopping\.",
    },
    NoSampleWriter: {
        "check_replay_contract": r"declares capability 'sample' but its factory has no "
        r"write_sample; add a static method write_sample\(directory, \*, malformed=False\)",
    },
}


# -- the shipped sources pass ---------------------------------------------------------------------


@pytest.mark.parametrize("name", ["carmen", "rosbag"])
def test_the_shipped_replay_sources_pass_every_check(name: str) -> None:
    report = check_plugin(name)
    assert report.ok, report.failed
    assert not report.skipped, report.skipped
    assert [r.check for r in report if r.subject == f"replay:{name}"] == REPLAY_CHECKS


def test_the_cli_prints_a_pass_line_per_replay_check() -> None:
    out = io.StringIO()
    assert run_cli("carmen", out) == 0
    lines = out.getvalue().splitlines()
    assert [f"PASS replay:carmen {c}" for c in REPLAY_CHECKS] == lines[2:-1]
    assert lines[-1] == "carmen: 7 passed, 0 failed, 0 skipped"


def test_the_catalogue_holds_the_replay_checks_in_order() -> None:
    checks = slot_checks("replay")
    assert [c.name for c in checks] == REPLAY_CHECKS
    assert [c.gate for c in checks] == [True, False, False, False, False]
    needs = {c.name for c in checks if c.requires == frozenset({"sample"})}
    assert needs == set(REPLAY_CHECKS) - {"check_replay_missing_file"}


@pytest.mark.parametrize("factory", [CarmenLog, RosBag], ids=["carmen", "rosbag"])
def test_the_samples_hold_what_the_kit_relies_on(factory: Any, tmp_path: Path) -> None:
    kit = ReplayKit()
    valid = list(kit.on(kit.sample(factory, tmp_path)).build(factory).scans())
    assert 15 <= len(valid) <= 30
    assert sum(int(np.isinf(s.view.ranges).sum()) for s in valid) >= 3  # a few no returns
    if factory is CarmenLog:
        assert all(s.reference is not None for s in valid)
    else:  # the reference topic is an option: the sample has one on /ground_truth
        truth = ReplayKit(log=tmp_path / "sample-bag", options={"reference_topic": "/ground_truth"})
        assert all(s.reference is not None for s in truth.build(factory).scans())
    malformed = kit.sample(factory, tmp_path, malformed=True)
    assert malformed != kit.sample(factory, tmp_path)
    lenient = kit.on(malformed, skip_bad=True).build(factory)
    assert len(list(lenient.scans())) == len(valid) - 1 and lenient.skipped == 1


def test_the_kit_builds_on_its_log_only() -> None:
    with pytest.raises(ValueError, match=r"a replay kit builds on a log"):
        ReplayKit().build(CarmenLog)
    with pytest.raises(ConformanceError, match=r"does not build on .*no-log: factory\(options, "):
        ReplayKit(log=Path("no-log")).build(MissingFileNotFound)


# -- broken sources are rejected ------------------------------------------------------------------


@pytest.mark.parametrize("factory", list(BROKEN), ids=lambda f: f.__name__)
def test_check_plugin_fails_exactly_the_check_the_defect_breaks(factory: type[CarmenLog]) -> None:
    report = check_plugin(replay_plugin(factory))
    failed = {r.check: r.message for r in report.failed}
    assert set(failed) == set(BROKEN[factory]), failed
    for check, pattern in BROKEN[factory].items():
        assert re.search(pattern, failed[check]), failed[check]


@pytest.mark.parametrize(
    ("factory", "check"),
    [(f, c) for f, checks in BROKEN.items() for c in checks],
    ids=lambda v: getattr(v, "__name__", str(v)),
)
def test_plain_check_on_a_bare_factory_raises_with_the_message(
    factory: type[CarmenLog], check: str
) -> None:
    with pytest.raises(ConformanceError, match=BROKEN[factory][check]):
        getattr(replay_checks, check)(factory, ReplayKit())


def test_a_failed_contract_skips_the_later_checks_and_says_why() -> None:
    report = check_plugin(replay_plugin(NoSampleWriter))
    later = [r for r in report if r.subject == "replay:broken" and r.check in REPLAY_CHECKS[1:]]
    assert [r.status for r in later] == ["skipped"] * 4
    assert {r.message for r in later} == {"check_replay_contract failed"}


def test_a_source_without_a_sample_runs_only_the_missing_file_check() -> None:
    report = check_plugin(replay_plugin(NoSample, "plain"))
    assert report.ok
    assert [r.check for r in report.passed if r.subject == "replay:plain"] == [
        "check_replay_missing_file"
    ]
    assert {r.message for r in report.skipped} == {
        "replay 'plain' does not declare capability 'sample' (it declares: none)"
    }


def test_a_misspelt_sample_capability_is_rejected() -> None:
    class Misspelt(CarmenLog):
        capabilities = ("sampel",)

    report = check_plugin(replay_plugin(Misspelt))
    assert re.search(
        r"declares capability 'sampel', which the kit does not know; did you mean 'sample'\?",
        report.result("check_registration").message,
    )


# -- the checks of one built source, on hand-made scans --------------------------------------------


def listed(scans: list[Scan]) -> Callable[..., Any]:
    """A bare factory of a replay source giving fixed ``scans`` whatever its log, for checking
    what check_replay_scans rejects."""

    class Listed:
        def __init__(self, options: object, context: ReplayContext) -> None:
            pass

        @staticmethod
        def write_sample(directory: Path, *, malformed: bool = False) -> Path:
            return directory  # a log it never reads

        @property
        def skipped(self) -> int:
            return 0

        def scans(self) -> Iterator[Scan]:
            return iter(scans)

    return Listed


def scan(
    k: int, ranges: list[float], *, bearings: list[float] | None = None, **fields: Any
) -> Scan:
    """A scan of 3 beams by default, with a zero first increment."""
    b = bearings if bearings is not None else [-0.5, 0.0, 0.5][: len(ranges)]
    values: dict[str, Any] = {
        "index": k,
        "where": f"line {k + 1}",
        "view": View(np.array(ranges, dtype=np.float64), np.array(b, dtype=np.float64), 10.0),
        "odometry": (0.0, 0.0, 0.0) if k == 0 else (0.1, 0.0, 0.0),
        "reference": None,
        "timestamp": float(k),
    }
    values.update(fields)
    return Scan(**values)


@pytest.mark.parametrize(
    ("scans", "message"),
    [
        ([scan(0, [1, 2, 3]), scan(2, [1, 2, 3])], r"scan 1 \(line 3\) has index 2; number"),
        ([scan(0, [1, 2, 3], where="")], r"scan 0 has where = ''; say where it is"),
        ([scan(0, [1, 2, 3]), scan(1, [1, 2])], r"has 2 beams, but the first scan had 3"),
        ([scan(0, [1, 2, 3], bearings=[0.5, 0.0, -0.5])], r"not finite and strictly increasing"),
        ([scan(0, [1, 10.0, 3])], r"beam 1 reads 10.0 with max_range 10.0; .*make it inf"),
        ([scan(0, [1, -1.0, 3])], r"beam 1 reads -1.0 .*a reading that is negative"),
        ([scan(0, [1, 2, 3], odometry=(0.0, 0.0))], r"give the increment since the previous"),
        ([scan(0, [1, 2, 3]), scan(1, [1, 2, 3], odometry=(math.nan, 0.0, 0.0))], r"three finite"),
        ([scan(0, [1, 2, 3], reference=(1.0, 2.0, 0.0))], r"reference of type tuple; give a"),
        ([scan(0, [1, 2, 3], timestamp=math.inf)], r"has timestamp inf; give the scan's time"),
        ([], r"scans\(\) gave no scan of the log"),
    ],
)
def test_check_replay_scans_rejects_each_fault(scans: list[Scan], message: str) -> None:
    with pytest.raises(ConformanceError, match=message):
        check_replay_scans(listed(scans), ReplayKit())


def test_check_replay_repeatable_rejects_a_source_that_reads_only_once() -> None:
    class Once(CarmenLog):
        def scans(self) -> Iterator[Scan]:
            if getattr(self, "_done", False):
                return
            self._done = True
            yield from super().scans()

    with pytest.raises(ConformanceError, match=r"a first read gave 20 scans and a second 0"):
        check_replay_repeatable(Once, ReplayKit())


def test_the_checks_write_their_samples_in_a_directory_they_remove(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    dirs: list[Path] = []
    writer = CarmenLog.write_sample

    def recording(directory: Path, *, malformed: bool = False) -> Path:
        dirs.append(directory)
        return writer(directory, malformed=malformed)

    monkeypatch.setattr(CarmenLog, "write_sample", staticmethod(recording))
    for check in REPLAY_CHECKS:
        getattr(replay_checks, check)(CarmenLog, ReplayKit())
    assert len(set(dirs)) == 4 and not any(d.exists() for d in dirs)
    assert all(d.name.startswith("viewatlas-replay-kit-") for d in dirs)
