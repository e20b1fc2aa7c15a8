"""Per-lap statistics of learning: the paper's Fig. 3.

"The statistics are registered for a looped route [...] Supervisor leads the robot several
times along the loop, and the statistics are monitored as functions of the number of full
revolutions. The plotted statistics include the number of: (i) commands; (ii) neighbourhoods
introduced into ATLAS; (iii) merged neighbourhoods; (iv) views introduced into VIEWS. One
additional plot shows the number of active neighbourhoods in ATLAS defined as 'introduced
neighbourhoods minus merged neighbourhoods'" (the paper, section 4).

:class:`LapStatistics` listens to the learner's signals (any object with the signal attributes
``view_added``, ``neighbourhood_created``, ``neighbourhoods_merged``, ``loop_closed`` and
``step_done`` will do) and keeps cumulative counts. The run loop calls :meth:`~LapStatistics.
end_lap` each time the driver completes a lap, and :meth:`~LapStatistics.finish` at the end.
Each lap gives one :class:`LapRow` of counts since the start of learning; ``stats.csv`` holds
them (:meth:`~LapStatistics.write_csv`) and ``stats.png`` plots them
(:func:`viewatlas.drawing.statistics_figure`: drawing is a layer of its own, so this module
loads no plotting library).

The first view counts as a view and as an introduced neighbourhood: the learner creates the
first neighbourhood with it at step 0. A command is a processed step after the first view
(``step_done`` with ``step >= 1``). Nothing is counted after :meth:`~LapStatistics.finish`,
so a lap driven afterwards with the atlas frozen does not change the statistics.

Example:
    >>> from viewatlas.learning.events import LearnerStepDone, NeighbourhoodCreated, ViewAdded
    >>> stats = LapStatistics()
    >>> stats.on_neighbourhood_created(NeighbourhoodCreated(0, 0, 0))
    >>> stats.on_view_added(ViewAdded(0, 0, 0))  # the same view: counted once
    >>> stats.on_step_done(LearnerStepDone(0, False, "new-neighbourhood"))
    >>> for step in (1, 2):
    ...     stats.on_step_done(LearnerStepDone(step, False, "stay"))
    >>> stats.end_lap().csv_values()  # lap, commands, views, introduced, merged, active
    (1, 2, 1, 1, 0, 1)
"""

from __future__ import annotations

import csv
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import IO, Any, Protocol

import numpy as np

from viewatlas.core.atomic import write_with
from viewatlas.learning.events import (
    LearnerStepDone,
    LoopClosed,
    NeighbourhoodCreated,
    NeighbourhoodsMerged,
    ViewAdded,
)

CSV_HEADER: tuple[str, ...] = ("lap", "commands", "views", "introduced", "merged", "active")
"""The columns of ``stats.csv``, in order."""

FORMAT_VERSION = 1
"""The version of the :meth:`LapStatistics.to_dict` layout."""

SIGNALS: tuple[str, ...] = (
    "view_added",
    "neighbourhood_created",
    "neighbourhoods_merged",
    "loop_closed",
    "step_done",
)
"""The signals :meth:`LapStatistics.connect` needs on its source."""

_COUNTS = ("commands", "views", "introduced", "merged", "loop_closures")


class _SignalInstance(Protocol):
    def connect(self, slot: Any) -> Any: ...

    def disconnect(self, slot: Any = None) -> Any: ...


@dataclass(frozen=True, slots=True)
class LapRow:
    """The statistics at the end of lap ``lap``, counted from the start of learning.

    Attributes:
        lap: the lap, from 1 (the number of full revolutions when not ``partial``).
        commands: commands executed.
        views: views in VIEWS (the first view included).
        introduced: neighbourhoods introduced into ATLAS (the first one included).
        merged: neighbourhoods merged away.
        active: ``introduced - merged``, the neighbourhoods in ATLAS.
        loop_closures: loop closures detected.
        partial: whether the run ended before the driver completed this lap.
    """

    lap: int
    commands: int
    views: int
    introduced: int
    merged: int
    active: int
    loop_closures: int = 0
    partial: bool = False

    def __post_init__(self) -> None:
        if self.active != self.introduced - self.merged:
            raise ValueError(
                f"lap {self.lap}: active ({self.active}) must be introduced ({self.introduced}) "
                f"minus merged ({self.merged})."
            )

    def csv_values(self) -> tuple[int, ...]:
        """The row's values in the order of :data:`CSV_HEADER`."""
        return (self.lap, self.commands, self.views, self.introduced, self.merged, self.active)


