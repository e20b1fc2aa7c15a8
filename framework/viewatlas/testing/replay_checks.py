"""Conformance checks of the ``replay`` slot (:class:`viewatlas.world.protocols.ReplaySource`).

A replay source reads a recorded log and yields :class:`~viewatlas.world.protocols.Scan`
records. A generic kit cannot know a log format, so a source that wants the full checks
declares the capability ``"sample"`` and provides ``write_sample(directory, *, malformed=False)
-> Path`` (a static method of its factory class, or an attribute of its factory function). It
writes a small valid log of the source's format into ``directory`` (about 20 scans, a few
no-return readings, a reference pose per scan) and returns its path; with ``malformed=True``
the log is that one with exactly one record (a line, a message) made malformed in the
middle, so that skipping it gives one scan fewer.

Checks of one built source take ``(source)``: build it on any log with :func:`make_replay`.
Checks that build sources themselves take ``(impl_or_factory, options=None)`` and write the
samples they read into a temporary directory. Only :func:`check_replay_missing_file` needs
no sample: it applies to every replay source.
"""

from __future__ import annotations

import math
import tempfile
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np

from viewatlas.core.contracts import View
from viewatlas.core.errors import PluginError, UserError
from viewatlas.core.registry import Implementation
from viewatlas.host import check_contract
from viewatlas.testing.building import kit_options, source
from viewatlas.testing.checks import ConformanceError, SlotCheck
from viewatlas.world.pose import Pose
from viewatlas.world.protocols import ReplayContext, ReplaySource, Scan
from viewatlas.world.world import World

ReplaySourceLike = Implementation | Callable[..., Any]
"""A registered replay implementation, or a bare factory ``factory(options, context)``."""

SAMPLE = "sample"
"""The capability of a source that can write a sample log of its format (``write_sample``)."""

MIN_SAMPLE_SCANS = 3
"""The fewest scans a sample log may give: a first one, and increments after it."""

MISSING_NAME = "viewatlas-kit-no-such-log"
"""The name of the path that does not exist, given to :func:`check_replay_missing_file`."""


# -- samples and sources ---------------------------------------------------------------------


@contextmanager
def _scratch() -> Iterator[Path]:
    with tempfile.TemporaryDirectory(prefix="viewatlas-replay-kit-") as directory:
        yield Path(directory)


def write_sample(
    impl_or_factory: ReplaySourceLike, directory: Path, *, malformed: bool = False
) -> Path:
    """Have the source write its sample log into ``directory``; return the log's path.

    Args:
        impl_or_factory: a registered implementation, or a bare factory, whose factory has
            ``write_sample(directory, *, malformed=False)``.
        directory: an existing directory to write in.
        malformed: ask for the sample with exactly one malformed record.

    Raises:
        ConformanceError: there is no ``write_sample``, it raised, or it returned something
            other than the path of a file or directory it wrote.
    """
    src = source(impl_or_factory, "replay")
    writer = getattr(src.factory, "write_sample", None)
    what = "write_sample(directory" + (", malformed=True)" if malformed else ")")
    if not callable(writer):
        raise ConformanceError(
            f"{src.where} declares capability 'sample' but its factory has no write_sample; add "
            f"a static method write_sample(directory, *, malformed=False) -> Path that writes a "
            f"small log of its format, or do not declare 'sample'."
        )
    try:
        path = writer(Path(directory), malformed=malformed)
    except Exception as exc:
        raise ConformanceError(
            f"{src.where}: {what} raised {_reason(exc)}; it must write a small log "
            f"of its format into the directory it is given."
        ) from None
    if not isinstance(path, Path) or not path.exists():
        raise ConformanceError(
            f"{src.where}: {what} returned {path!r}; return the pathlib.Path of the log it wrote."
        )
    return path


