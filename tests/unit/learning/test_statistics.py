"""Per-lap statistics (the paper's Fig. 3): counting from the learner's signals, stats.csv,
stats.png, the stabilisation lap, and the round trip through the model file."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest
from matplotlib.backends.backend_agg import FigureCanvasAgg
from psygnal import Signal

from viewatlas.drawing import save_figure, statistics_figure
from viewatlas.learning.events import (
    LearnerStepDone,
    LinkAdded,
    Localised,
    LoopClosed,
    NeighbourhoodCreated,
    NeighbourhoodsMerged,
    ViewAdded,
)
from viewatlas.learning.statistics import (
    CSV_HEADER,
    SIGNALS,
    LapRow,
    LapStatistics,
    read_csv,
)


class Source:
    """A stand-in for the learner: the same signals, emitted by a script."""

    view_added = Signal(ViewAdded)
    neighbourhood_created = Signal(NeighbourhoodCreated)
    link_added = Signal(LinkAdded)
    neighbourhoods_merged = Signal(NeighbourhoodsMerged)
    loop_closed = Signal(LoopClosed)
    localised = Signal(Localised)
    step_done = Signal(LearnerStepDone)

    def __init__(self) -> None:
        self.step = 0
        self.views = 0
        self.neighbourhoods = 0
        self.cn = 0

    def start(self) -> None:
        """The learner's first view: the first neighbourhood, announced twice (as it does)."""
        self.neighbourhood_created.emit(NeighbourhoodCreated(0, 0, 0))
        self.view_added.emit(ViewAdded(0, 0, 0))
        self.views, self.neighbourhoods = 1, 1
        self._done("new-neighbourhood")

    def _done(self, outcome: str) -> None:
        self.localised.emit(Localised(self.cn, 0, self.step))
        self.step_done.emit(LearnerStepDone(self.step, outcome != "stay", outcome))

    def stay(self) -> None:
        self.step += 1
        self._done("stay")

    def add_view(self) -> None:
        self.step += 1
        self.view_added.emit(ViewAdded(self.views, self.cn, self.step - 1))
        self.views += 1
        self._done("view-added")

    def new_neighbourhood(self) -> None:
        self.step += 1
        nid, vid = self.neighbourhoods, self.views
        self.neighbourhood_created.emit(NeighbourhoodCreated(nid, vid, self.step))
        self.view_added.emit(ViewAdded(vid, nid, self.step))
        self.link_added.emit(LinkAdded(self.cn, 0, nid, vid, self.step))
        self.neighbourhoods, self.views, self.cn = nid + 1, vid + 1, nid
        self._done("new-neighbourhood")

    def close_loop(self, merges: int) -> None:
        self.step += 1
        self.loop_closed.emit(LoopClosed(0, 0, self.cn, self.step))
        for i in range(merges):
            self.neighbourhoods_merged.emit(NeighbourhoodsMerged(0, self.cn - i, 0, 1, self.step))
        self._done("loop-closed")


def scripted() -> tuple[Source, LapStatistics]:
    """Two full laps and a partial one, with every count known in advance."""
    source = Source()
    stats = LapStatistics()
    stats.connect(source)
    source.start()  # 1 view, 1 neighbourhood, 0 commands
    # Lap 1: 10 commands, 4 views added, 2 new neighbourhoods (each with its view).
    for _ in range(4):
        source.add_view()
    source.new_neighbourhood()
    source.stay()
    source.new_neighbourhood()
    source.stay()
    source.stay()
    source.stay()
    stats.end_lap()
    # Lap 2: 8 commands, 1 view added, a loop closure with one merge, a second with two.
    source.add_view()
    source.close_loop(merges=1)
    for _ in range(4):
        source.stay()
    source.close_loop(merges=2)
    source.stay()
    stats.end_lap()
    # A partial lap: 3 commands, 1 new neighbourhood.
    source.stay()
    source.new_neighbourhood()
    source.stay()
    stats.finish()
    return source, stats


EXPECTED = [
    LapRow(1, 10, 7, 3, 0, 3, 0, False),
    LapRow(2, 18, 8, 3, 3, 0, 2, False),
    LapRow(3, 21, 9, 4, 3, 1, 2, True),
]


def test_a_scripted_flow_gives_the_exact_rows() -> None:
    _, stats = scripted()
    assert stats.rows == EXPECTED
    assert stats.complete_rows == EXPECTED[:2]
    assert stats.laps == 2
    assert stats.totals == {
        "commands": 21,
        "views": 9,
        "introduced": 4,
        "merged": 3,
        "active": 1,
        "loop_closures": 2,
    }


