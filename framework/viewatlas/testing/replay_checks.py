"""Conformance checks of the ``replay`` slot (:class:`viewatlas.world.protocols.ReplaySource`).

A replay source reads a recorded log and yields :class:`~viewatlas.world.protocols.Scan`
records. A generic kit cannot know a log format, so a source that wants the full checks
declares the capability ``"sample"`` and provides ``write_sample(directory, *, malformed=False)
-> Path`` (a static method of its factory class, or an attribute of its factory function). It
writes a small valid log of the source's format into ``directory`` (about 20 scans, a few
no-return readings, a reference pose per scan) and returns its path; with ``malformed=True``
the log is that one with exactly one record (a line, a message) made malformed in the
middle, so that skipping it gives one scan fewer.

Every check is ``check_replay_*(impl, kit)`` with a :class:`ReplayKit`: it has the source
write its samples into a temporary directory of its own (removed when the check ends) and
builds sources on them; it raises :class:`ConformanceError` with a message that says what to
fix. Only :func:`check_replay_missing_file` needs no sample: it applies to every replay source.
"""

from __future__ import annotations

import dataclasses
import math
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any, ClassVar

import numpy as np

from viewatlas.core.contracts import View
from viewatlas.core.errors import UserError
from viewatlas.testing.building import kit_options, source
from viewatlas.testing.checks import ConformanceError, SlotCheck
from viewatlas.testing.kit import UNSET, Checked, Kit
from viewatlas.world.pose import Pose
from viewatlas.world.protocols import ReplayContext, ReplaySource, Scan

SAMPLE = "sample"
"""The capability of a source that can write a sample log of its format (``write_sample``)."""

MIN_SAMPLE_SCANS = 3
"""The fewest scans a sample log may give: a first one, and increments after it."""

MISSING_NAME = "viewatlas-kit-no-such-log"
"""The name of the path that does not exist, given to :func:`check_replay_missing_file`."""


@dataclass(frozen=True, eq=False)
class ReplayKit(Kit):
    """Builds replay sources on a log, and has them write their sample logs.

    Attributes:
        log: the log :meth:`build` builds on (the checks build on the samples they write,
            with :meth:`on`).
        skip_bad: build sources that skip malformed records instead of stopping.
    """

    slot: ClassVar[str] = "replay"
    needs: ClassVar[str] = "A replay source needs the property skipped and scans()."

    log: Path | None = None
    skip_bad: bool = False

    def context(self, seed: int) -> ReplayContext:
        """``ReplayContext(log, skip_bad)`` (a replay source gets no generator); a
        ``ValueError`` when the kit has no :attr:`log`."""
        if self.log is None:
            raise ValueError(
                "a replay kit builds on a log: give ReplayKit(log=...), or kit.on(log)"
            )
        return ReplayContext(Path(self.log), self.skip_bad)

    def on(self, log: Path, *, skip_bad: bool = False) -> ReplayKit:
        """This kit, building on ``log`` (with ``skip_bad``)."""
        return dataclasses.replace(self, log=Path(log), skip_bad=skip_bad)

    def unchecked(self, impl: Checked, options: object = UNSET) -> Any:
        """What the factory gives on :meth:`context`, unchecked: what it raises passes."""
        src = source(impl, self.slot)
        opts = kit_options(src.options, self.options if options is UNSET else options, src.where)
        return src.factory(opts, self.context(self.seed))

    def built_on(self) -> str:
        """`` on LOG``: a replay source is built on a log."""
        return f" on {self.log}"

    @contextmanager
    def scratch(self) -> Iterator[Path]:
        """A temporary directory for one check's samples, removed when it ends."""
        with tempfile.TemporaryDirectory(prefix="viewatlas-replay-kit-") as directory:
            yield Path(directory)

    def sample(self, impl: Checked, directory: Path, *, malformed: bool = False) -> Path:
        """Have the source's ``write_sample`` write its sample log (the one with a malformed
        record when ``malformed``) into the existing ``directory``; give the log's path.

        Raises:
            ConformanceError: there is no ``write_sample``, it raised, or it returned something
                other than the path of a file or directory it wrote.
        """
        src = source(impl, self.slot)
        writer = getattr(src.factory, "write_sample", None)
        what = "write_sample(directory" + (", malformed=True)" if malformed else ")")
        if not callable(writer):
            raise ConformanceError(
                f"{src.where} declares capability 'sample' but its factory has no write_sample; "
                f"add a static method write_sample(directory, *, malformed=False) -> Path that "
                f"writes a small log of its format, or do not declare 'sample'."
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
                f"{src.where}: {what} returned {path!r}; return the pathlib.Path of the log it "
                f"wrote."
            )
        return path


@contextmanager
def _on_sample(impl: Checked, kit: ReplayKit) -> Iterator[ReplaySource]:
    """A source built on its own valid sample, written for this check only."""
    with kit.scratch() as directory:
        yield kit.on(kit.sample(impl, directory)).build(impl)


def _read(replay: ReplaySource, what: str = "the log") -> list[Scan]:
    """Every scan ``replay`` gives, read to the end, checked to be :class:`Scan` records."""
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


def _finite(value: object) -> bool:
    """A finite int or float (not a bool)."""
    return isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value)


# -- the checks ----------------------------------------------------------------------------------


