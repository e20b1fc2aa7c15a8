"""Cut a stretch of scans out of a CARMEN log and its reference trajectory, for test data.

A dense raw log (``FLASER`` scans, ``ODOM`` lines) comes with a reference file of the format
``viewatlas replay --reference`` reads (``index timestamp x y theta [kind]`` per line, ``#``
comments; ``viewatlas.truth.reference``). This script keeps ``--scans`` scans from scan
``--first`` on:

- **the log**: its header comments, one comment saying where the cut comes from, then every
  line from just after scan ``first - 1`` through scan ``first + scans - 1``. All the ``ODOM``
  lines between the kept scans stay, so the odometry increment of every kept scan but the first
  is unchanged (the first scan of a log has none). Written with gzip (level 9, no name or time
  in the gzip header, so the same cut gives the same bytes).
- **the reference**: its header comments, the same comment, and the lines of the kept scans
  with their indices renumbered from 0; the other fields are copied as they are.

It checks that the reference names every kept scan with the scan's own time stamp, and
prints, as one JSON object, the cut's revisits: scans whose reference pose is within
``--distance`` metres and ``--heading`` degrees of that of a kept scan at least ``--gap``
scans earlier (the rule ``viewatlas replay`` judges by). ``--find`` instead lists the starts
of the ``--scans``-long stretches with the most revisits (counting only those after at least
``--travel`` metres of driving, so that a robot standing still does not count).

Usage, from the repository root (the commands that made ``tests/data/``)::

    .venv/bin/python scripts/cut-log.py LOG REFERENCE --scans 1500 --find
    .venv/bin/python scripts/cut-log.py intel-raw.clf.gz intel-raw.reference.txt \\
        --first 11700 --scans 1500 --out tests/data
    .venv/bin/python scripts/cut-log.py freiburg-079-raw.clf.gz \\
        freiburg-079-raw.reference.txt --first 3200 --scans 300 --out tests/data

The outputs are ``OUT/<stem>-cut.clf.gz`` and ``OUT/<stem>-cut.reference.txt``, where
``<stem>`` is the log's name without ``.clf.gz`` (or ``.log.gz``, ``.gz``, ``.clf``,
``.log``). It runs with the project's interpreter (``.venv/bin/python``).
"""

from __future__ import annotations

import argparse
import gzip
import io
import json
import math
import sys
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from viewatlas.core.atomic import atomic_path
from viewatlas_plugins.carmen import open_log

SCAN_KINDS = ("FLASER", "ROBOTLASER1")
"""The messages that are scans (each one is a scan index)."""

STAMP_TOLERANCE = 1e-3
"""A reference line's time stamp may differ from its scan's by this many seconds at most
(``viewatlas.truth.reference.TIMESTAMP_TOLERANCE``)."""


class CutError(Exception):
    """The inputs do not allow the cut asked for; the message says why."""


@dataclass(frozen=True)
class Log:
    """A CARMEN log as lines.

    Attributes:
        header: the comment lines before the first message.
        lines: every line after the header, newline stripped.
        scans: per scan, the position in ``lines`` of its line.
        stamps: per scan, its time stamp (the ``ipc_timestamp``), seconds.
    """

    header: list[str]
    lines: list[str]
    scans: list[int]
    stamps: list[float]


@dataclass(frozen=True)
class Reference:
    """A reference trajectory file as lines.

    Attributes:
        header: the comment lines before the first pose line.
        rows: per scan index, the fields of its line.
    """

    header: list[str]
    rows: dict[int, list[str]]


def open_text(path: Path) -> Iterator[str]:
    """The lines of a plain or gzip text file (the ``carmen`` reader's own opening)."""
    with open_log(path) as text:
        yield from text


def scan_stamp(fields: list[str]) -> float:
    """The ``ipc_timestamp`` of a ``FLASER`` or ``ROBOTLASER1`` line."""
    if fields[0] == "FLASER":
        n = int(fields[1])
        return float(fields[2 + n + 6])
    n = int(fields[8])
    m = int(fields[9 + n])
    return float(fields[10 + n + m + 11])