def make_replay(
    impl_or_factory: ReplaySourceLike,
    path: Path,
    options: object = None,
    *,
    skip_bad: bool = False,
) -> ReplaySource:
    """Build a replay source on the log at ``path`` the way ``viewatlas replay`` would.

    Args:
        impl_or_factory: a registered :class:`~viewatlas.core.registry.Implementation`, or a bare
            factory ``factory(options, context)`` (its ``Options`` attribute, if any, gives
            the default options).
        path: the log; the factory gets ``ReplayContext(path, skip_bad)``.
        options: an options instance, a mapping of option values (checked like a config
            table), or ``None`` for the defaults.
        skip_bad: skip malformed records instead of stopping.

    Raises:
        ConformanceError: the factory raised, or built something that is not a replay source.
    """
    src = source(impl_or_factory, "replay")
    opts = kit_options(src.options, options, src.where)
    try:
        built = src.factory(opts, ReplayContext(Path(path), skip_bad))
    except Exception as exc:
        raise ConformanceError(
            f"{src.where} does not build on {path}: factory(options, context) raised "
            f"{_reason(exc)}; it must build from its default options and a "
            f"ReplayContext."
        ) from None
    try:
        check_contract("replay", src.where, built)
    except PluginError as exc:
        raise ConformanceError(
            f"{exc} A replay source needs the property skipped and scans()."
        ) from None
    result: ReplaySource = built
    return result


def read_scans(replay: ReplaySource, what: str = "the log") -> list[Scan]:
    """Every scan ``replay`` gives, read to the end.

    Raises:
        ConformanceError: reading raised, or gave something other than :class:`Scan` records.
    """
    try:
        scans = list(replay.scans())
    except Exception as exc:
        raise ConformanceError(
            f"reading {what} raised {_reason(exc)}; a replay source must read the "
            f"logs it writes itself."
        ) from None
    for k, scan in enumerate(scans):
        if not isinstance(scan, Scan):
            raise ConformanceError(
                f"scans() gave a {type(scan).__name__} as record {k} of {what}; yield "
                f"viewatlas.world.protocols.Scan records."
            )
    return scans


def _skipped(replay: ReplaySource, when: str) -> int:
    try:
        skipped = replay.skipped
    except Exception as exc:
        raise ConformanceError(
            f"reading skipped {when} raised {_reason(exc)}; it is the count of "
            f"the malformed records skipped so far."
        ) from None
    if not isinstance(skipped, int) or isinstance(skipped, bool) or skipped < 0:
        raise ConformanceError(
            f"skipped is {skipped!r} {when}; it must be an int >= 0, the count of the malformed "
            f"records skipped so far."
        )
    return skipped


def _reason(exc: BaseException) -> str:
    """``"Type: message"``, without the message's closing full stop."""
    return f"{type(exc).__name__}: {str(exc).rstrip('. ')}"


def _label(scan: Scan, k: int) -> str:
    where = scan.where if isinstance(scan.where, str) and scan.where else "?"
    return f"scan {k} ({where})"


def _names(message: str, path: Path) -> bool:
    return str(path) in message or str(path.resolve()) in message


# -- checks of one built source ----------------------------------------------------------------


def check_replay_scans(replay: ReplaySource) -> None:
    """Check every scan the source gives.

    Scans come with ``index`` 0, 1, ... in order and a non-empty ``where``. Each view has
    float64 ranges and bearings of one beam count for the whole log, strictly increasing
    finite bearings, a finite positive ``max_range``, no NaN, no negative reading and none at
    or beyond ``max_range`` (no returns are ``inf``, and ``no_return`` is ``"inf"``), and a
    compass that is ``None`` or finite. ``odometry`` is a tuple of three finite floats,
    ``(0.0, 0.0, 0.0)`` for the first scan; ``reference`` is a ``Pose`` or ``None``; the time
    stamp is a finite number.

    Raises:
        ConformanceError: a scan breaks one of these; the message names it and what to fix.
    """
    scans = read_scans(replay)
    if not scans:
        raise ConformanceError("scans() gave no scan of the log; a replay source reads them all.")
    beams: int | None = None
    for k, scan in enumerate(scans):
        label = _label(scan, k)
        if not isinstance(scan.index, int) or isinstance(scan.index, bool) or scan.index != k:
            raise ConformanceError(
                f"{label} has index {scan.index!r}; number the scans 0, 1, 2, ... in the order "
                f"they are yielded."
            )
        if not isinstance(scan.where, str) or not scan.where:
            raise ConformanceError(
                f"scan {k} has where = {scan.where!r}; say where it is in the file, as a "
                f"non-empty str such as 'line 123' or 'message 45'."
            )
        beams = _check_view(scan.view, label, beams)
        _check_odometry(scan.odometry, label, first=k == 0)
        if scan.reference is not None and not isinstance(scan.reference, Pose):
            raise ConformanceError(
                f"{label} has a reference of type {type(scan.reference).__name__}; give a "
                f"viewatlas.world.pose.Pose, or None when the log has no reference pose."
            )
        stamp = scan.timestamp
        if (
            not isinstance(stamp, int | float)
            or isinstance(stamp, bool)
            or not math.isfinite(stamp)
        ):
            raise ConformanceError(
                f"{label} has timestamp {stamp!r}; give the scan's time stamp in seconds, a "
                f"finite float."
            )