def test_per_lap_increments() -> None:
    _, stats = scripted()
    assert [stats.views_added_in(lap) for lap in (1, 2, 3)] == [7, 1, 1]
    assert [stats.commands_in(lap) for lap in (1, 2, 3)] == [10, 8, 3]
    assert [stats.introduced_in(lap) for lap in (1, 2, 3)] == [3, 0, 1]
    assert [stats.merged_in(lap) for lap in (1, 2, 3)] == [0, 3, 0]
    assert [r.active for r in stats.increments] == [3, -3, 1]
    with pytest.raises(ValueError, match=r"no lap 4 was recorded \(laps 1 to 3\)"):
        stats.views_added_in(4)


def test_the_first_view_counts_once_as_a_view_and_a_neighbourhood() -> None:
    source = Source()
    stats = LapStatistics()
    stats.connect(source)
    source.start()
    stats.end_lap()
    assert stats.rows == [LapRow(1, 0, 1, 1, 0, 1)]


def test_a_partial_lap_is_recorded_only_with_commands() -> None:
    source = Source()
    stats = LapStatistics()
    stats.connect(source)
    source.start()
    source.stay()
    stats.end_lap()
    source.stay()
    assert [r.lap for r in stats.rows] == [1]  # the lap in progress is not a row yet
    partial = stats.finish()
    assert partial == LapRow(2, 2, 1, 1, 0, 1, partial=True)
    assert stats.rows[-1] == partial
    assert stats.finish() == partial and len(stats.rows) == 2


def test_a_run_ending_right_after_a_lap_has_no_partial_row() -> None:
    source = Source()
    stats = LapStatistics()
    stats.connect(source)
    source.start()
    source.stay()
    stats.end_lap()
    assert stats.finish() is None
    assert stats.rows == [LapRow(1, 1, 1, 1, 0, 1)]


def test_disconnect_stops_counting() -> None:
    source = Source()
    stats = LapStatistics()
    stats.connect(source)
    source.start()
    stats.disconnect(source)
    source.add_view()  # e.g. the frozen localisation lap
    stats.end_lap()
    assert stats.rows == [LapRow(1, 0, 1, 1, 0, 1)]


def test_nothing_is_counted_after_finish_until_connect_reopens() -> None:
    source, stats = scripted()
    for _ in range(5):  # the localisation lap, driven with the atlas frozen
        source.stay()
    source.add_view()
    assert stats.rows == EXPECTED
    stats.connect(source)  # resuming learning
    source.stay()
    assert stats.finish() == LapRow(3, 22, 9, 4, 3, 1, 2, True)


def test_connect_needs_the_signals() -> None:
    with pytest.raises(TypeError, match=r"object has no signal view_added, .*step_done"):
        LapStatistics().connect(object())


def test_the_learner_has_every_signal_the_statistics_listen_to() -> None:
    from viewatlas.learning.learner import Learner

    for name in SIGNALS:
        assert isinstance(getattr(Learner, name), Signal), name


# -- stats.csv -------------------------------------------------------------------------------


def test_csv_has_the_header_and_a_row_per_lap(tmp_path: Path) -> None:
    _, stats = scripted()
    path = stats.write_csv(tmp_path / "stats.csv")
    assert path.read_text().splitlines() == [
        "lap,commands,views,introduced,merged,active",
        "1,10,7,3,0,3",
        "2,18,8,3,3,0",
        "3,21,9,4,3,1",
    ]
    assert ",".join(CSV_HEADER) == "lap,commands,views,introduced,merged,active"
    assert [r.csv_values() for r in read_csv(path)] == [r.csv_values() for r in EXPECTED]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["stats.csv"]  # no temporary left


def test_read_csv_rejects_other_files(tmp_path: Path) -> None:
    path = tmp_path / "stats.csv"
    path.write_text("lap,views\n1,2\n")
    with pytest.raises(ValueError, match="the header is 'lap,views'"):
        read_csv(path)
    path.write_text("lap,commands,views,introduced,merged,active\n1,10,7,3,1,3\n")
    with pytest.raises(ValueError, match=r"line 2: lap 1: active \(3\) must be introduced"):
        read_csv(path)


# -- stats.png -------------------------------------------------------------------------------


def test_png_is_readable_and_shows_the_curves(tmp_path: Path) -> None:
    _, stats = scripted()
    path = save_figure(statistics_figure(stats), tmp_path / "stats.png")
    image = cv2.imread(str(path))
    assert image is not None and image.shape[2] == 3
    assert image.shape[0] > 300 and image.shape[1] > 500
    assert image.std() > 10.0  # not blank
    colours = np.unique(image.reshape(-1, 3), axis=0)
    assert len(colours) > 20  # several coloured curves, text, grid