def _row(lap: int, counts: Mapping[str, int], *, partial: bool = False) -> LapRow:
    introduced, merged = counts["introduced"], counts["merged"]
    return LapRow(
        lap=lap,
        commands=counts["commands"],
        views=counts["views"],
        introduced=introduced,
        merged=merged,
        active=introduced - merged,
        loop_closures=counts["loop_closures"],
        partial=partial,
    )


def _counts_of(row: LapRow) -> dict[str, int]:
    return {name: int(getattr(row, name)) for name in _COUNTS}


class LapStatistics:
    """Cumulative per-lap statistics of learning, collected from the learner's signals.

    Connect it to a learner (:meth:`connect`), or call the ``on_*`` handlers with the
    payloads of :mod:`viewatlas.learning.events` directly. The handlers count nothing after
    :meth:`finish`.
    """

    def __init__(self) -> None:
        self._totals = dict.fromkeys(_COUNTS, 0)
        self._completed: list[LapRow] = []
        self._finished = False
        self._step_views: set[int] = set()  # views announced since the last step_done
        self._connected: list[tuple[_SignalInstance, Any]] = []

    # -- listening --------------------------------------------------------------------

    def connect(self, source: object) -> None:
        """Listen to the signals of ``source`` (a learner, or any holder of such signals).

        Connecting statistics that were finished (for example read back from a model file to
        resume learning) reopens them: counting continues the lap in progress.

        Raises:
            TypeError: ``source`` lacks one of :data:`SIGNALS`.
        """
        missing = [name for name in SIGNALS if not hasattr(getattr(source, name, None), "connect")]
        if missing:
            raise TypeError(
                f"{type(source).__name__} has no signal {', '.join(missing)}; LapStatistics "
                f"listens to {', '.join(SIGNALS)}."
            )
        for name in SIGNALS:
            signal: _SignalInstance = getattr(source, name)
            handler = getattr(self, f"on_{name}")
            if any(signal is connected for connected, _ in self._connected):
                continue  # already listening: count each event once
            signal.connect(handler)
            self._connected.append((signal, handler))
        self._finished = False

    def disconnect(self, source: object | None = None) -> None:
        """Stop listening to ``source``, or to every source when ``None``."""
        keep: list[tuple[_SignalInstance, Any]] = []
        owned = None if source is None else {id(getattr(source, n, None)) for n in SIGNALS}
        for signal, handler in self._connected:
            if owned is None or id(signal) in owned:
                signal.disconnect(handler)
            else:
                keep.append((signal, handler))
        self._connected = keep

    def on_view_added(self, event: ViewAdded) -> None:
        """Count a view that joined VIEWS (once, however many signals announce it)."""
        if not self._finished:
            self._count_view(event.view)

    def on_neighbourhood_created(self, event: NeighbourhoodCreated) -> None:
        """Count an introduced neighbourhood and the view it was created with."""
        if not self._finished:
            self._totals["introduced"] += 1
            self._count_view(event.view)

    def on_neighbourhoods_merged(self, event: NeighbourhoodsMerged) -> None:
        """Count a merged neighbourhood."""
        if not self._finished:
            self._totals["merged"] += 1

    def on_loop_closed(self, event: LoopClosed) -> None:
        """Count a loop closure."""
        if not self._finished:
            self._totals["loop_closures"] += 1

    def on_step_done(self, event: LearnerStepDone) -> None:
        """Count a command (every step after the first view)."""
        if event.step >= 1 and not self._finished:
            self._totals["commands"] += 1
        self._step_views.clear()

    def _count_view(self, view: int) -> None:
        if view not in self._step_views:
            self._step_views.add(view)
            self._totals["views"] += 1

    # -- laps -------------------------------------------------------------------------

    def end_lap(self) -> LapRow:
        """Close the current lap (the driver completed it) and return its row."""
        row = _row(len(self._completed) + 1, self._totals)
        self._completed.append(row)
        self._finished = False
        return row

    def finish(self) -> LapRow | None:
        """End the run: the lap in progress, if it had commands, becomes a partial row.

        Events after it are not counted (the lap driven with the atlas frozen to measure
        localisation, for example), until :meth:`connect` reopens the statistics.

        Returns:
            The partial row, or ``None`` when the run ended right after a lap.
        """
        self._finished = True
        return self._partial()

    def _partial(self) -> LapRow | None:
        done = self._completed[-1].commands if self._completed else 0
        if not self._finished or self._totals["commands"] <= done:
            return None
        return _row(len(self._completed) + 1, self._totals, partial=True)

    @property
    def rows(self) -> list[LapRow]:
        """One row per lap, cumulative; after :meth:`finish`, a last partial lap if any."""
        partial = self._partial()
        return self._completed + ([partial] if partial is not None else [])

    @property
    def complete_rows(self) -> list[LapRow]:
        """The rows of the laps the driver completed."""
        return list(self._completed)

    @property
    def laps(self) -> int:
        """The number of laps completed."""
        return len(self._completed)

    @property
    def totals(self) -> dict[str, int]:
        """The counts so far: commands, views, introduced, merged, active, loop_closures."""
        counts = dict(self._totals)
        counts["active"] = counts["introduced"] - counts["merged"]
        return counts

    @property
    def increments(self) -> list[LapRow]:
        """What each lap added: the difference of each row and the one before.

        ``active`` is the change of active neighbourhoods, negative when merges outnumbered
        introductions.
        """
        previous = dict.fromkeys(_COUNTS, 0)
        out = []
        for row in self.rows:
            counts = _counts_of(row)
            delta = {name: counts[name] - previous[name] for name in _COUNTS}
            out.append(_row(row.lap, delta, partial=row.partial))
            previous = counts
        return out

    def _increment(self, lap: int) -> LapRow:
        rows = self.increments
        if not 1 <= lap <= len(rows):
            have = f"laps 1 to {len(rows)}" if rows else "no lap"
            raise ValueError(f"no lap {lap} was recorded ({have}).")
        return rows[lap - 1]

    def commands_in(self, lap: int) -> int:
        """The commands executed in lap ``lap`` (from 1)."""
        return self._increment(lap).commands

    def views_added_in(self, lap: int) -> int:
        """The views added to VIEWS in lap ``lap`` (from 1; lap 1 includes the first view)."""
        return self._increment(lap).views

    def introduced_in(self, lap: int) -> int:
        """The neighbourhoods introduced in lap ``lap`` (from 1)."""
        return self._increment(lap).introduced

    def merged_in(self, lap: int) -> int:
        """The neighbourhoods merged in lap ``lap`` (from 1)."""
        return self._increment(lap).merged

    def stabilized_at_lap(self) -> int | None:
        """The first lap after which the number of active neighbourhoods no longer grows.

        That is the first completed lap ``L`` with ``active[k] <= active[L]`` for every
        completed lap ``k > L`` (a partial last lap is not counted). Over-merging also
        "stabilises": read it with the merge precision. ``None`` without a completed lap.
        """
        if not self._completed:
            return None
        active = np.array([r.active for r in self._completed], dtype=np.int64)
        later_max = np.full(active.shape, np.iinfo(np.int64).min, dtype=np.int64)
        later_max[:-1] = np.maximum.accumulate(active[::-1])[::-1][1:]
        first = int(np.flatnonzero(later_max <= active)[0])
        return self._completed[first].lap

    # -- files ------------------------------------------------------------------------

    def write_csv(self, path: Path | str) -> Path:
        """Write :attr:`rows` to ``path`` (``stats.csv``) atomically, header
        ``lap,commands,views,introduced,merged,active``."""
        rows = self.rows

        def write(fh: IO[str]) -> None:
            writer = csv.writer(fh, lineterminator="\n")
            writer.writerow(CSV_HEADER)
            writer.writerows(r.csv_values() for r in rows)

        return write_with(path, write)

    # -- the model file ---------------------------------------------------------------

    def to_dict(self) -> dict[str, Any]:
        """The statistics as JSON-compatible data, for the model file."""
        return {
            "format": FORMAT_VERSION,
            "laps": [
                {name: getattr(r, name) for name in (*CSV_HEADER, "loop_closures")}
                for r in self._completed
            ],
            "totals": dict(self._totals),
            "finished": self._finished,
        }

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> LapStatistics:
        """Statistics from :meth:`to_dict`'s data; learning resumed with them continues them.

        Raises:
            ValueError: ``data`` is not such a description; the message says what is wrong.
        """
        if not isinstance(data, Mapping) or data.get("format") != FORMAT_VERSION:
            found = data.get("format") if isinstance(data, Mapping) else type(data).__name__
            raise ValueError(
                f"the lap statistics have format {found!r}; this version reads format "
                f"{FORMAT_VERSION}."
            )
        stats = cls()
        try:
            totals = {name: _count(data["totals"][name], f"totals.{name}") for name in _COUNTS}
            for i, item in enumerate(data["laps"]):
                values = {
                    n: _count(item[n], f"laps[{i}].{n}") for n in (*CSV_HEADER, "loop_closures")
                }
                row = _row_from_values(values)
                if row.lap != i + 1:
                    raise ValueError(f"laps[{i}] is lap {row.lap}, expected lap {i + 1}")
                previous = stats._completed[-1] if stats._completed else None
                if previous is not None and any(
                    getattr(row, n) < getattr(previous, n) for n in _COUNTS
                ):
                    raise ValueError(
                        f"laps[{i}] has a count below the lap before; they are cumulative"
                    )
                stats._completed.append(row)
            finished = data["finished"]
        except (KeyError, TypeError) as exc:
            raise ValueError(f"the lap statistics lack or mistype {exc}.") from None
        if not isinstance(finished, bool):
            raise ValueError(f"the lap statistics' 'finished' is {finished!r}, not true or false.")
        last = stats._completed[-1] if stats._completed else None
        if last is not None and any(totals[n] < getattr(last, n) for n in _COUNTS):
            raise ValueError("the lap statistics' totals are below those of the last lap.")
        stats._totals = totals
        stats._finished = finished
        return stats