def _check_view(view: object, label: str, beams: int | None) -> int:
    if not isinstance(view, View):
        raise ConformanceError(
            f"{label}: its view is a {type(view).__name__}; give a viewatlas.core.contracts.View."
        )
    for name in ("ranges", "bearings"):
        array = getattr(view, name)
        if not isinstance(array, np.ndarray) or array.dtype != np.float64 or array.ndim != 1:
            kind = array.dtype if isinstance(array, np.ndarray) else type(array).__name__
            raise ConformanceError(
                f"{label}: the view's {name} are a {kind} of shape "
                f"{getattr(array, 'shape', '?')}; give a 1-D float64 numpy array."
            )
    ranges, bearings = view.ranges, view.bearings
    if bearings.shape != ranges.shape or ranges.size == 0:
        raise ConformanceError(
            f"{label}: the view has {ranges.size} ranges and {bearings.size} bearings; give one "
            f"bearing per range, and at least one beam."
        )
    if beams is not None and ranges.size != beams:
        raise ConformanceError(
            f"{label} has {ranges.size} beams, but the first scan had {beams}; every scan of a "
            f"log has the beam count of its first (report a scan of another count as malformed)."
        )
    if not np.all(np.isfinite(bearings)) or not np.all(np.diff(bearings) > 0):
        raise ConformanceError(
            f"{label}: the bearings are not finite and strictly increasing; give them "
            f"counter-clockwise from the heading (reverse a scan recorded clockwise)."
        )
    max_range = view.max_range
    if not isinstance(max_range, int | float) or not (math.isfinite(max_range) and max_range > 0):
        raise ConformanceError(
            f"{label}: the view's max_range is {max_range!r}; give the finite max range of the "
            f"scan, in metres."
        )
    nan = np.flatnonzero(np.isnan(ranges))
    if nan.size:
        raise ConformanceError(
            f"{label}: the ranges hold NaN at beams {nan[:5].tolist()}; a reading that is NaN, "
            f"negative or at or beyond the max range is a no return: make it inf."
        )
    with np.errstate(invalid="ignore"):
        bad = np.flatnonzero((ranges < 0) | (np.isfinite(ranges) & (ranges >= max_range)))
    if bad.size:
        raise ConformanceError(
            f"{label}: beam {int(bad[0])} reads {float(ranges[bad[0]])!r} with max_range "
            f"{max_range!r}; a reading that is negative or at or beyond the max range is a no "
            f"return: make it inf."
        )
    if view.no_return != "inf":
        raise ConformanceError(
            f"{label}: the view's no_return is {view.no_return!r}; a replayed view gives its no "
            f"returns as inf, so say no_return='inf'."
        )
    compass = view.compass
    if compass is not None and (
        not isinstance(compass, int | float)
        or isinstance(compass, bool)
        or not math.isfinite(compass)
    ):
        raise ConformanceError(
            f"{label}: the view's compass is {compass!r}; give None (the logs have no compass) "
            f"or a finite heading reading in radians."
        )
    return int(ranges.size)


def _check_odometry(odometry: object, label: str, *, first: bool) -> None:
    if (
        not isinstance(odometry, tuple)
        or len(odometry) != 3
        or not all(
            isinstance(v, float | int) and not isinstance(v, bool) and math.isfinite(v)
            for v in odometry
        )
    ):
        raise ConformanceError(
            f"{label} has odometry {odometry!r}; give the increment since the previous scan as "
            f"a tuple of three finite floats (dx, dy, dtheta)."
        )
    if first and tuple(odometry) != (0.0, 0.0, 0.0):
        raise ConformanceError(
            f"the first scan ({label}) has odometry {odometry!r}; it has no previous scan, so "
            f"its increment is (0.0, 0.0, 0.0) (give increments, not odometry poses)."
        )


def _same_view(a: View, b: View) -> bool:
    # NaN is check_replay_scans's to report: here it compares equal to itself.
    return (
        a.max_range == b.max_range
        and a.no_return == b.no_return
        and a.compass == b.compass
        and np.array_equal(a.bearings, b.bearings, equal_nan=True)
        and np.array_equal(a.ranges, b.ranges, equal_nan=True)
    )