def read_log(path: Path) -> Log:
    """Read a CARMEN log's lines and find its scans.

    Raises:
        CutError: a scan line is malformed.
    """
    header: list[str] = []
    lines: list[str] = []
    scans: list[int] = []
    stamps: list[float] = []
    for number, raw in enumerate(open_text(path), 1):
        line = raw.rstrip("\n")
        fields = line.split()
        if not lines and (not fields or fields[0].startswith("#")):
            header.append(line)
            continue
        if fields and fields[0] in SCAN_KINDS:
            try:
                stamps.append(scan_stamp(fields))
            except (IndexError, ValueError):
                raise CutError(f"{path}: line {number}: a malformed {fields[0]} line.") from None
            scans.append(len(lines))
        lines.append(line)
    return Log(header, lines, scans, stamps)


def read_reference(path: Path) -> Reference:
    """Read a reference trajectory file's lines (``index timestamp x y theta [kind]``).

    Raises:
        CutError: a pose line is malformed or names a scan twice.
    """
    header: list[str] = []
    rows: dict[int, list[str]] = {}
    for number, raw in enumerate(open_text(path), 1):
        line = raw.rstrip("\n")
        fields = line.split("#", 1)[0].split()
        if not fields:
            if not rows:
                header.append(line)
            continue
        try:
            index = int(fields[0])
            [float(v) for v in fields[1:5]]
        except ValueError:
            raise CutError(f"{path}: line {number}: not 'index timestamp x y theta'.") from None
        if len(fields) not in (5, 6) or index in rows:
            raise CutError(f"{path}: line {number}: a malformed or repeated pose line.")
        rows[index] = fields
    return Reference(header, rows)


def poses_of(reference: Reference, first: int, count: int) -> NDArray[np.float64]:
    """Rows ``x, y, theta`` of scans ``first`` to ``first + count - 1`` (NaN where none)."""
    poses = np.full((count, 3), np.nan)
    for k in range(count):
        row = reference.rows.get(first + k)
        if row is not None:
            poses[k] = [float(v) for v in row[2:5]]
    return poses


def revisits(
    poses: NDArray[np.float64], gap: int, distance: float, heading: float, travel: float = 0.0
) -> list[tuple[int, int]]:
    """The revisits of a trajectory: ``(scan, earliest earlier scan)`` for each scan within
    ``distance`` metres and ``heading`` radians of a scan at least ``gap`` scans earlier,
    after at least ``travel`` metres of driving in between. NaN poses match nothing."""
    steps = np.hypot(*np.diff(poses[:, :2], axis=0).T)
    travelled = np.concatenate([[0.0], np.cumsum(np.nan_to_num(steps))])
    found: list[tuple[int, int]] = []
    for k in range(gap, len(poses)):
        earlier = poses[: k - gap + 1]
        d = np.hypot(earlier[:, 0] - poses[k, 0], earlier[:, 1] - poses[k, 1])
        dh = np.abs((earlier[:, 2] - poses[k, 2] + np.pi) % (2 * np.pi) - np.pi)
        driven = travelled[k] - travelled[: k - gap + 1] >= travel
        near = (d <= distance) & (dh <= heading) & driven
        if near.any():
            found.append((k, int(np.argmax(near))))
    return found


def write_atomic(path: Path, data: bytes) -> None:
    """Write ``data`` to ``path`` through a temporary file renamed onto it."""
    with atomic_path(path) as tmp:
        tmp.write_bytes(data)


def gzipped(text: str) -> bytes:
    """``text`` as gzip, level 9, with no file name or time in the header."""
    buffer = io.BytesIO()
    with gzip.GzipFile(filename="", mode="wb", compresslevel=9, fileobj=buffer, mtime=0) as gz:
        gz.write(text.encode("utf-8"))
    return buffer.getvalue()


def stem_of(path: Path) -> str:
    """A log's name without its log and compression suffixes."""
    name = path.name
    for suffix in (".gz", ".clf", ".log"):
        name = name.removesuffix(suffix)
    return name