def test_figure_is_fig_3_with_commands_on_a_second_axis() -> None:
    _, stats = scripted()
    fig = statistics_figure(stats)
    assert isinstance(fig.canvas, FigureCanvasAgg)
    main, right = fig.axes
    assert "Fig. 3" in main.get_title()
    (legend,) = fig.legends
    labels = [t.get_text() for t in legend.get_texts()]
    assert labels[:5] == [
        "views in VIEWS",
        "neighbourhoods introduced",
        "neighbourhoods merged",
        "active neighbourhoods",
        "commands (right axis)",
    ]
    assert right.get_ylabel() == "commands"
    assert np.asarray(right.lines[0].get_ydata()).tolist() == [10, 18, 21]
    ticks = [t.get_text() for t in main.get_xticklabels()]
    assert ticks == ["1", "2", "3\n(partial)"]


def test_png_of_no_lap_is_still_written(tmp_path: Path) -> None:
    path = save_figure(statistics_figure(LapStatistics()), tmp_path / "stats.png")
    assert cv2.imread(str(path)) is not None


def test_statistics_import_neither_matplotlib_nor_the_pose_side() -> None:
    code = (
        "POSE_SIDE = tuple('viewatlas.' + p for p in ('world', 'truth', 'runs', 'drawing'))\n"
        "import sys\n"
        "from viewatlas.learning.statistics import LapStatistics\n"
        "LapStatistics().to_dict()\n"
        "print(sorted(m for m in sys.modules if m.startswith(('matplotlib', *POSE_SIDE))))\n"
    )
    proc = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=60, check=True
    )
    assert proc.stdout.strip() == "[]"


# -- stabilisation -----------------------------------------------------------------------------


def with_active(values: list[int], *, partial: int | None = None) -> LapStatistics:
    """Statistics whose laps end with ``values`` active neighbourhoods (no merges but the
    last ones, when the count falls)."""
    source = Source()
    stats = LapStatistics()
    stats.connect(source)
    source.start()
    active = 1
    for value in values:
        while active < value:
            source.new_neighbourhood()
            active += 1
        if active > value:
            source.close_loop(merges=active - value)
            active = value
        source.stay()
        stats.end_lap()
    if partial is not None:
        while active < partial:
            source.new_neighbourhood()
            active += 1
        stats.finish()
    return stats


@pytest.mark.parametrize(
    ("active", "lap"),
    [
        ([3, 5, 7, 7, 7, 7], 3),  # grows, then flat
        ([3, 5, 7, 6, 7, 7], 3),  # a merge and a new one again: not growing past 7
        ([3, 5, 7, 6, 8, 8], 5),  # grows again at lap 5
        ([4, 9, 2, 1, 1, 1], 2),  # over-merged: it "stabilises" too
        ([5], 1),
        ([], None),
    ],
)
def test_stabilized_at_lap(active: list[int], lap: int | None) -> None:
    stats = with_active(active)
    assert [r.active for r in stats.rows] == active
    assert stats.stabilized_at_lap() == lap


def test_a_partial_lap_does_not_count_for_stabilisation() -> None:
    stats = with_active([3, 5, 5], partial=9)
    assert stats.rows[-1].partial and stats.rows[-1].active == 9
    assert stats.stabilized_at_lap() == 2


# -- the model file ----------------------------------------------------------------------------


def test_round_trip_through_json_and_resuming_continues() -> None:
    source, stats = scripted()
    data = json.loads(json.dumps(stats.to_dict()))
    again = LapStatistics.from_dict(data)
    assert again.rows == stats.rows
    assert again.totals == stats.totals
    assert again.stabilized_at_lap() == stats.stabilized_at_lap()
    assert again.to_dict() == stats.to_dict()
    # Resuming: the partial lap continues where it stopped, then ends as lap 3.
    again.connect(source)
    source.stay()
    assert again.end_lap() == LapRow(3, 22, 9, 4, 3, 1, 2)
    again.finish()
    assert [r.lap for r in again.rows] == [1, 2, 3]


@pytest.mark.parametrize(
    ("change", "message"),
    [
        (lambda d: d.update(format=7), "have format 7; this version reads format 1"),
        (lambda d: d["laps"][1].update(views=-1), r"laps\[1\]\.views is -1, not a count"),
        (lambda d: d["laps"][1].update(lap=5), r"laps\[1\] is lap 5, expected lap 2"),
        (lambda d: d["laps"][1].update(views=2), "below the lap before; they are cumulative"),
        (lambda d: d["laps"][0].update(active=9), r"active \(9\) must be introduced"),
        (lambda d: d["totals"].pop("merged"), "lack or mistype 'merged'"),
        (lambda d: d.update(finished="yes"), "'finished' is 'yes', not true or false"),
        (lambda d: d["totals"].update(views=1), "totals are below those of the last lap"),
    ],
)
def test_from_dict_rejects_malformed_data_with_one_sentence(change: object, message: str) -> None:
    _, stats = scripted()
    data = json.loads(json.dumps(stats.to_dict()))
    change(data)  # type: ignore[operator]
    with pytest.raises(ValueError, match=message):
        LapStatistics.from_dict(data)