def check_replay_repeatable(replay: ReplaySource) -> None:
    """Check that reading the log twice gives the same scans and the same ``skipped``.

    ``scans()`` must start again from the start of the log each time it is called: the two
    reads must give as many scans, with equal views (as :meth:`View.equals`), odometry,
    reference poses, time stamps and places in the file.

    Raises:
        ConformanceError: the second read differs from the first.
    """
    first = read_scans(replay, "the log a first time")
    skipped = _skipped(replay, "after a first read")
    second = read_scans(replay, "the log a second time")
    again = _skipped(replay, "after a second read")
    if len(first) != len(second):
        raise ConformanceError(
            f"a first read gave {len(first)} scans and a second {len(second)}; every call of "
            f"scans() reads the log again from its start."
        )
    for k, (a, b) in enumerate(zip(first, second, strict=True)):
        same = (
            _same_view(a.view, b.view)
            and a.odometry == b.odometry
            and a.reference == b.reference
            and a.timestamp == b.timestamp
            and a.where == b.where
        )
        if not same:
            raise ConformanceError(
                f"{_label(a, k)} differs between two reads of the log (its view, odometry, "
                f"reference, timestamp or where); every call of scans() must read the log "
                f"again from its start and keep no state from an earlier read."
            )
    if skipped != again:
        raise ConformanceError(
            f"skipped is {skipped} after a first read and {again} after a second; count the "
            f"records skipped in the current read (reset the count when scans() starts)."
        )


# -- checks that build sources -----------------------------------------------------------------


def check_replay_contract(impl_or_factory: ReplaySourceLike, options: object = None) -> None:
    """Check that the source builds on its own sample and honours the ReplaySource protocol.

    Built on ``write_sample``'s log (``ReplayContext(path)``), it must have ``skipped`` and
    ``scans()`` (:func:`viewatlas.host.check_contract`), ``skipped`` must be an int (0 before
    and after reading a valid log), and the sample must give at least
    :data:`MIN_SAMPLE_SCANS` scans.

    Raises:
        ConformanceError: it does not build, misses a member, ``skipped`` is not an int, or
            the sample gives too few scans.
    """
    with _scratch() as directory:
        path = write_sample(impl_or_factory, directory)
        replay = make_replay(impl_or_factory, path, options)
        before = _skipped(replay, "before reading")
        scans = read_scans(replay, f"its own sample {path.name}")
        after = _skipped(replay, "after reading its valid sample")
    if before != 0 or after != 0:
        raise ConformanceError(
            f"skipped is {before} before reading and {after} after reading a valid log; it "
            f"counts only malformed records skipped, so it must stay 0."
        )
    if len(scans) < MIN_SAMPLE_SCANS:
        raise ConformanceError(
            f"its sample log gives {len(scans)} scan(s); write_sample must write about 20 scans, "
            f"at least {MIN_SAMPLE_SCANS}."
        )


def check_replay_missing_file(impl_or_factory: ReplaySourceLike, options: object = None) -> None:
    """Check that a log that does not exist is a :class:`~viewatlas.core.errors.UserError`.

    Building the source on a path that does not exist, or reading its scans, must raise a
    ``UserError`` (such as :class:`~viewatlas.core.errors.LogError`) whose message names the path,
    so that ``viewatlas replay`` ends with one sentence instead of a traceback; no other
    exception, and no scans.

    Raises:
        ConformanceError: nothing was raised, another exception was, or the message does not
            name the path.
    """
    src = source(impl_or_factory, "replay")
    opts = kit_options(src.options, options, src.where)
    with _scratch() as directory:
        path = directory / MISSING_NAME
        stage = "building"
        try:
            built = src.factory(opts, ReplayContext(path))
            stage = "reading"
            count = len(list(built.scans()))
        except UserError as exc:
            if not _names(str(exc), path):
                raise ConformanceError(
                    f"{src.where}: {stage} a log that does not exist raised {_reason(exc)}, "
                    f"which does not name the path {path}; name it, so that the user knows "
                    f"which file is missing."
                ) from None
            return
        except Exception as exc:
            raise ConformanceError(
                f"{src.where}: {stage} a log that does not exist raised {_reason(exc)}; raise "
                f"viewatlas.core.errors.UserError (LogError) naming the path instead, so that the "
                f"user gets one sentence, not a traceback."
            ) from None
    raise ConformanceError(
        f"{src.where}: reading a log that does not exist ({path}) gave {count} scan(s) and no "
        f"error; raise viewatlas.core.errors.UserError (LogError) naming the path."
    )