def check_replay_scans(impl: Checked, kit: ReplayKit) -> None:
    """Check every scan the source gives of its sample.

    Scans come with ``index`` 0, 1, ... in order and a non-empty ``where``. Each view has
    float64 ranges and bearings of one beam count for the whole log, strictly increasing
    finite bearings, a finite positive ``max_range``, no NaN, no negative reading and none at
    or beyond ``max_range`` (no returns are ``inf``, and ``no_return`` is ``"inf"``), and a
    compass that is ``None`` or finite. ``odometry`` is a tuple of three finite floats,
    ``(0.0, 0.0, 0.0)`` for the first scan; ``reference`` is a ``Pose`` or ``None``; the time
    stamp is a finite number."""
    with _on_sample(impl, kit) as replay:
        scans = _read(replay)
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
        if not _finite(scan.timestamp):
            raise ConformanceError(
                f"{label} has timestamp {scan.timestamp!r}; give the scan's time stamp in "
                f"seconds, a finite float."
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
    if view.compass is not None and not _finite(view.compass):
        raise ConformanceError(
            f"{label}: the view's compass is {view.compass!r}; give None (the logs have no "
            f"compass) or a finite heading reading in radians."
        )
    return int(ranges.size)


def _check_odometry(odometry: object, label: str, *, first: bool) -> None:
    if not isinstance(odometry, tuple) or len(odometry) != 3 or not all(map(_finite, odometry)):
        raise ConformanceError(
            f"{label} has odometry {odometry!r}; give the increment since the previous scan as "
            f"a tuple of three finite floats (dx, dy, dtheta)."
        )
    if first and tuple(odometry) != (0.0, 0.0, 0.0):
        raise ConformanceError(
            f"the first scan ({label}) has odometry {odometry!r}; it has no previous scan, so "
            f"its increment is (0.0, 0.0, 0.0) (give increments, not odometry poses)."
        )


def check_replay_repeatable(impl: Checked, kit: ReplayKit) -> None:
    """Check that reading its sample twice gives the same scans and the same ``skipped``.

    ``scans()`` must start again from the start of the log each time it is called: the two
    reads must give as many scans, with equal views (as :meth:`View.equals`), odometry,
    reference poses, time stamps and places in the file."""
    with _on_sample(impl, kit) as replay:
        first = _read(replay, "the log a first time")
        skipped = _skipped(replay, "after a first read")
        second = _read(replay, "the log a second time")
        again = _skipped(replay, "after a second read")
    if len(first) != len(second):
        raise ConformanceError(
            f"a first read gave {len(first)} scans and a second {len(second)}; every call of "
            f"scans() reads the log again from its start."
        )
    for k, (a, b) in enumerate(zip(first, second, strict=True)):
        same = (
            a.view.equals(b.view, nan_equal=True)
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


def check_replay_contract(impl: Checked, kit: ReplayKit) -> None:
    """Check that the source builds on its own sample and honours the ReplaySource protocol.

    Built on ``write_sample``'s log (``ReplayContext(path)``), it must have ``skipped`` and
    ``scans()`` (:func:`viewatlas.host.check_contract`), ``skipped`` must be an int (0 before
    and after reading a valid log), and the sample must give at least
    :data:`MIN_SAMPLE_SCANS` scans."""
    with kit.scratch() as directory:
        path = kit.sample(impl, directory)
        replay = kit.on(path).build(impl)
        before = _skipped(replay, "before reading")
        scans = _read(replay, f"its own sample {path.name}")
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


def check_replay_missing_file(impl: Checked, kit: ReplayKit) -> None:
    """Check that a log that does not exist is a :class:`~viewatlas.core.errors.UserError`.

    Building the source on a path that does not exist, or reading its scans, must raise a
    ``UserError`` (such as :class:`~viewatlas.core.errors.LogError`) whose message names the path,
    so that ``viewatlas replay`` ends with one sentence instead of a traceback; no other
    exception, and no scans."""
    src = source(impl, kit.slot)
    with kit.scratch() as directory:
        path = directory / MISSING_NAME
        stage = "building"
        try:
            built = kit.on(path).unchecked(impl)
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


def check_replay_malformed(impl: Checked, kit: ReplayKit) -> None:
    """Check how the source meets the malformed record of its malformed sample.

    Without ``skip_bad``, reading it must raise a :class:`~viewatlas.core.errors.UserError` whose
    message names the file. With ``skip_bad``, it must give one scan fewer than the valid
    sample and count ``skipped == 1``."""
    src = source(impl, kit.slot)
    with kit.scratch() as directory:
        valid = _read(kit.on(kit.sample(impl, directory)).build(impl), "its own valid sample")
        path = kit.sample(impl, directory, malformed=True)
        strict = kit.on(path).build(impl)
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
        lenient = kit.on(path, skip_bad=True).build(impl)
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


# -- the catalogue ---------------------------------------------------------------------------------

KIT = ReplayKit
"""The kit the ``replay`` checks take."""

CHECKS: tuple[SlotCheck, ...] = tuple(
    SlotCheck.of("replay", check, **how)
    for check, how in (
        (check_replay_contract, {"requires": (SAMPLE,), "gate": True}),
        (check_replay_scans, {"requires": (SAMPLE,)}),
        (check_replay_repeatable, {"requires": (SAMPLE,)}),
        (check_replay_missing_file, {}),
        (check_replay_malformed, {"requires": (SAMPLE,)}),
    )
)
"""The checks of the ``replay`` slot, in the order they run."""


__all__ = [
    "CHECKS",
    "KIT",
    "MIN_SAMPLE_SCANS",
    "MISSING_NAME",
    "SAMPLE",
    "ReplayKit",
    "check_replay_contract",
    "check_replay_malformed",
    "check_replay_missing_file",
    "check_replay_repeatable",
    "check_replay_scans",
]