def cut(
    log: Log, reference: Reference, first: int, count: int, log_name: str, reference_name: str
) -> tuple[str, str]:
    """The texts of the cut log and the cut reference.

    Raises:
        CutError: the stretch is not in the log, or the reference does not name each of its
            scans with the scan's time stamp.
    """
    if first < 0 or count < 2 or first + count > len(log.scans):
        raise CutError(
            f"scans {first} to {first + count - 1} are not in the log, which has "
            f"{len(log.scans)} scans (and a cut needs two)."
        )
    for k in range(first, first + count):
        row = reference.rows.get(k)
        if row is None:
            raise CutError(f"the reference names no pose for scan {k}.")
        if abs(float(row[1]) - log.stamps[k]) > STAMP_TOLERANCE:
            raise CutError(
                f"the reference's scan {k} has time stamp {row[1]}, the log's "
                f"{log.stamps[k]:.6f}; they are not of the same log."
            )
    last = first + count - 1
    span = f"scans {first} to {last} ({count} of {len(log.scans)}) of {log_name}"
    note = f"# cut by scripts/cut-log.py: {span}; provenance in tests/data/README.md"
    start = 0 if first == 0 else log.scans[first - 1] + 1
    body = log.lines[start : log.scans[last] + 1]
    log_text = "\n".join([*log.header, note, *body]) + "\n"
    rows = [" ".join([str(k - first), *reference.rows[k][1:]]) for k in range(first, last + 1)]
    ref_note = (
        f"# cut by scripts/cut-log.py: the poses of {span}, from {reference_name}, "
        "indices renumbered from 0"
    )
    reference_text = "\n".join([ref_note, *reference.header, *rows]) + "\n"
    return log_text, reference_text


def main(argv: list[str] | None = None) -> int:
    """Cut, or with ``--find`` list the best stretches; print one JSON object."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("log", type=Path, help="a CARMEN log, plain or gzip")
    parser.add_argument("reference", type=Path, help="its reference trajectory file")
    parser.add_argument("--first", type=int, default=0, help="the first scan kept (0-based)")
    parser.add_argument("--scans", type=int, default=1500, help="how many scans to keep")
    parser.add_argument("--out", type=Path, default=Path("."), metavar="DIR")
    parser.add_argument("--find", action="store_true", help="list the best starts, write nothing")
    parser.add_argument("--step", type=int, default=100, help="--find: try every STEP-th start")
    parser.add_argument("--gap", type=int, default=100, help="revisit gap, scans")
    parser.add_argument("--distance", type=float, default=1.0, help="same place, metres")
    parser.add_argument("--heading", type=float, default=30.0, help="same place, degrees")
    parser.add_argument("--travel", type=float, default=5.0, help="--find: metres driven between")
    args = parser.parse_args(argv)
    heading = math.radians(args.heading)
    try:
        log = read_log(args.log)
        reference = read_reference(args.reference)
        if args.find:
            ranked = []
            for start in range(0, len(log.scans) - args.scans + 1, args.step):
                poses = poses_of(reference, start, args.scans)
                found = revisits(poses, args.gap, args.distance, heading, args.travel)
                path = float(np.nansum(np.hypot(*np.diff(poses[:, :2], axis=0).T)))
                ranked.append({"first": start, "revisits": len(found), "path_m": round(path, 1)})
            ranked.sort(key=lambda r: -float(r["revisits"]))
            print(json.dumps({"scans": args.scans, "best": ranked[:10]}))
            return 0
        log_text, reference_text = cut(
            log, reference, args.first, args.scans, args.log.name, args.reference.name
        )
    except (CutError, OSError) as exc:
        print(f"cut-log: {exc}", file=sys.stderr)
        return 2
    poses = poses_of(reference, args.first, args.scans)
    found = revisits(poses, args.gap, args.distance, heading)
    driven = revisits(poses, args.gap, args.distance, heading, args.travel)
    if not found:
        print("cut-log: the cut holds no revisit; choose another stretch.", file=sys.stderr)
        return 1
    stem = stem_of(args.log)
    log_path = args.out / f"{stem}-cut.clf.gz"
    reference_path = args.out / f"{stem}-cut.reference.txt"
    write_atomic(log_path, gzipped(log_text))
    write_atomic(reference_path, reference_text.encode("utf-8"))
    scan, earlier = driven[0] if driven else found[0]
    turn = abs((poses[scan, 2] - poses[earlier, 2] + math.pi) % math.tau - math.pi)
    result = {
        "log": str(log_path),
        "reference": str(reference_path),
        "from": {"log": str(args.log), "first": args.first, "last": args.first + args.scans - 1},
        "scans": args.scans,
        "revisits": len(found),
        f"revisits_after_{args.travel:g}_m": len(driven),
        "example_revisit": {
            "scan": scan,
            "earlier_scan": earlier,
            "distance_m": round(float(np.hypot(*(poses[scan, :2] - poses[earlier, :2]))), 3),
            "heading_deg": round(math.degrees(turn), 2),
        },
        "bytes": {"log": log_path.stat().st_size, "reference": reference_path.stat().st_size},
    }
    print(json.dumps(result))
    return 0


if __name__ == "__main__":
    sys.exit(main())