def _row_from_values(values: Mapping[str, int]) -> LapRow:
    return LapRow(
        lap=values["lap"],
        commands=values["commands"],
        views=values["views"],
        introduced=values["introduced"],
        merged=values["merged"],
        active=values["active"],
        loop_closures=values.get("loop_closures", 0),
    )


def _count(value: Any, where: str) -> int:
    if not isinstance(value, int) or isinstance(value, bool) or value < 0:
        raise ValueError(f"the lap statistics' {where} is {value!r}, not a count")
    return value


def read_csv(path: Path | str) -> list[LapRow]:
    """The rows of a ``stats.csv`` written by :meth:`LapStatistics.write_csv`.

    ``loop_closures`` and ``partial`` are not in the file: they read as 0 and ``False``.

    Raises:
        ValueError: the file does not have the header :data:`CSV_HEADER` or a row is not
            six integers.
    """
    with open(path, encoding="utf-8", newline="") as fh:
        reader = csv.reader(fh)
        header = tuple(next(reader, ()))
        if header != CSV_HEADER:
            raise ValueError(
                f"{path}: the header is {','.join(header)!r}, not {','.join(CSV_HEADER)!r}."
            )
        rows = []
        for number, values in enumerate(reader, start=2):
            where = f"{path}, line {number}"
            if len(values) != len(CSV_HEADER):
                raise ValueError(f"{where}: {len(values)} values, expected {len(CSV_HEADER)}.")
            try:
                numbers = [int(v) for v in values]
            except ValueError:
                raise ValueError(f"{where}: {','.join(values)!r} are not integers.") from None
            try:
                rows.append(_row_from_values(dict(zip(CSV_HEADER, numbers, strict=True))))
            except ValueError as exc:
                raise ValueError(f"{where}: {exc}") from None
    return rows


__all__ = ["CSV_HEADER", "FORMAT_VERSION", "SIGNALS", "LapRow", "LapStatistics", "read_csv"]
