"""``ClosureLog``: every loop-closure candidate the learner tests, ``closures.csv`` and the
precision-recall curve over the final matches threshold."""

from __future__ import annotations

import csv
import math
from pathlib import Path

import numpy as np
import pytest

from places import AheadMemory, LetterChange, PlaceEncoder, view
from viewatlas.core.contracts import Command
from viewatlas.learning.events import ClosureTested, ViewAdded
from viewatlas.learning.learner import Learner
from viewatlas.truth.closures import COLUMNS, ClosureLog

# -- a learner on a corridor of places (as in test_learner.py) ---------------------------------


def learner() -> Learner:
    return Learner(PlaceEncoder(), LetterChange(), AheadMemory())


def test_rows_are_recorded_from_the_learners_signal(tmp_path: Path) -> None:
    lap = [(place, float(i)) for place in range(3) for i in range(3)]  # places A, B, C
    flow = lap + lap[:3]  # ... and back at A: the loop closes at step 9
    place_of = [place for place, _ in flow]
    log = ClosureLog(lambda a, b: place_of[a] == place_of[b], np.zeros(len(flow), bool), 3)
    model = learner()
    log.connect(model)
    model.start(view(*flow[0]))
    outcomes = [model.process(Command(0.0, 1.0), view(*v)).outcome for v in flow[1:]]
    assert outcomes[8] == "loop-closed"
    assert len(log.rows) == 1
    row = log.rows[0]
    assert (row.step, row.view, row.neighbourhood) == (9, 0, 0)
    assert row.reachable and row.accepted and row.matched == 3 and row.score == 0.0
    assert log.rv_step[0] == 0
    assert log.correct() == [True]

    path = log.write_csv(tmp_path / "closures.csv")
    with path.open() as fh:
        header, *rows = list(csv.reader(fh))
    assert (
        tuple(header)
        == COLUMNS
        == (
            "scan",
            "candidate_rv",
            "candidate_scan",
            "candidate_neighbourhood",
            "score",
            "tr_reachable",
            "eligible",
            "matched",
            "residual",
            "accepted",
            "correct",
        )
    )
    assert rows == [["9", "0", "0", "0", "0.0000", "1", "1", "3", "0.0000", "1", "1"]]


def test_no_listener_no_report() -> None:
    """The learner builds no ClosureTested unless someone listens."""
    model = learner()
    seen: list[object] = []
    model.loop_closed.connect(seen.append)
    lap = [(place, float(i)) for place in range(3) for i in range(3)]
    model.start(view(*lap[0]))
    for v in lap[1:] + lap[:3]:
        model.process(Command(0.0, 1.0), view(*v))
    assert len(seen) == 1 and len(model.closure_tested) == 0


# -- the precision-recall curve on a hand-made case ---------------------------------------------

CORRECT = {(10, 1), (20, 3), (40, 1)}
"""(scan, candidate scan) pairs that show the same place; candidate RV k was read at scan k."""


def hand_made(with_reference: bool = True) -> ClosureLog:
    revisit = np.zeros(50, dtype=bool)
    revisit[[10, 20, 40]] = True  # scan 30 is no revisit
    log = ClosureLog(
        (lambda a, b: (a, b) in CORRECT) if with_reference else None,
        revisit if with_reference else None,
        min_matches=5,
    )
    model = learner()
    log.connect(model)
    for rv in (1, 2, 3):
        model.view_added.emit(ViewAdded(rv, 0, rv))

    def tested(scan: int, rv: int, reachable: bool, matched: int, accepted: bool) -> None:
        residual = 0.01 * matched if reachable else math.inf
        event = ClosureTested(scan, rv, 0, 0.5, reachable, reachable, matched, residual, accepted)
        model.closure_tested.emit(event)

    tested(10, 1, True, 5, True)  # right, accepted
    tested(20, 2, True, 3, False)  # wrong, below the operating point
    tested(20, 3, True, 6, True)  # right, accepted
    tested(30, 2, True, 4, False)  # wrong, below the operating point, at no revisit
    tested(40, 1, False, 8, False)  # right, but TR refused it: at every threshold
    return log


def test_pr_curve_on_a_hand_made_case() -> None:
    log = hand_made()
    assert log.correct() == [True, False, True, False, True]
    curve = log.pr_curve()
    assert curve is not None
    assert curve["threshold"] == "closure_min_matches" and curve["operating_point"] == 5
    assert curve["searches"] == 4 and curve["searches_at_revisits"] == 3
    points = {p["min_matches"]: p for p in curve["points"]}
    assert sorted(points) == [3, 4, 5, 6]  # the matches of reachable candidates
    expected = {  # min matches: (accepted, precision, recall)
        3: (3, 1 / 3, 1 / 3),  # scan 10 right; scans 20 and 30 take candidate 2, wrong
        4: (3, 2 / 3, 2 / 3),  # scan 20 now takes candidate 3; scan 30 still wrong
        5: (2, 1.0, 2 / 3),  # the operating point: scan 30 accepts nothing
        6: (1, 1.0, 1 / 3),  # scan 10's candidate matched only 5
    }
    for m, (accepted, precision, recall) in expected.items():
        assert points[m]["accepted"] == accepted
        assert points[m]["precision"] == pytest.approx(precision)
        assert points[m]["recall"] == pytest.approx(recall)


def test_pr_png_and_csv(tmp_path: Path) -> None:
    log = hand_made()
    png = log.write_png(tmp_path / "pr.png", "hand-made")
    assert png is not None and png.stat().st_size > 1000
    with log.write_csv(tmp_path / "closures.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    assert [r["correct"] for r in rows] == ["1", "0", "1", "0", "1"]
    assert [r["candidate_scan"] for r in rows] == ["1", "2", "3", "2", "1"]
    assert rows[4]["residual"] == "inf" and rows[4]["tr_reachable"] == "0"


def test_without_a_reference_there_is_no_curve(tmp_path: Path) -> None:
    log = hand_made(with_reference=False)
    assert log.correct() == [None] * 5
    assert log.pr_curve() is None
    assert log.write_png(tmp_path / "pr.png", "no reference") is None
    assert not (tmp_path / "pr.png").exists()
    with log.write_csv(tmp_path / "closures.csv").open() as fh:
        assert {r["correct"] for r in csv.DictReader(fh)} == {""}