def check_replay_malformed(impl_or_factory: ReplaySourceLike, options: object = None) -> None:
    """Check how the source meets the malformed record of its malformed sample.

    Without ``skip_bad``, reading it must raise a :class:`~viewatlas.core.errors.UserError` whose
    message names the file. With ``skip_bad``, it must give one scan fewer than the valid
    sample and count ``skipped == 1``.

    Raises:
        ConformanceError: the malformed record is read without an error, raises another
            exception or a message without the file, or is not skipped and counted once.
    """
    src = source(impl_or_factory, "replay")
    with _scratch() as directory:
        valid = read_scans(
            make_replay(impl_or_factory, write_sample(impl_or_factory, directory), options),
            "its own valid sample",
        )
        path = write_sample(impl_or_factory, directory, malformed=True)
        strict = make_replay(impl_or_factory, path, options)
        try:
            count = len(list(strict.scans()))
        except UserError as exc:
            if not _names(str(exc), path):
                raise ConformanceError(
                    f"{src.where}: the malformed record of its sample raised {_reason(exc)}, "
                    f"which does not name the file {path}; name the file, where in it, and "
                    f"what is wrong."
                ) from None
        except Exception as exc:
            raise ConformanceError(
                f"{src.where}: the malformed record of its sample raised {_reason(exc)}; raise "
                f"viewatlas.core.errors.UserError (LogError) naming the file, where in it, and "
                f"what is wrong."
            ) from None
        else:
            raise ConformanceError(
                f"{src.where}: its malformed sample read without an error ({count} scans); "
                f"without skip_bad, a malformed record raises viewatlas.core.errors.UserError "
                f"(LogError) naming the file (or write_sample(malformed=True) wrote no "
                f"malformed record)."
            )
        lenient = make_replay(impl_or_factory, path, options, skip_bad=True)
        try:
            kept = list(lenient.scans())
        except Exception as exc:
            raise ConformanceError(
                f"{src.where}: with skip_bad, the malformed record of its sample raised "
                f"{_reason(exc)}; with skip_bad, skip a malformed record and count "
                f"it in skipped instead of stopping."
            ) from None
        skipped = _skipped(lenient, "after reading its malformed sample with skip_bad")
    if len(kept) != len(valid) - 1 or skipped != 1:
        raise ConformanceError(
            f"{src.where}: with skip_bad, its malformed sample gave {len(kept)} scans and "
            f"skipped = {skipped}, but its valid sample gives {len(valid)}; skip the one "
            f"malformed record and count it: {len(valid) - 1} scans and skipped = 1."
        )


# -- the catalogue -----------------------------------------------------------------------------

_OneSourceCheck = Callable[[ReplaySource], None]


def _on_sample(check: _OneSourceCheck) -> SlotCheck:
    def run(impl: Implementation, world: World | None) -> None:
        with _scratch() as directory:
            check(make_replay(impl, write_sample(impl, directory)))

    return SlotCheck("replay", check.__name__, run, requires=frozenset({SAMPLE}))


def _building(
    check: Callable[[ReplaySourceLike], None], *, requires: tuple[str, ...] = (), gate: bool = False
) -> SlotCheck:
    def run(impl: Implementation, world: World | None) -> None:
        check(impl)

    return SlotCheck("replay", check.__name__, run, requires=frozenset(requires), gate=gate)


CHECKS: tuple[SlotCheck, ...] = (
    _building(check_replay_contract, requires=(SAMPLE,), gate=True),
    _on_sample(check_replay_scans),
    _on_sample(check_replay_repeatable),
    _building(check_replay_missing_file),
    _building(check_replay_malformed, requires=(SAMPLE,)),
)
"""The checks of the ``replay`` slot, in the order they run."""


__all__ = [
    "CHECKS",
    "MIN_SAMPLE_SCANS",
    "MISSING_NAME",
    "SAMPLE",
    "ReplaySourceLike",
    "check_replay_contract",
    "check_replay_malformed",
    "check_replay_missing_file",
    "check_replay_repeatable",
    "check_replay_scans",
    "make_replay",
    "read_scans",
    "write_sample",
]
