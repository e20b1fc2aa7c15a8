"""The egocentric ICP of two views' outlines (``viewatlas_plugins.alignment``): it recovers a
known motion from the grid of starts, and says how much of each view the other explains."""

from __future__ import annotations

import math

import numpy as np
import pytest
from numpy.typing import NDArray

from rooms import ROOM, outline
from viewatlas.core.contracts import Command
from viewatlas_plugins.alignment import Alignment, align, explained, start_grid

MAX_TURN = math.radians(10.0)
MAX_MOVE = 0.5
GRID = start_grid(MAX_TURN, MAX_MOVE, math.radians(10.0), 2)


def points(x: float, y: float, heading: float, **kwargs: object) -> NDArray[np.float64]:
    """The outline of the view from a pose of the synthetic room, as ``align`` takes it."""
    return np.ascontiguousarray(outline(x, y, heading, **kwargs), dtype=np.float64)  # type: ignore[arg-type]


def moved(p: NDArray[np.float64], turn: float, dx: float, dy: float) -> NDArray[np.float64]:
    """The points ``p`` of view ``a`` as seen by a robot standing at ``(dx, dy)`` in ``a``'s
    frame, turned by ``turn``."""
    c, s = math.cos(turn), math.sin(turn)
    rotation = np.array([[c, -s], [s, c]])
    return np.ascontiguousarray((p - [dx, dy]) @ rotation)


def test_start_grid_covers_the_limits() -> None:
    grid = start_grid(MAX_TURN, MAX_MOVE, math.radians(4.0), 3)
    turns = np.unique(grid[:, 0].round(12))
    assert turns[0] == pytest.approx(-MAX_TURN) and turns[-1] == pytest.approx(MAX_TURN)
    assert np.diff(turns).max() <= math.radians(4.0) + 1e-12
    moves = np.unique(np.hypot(grid[:, 1], grid[:, 2]).round(12))
    assert moves.tolist() == pytest.approx([0.0, MAX_MOVE / 3, 2 * MAX_MOVE / 3])
    # each start is a command: the move lies along the turned heading
    ahead = grid[:, 1] * np.sin(grid[:, 0]) - grid[:, 2] * np.cos(grid[:, 0])
    assert np.abs(ahead).max() < 1e-12
    assert start_grid(0.0, MAX_MOVE, math.radians(4.0), 1).tolist() == [[0.0, 0.0, 0.0]]


@pytest.mark.parametrize(
    ("turn_deg", "dx", "dy"),
    [(0.0, 0.3, 0.0), (3.0, 0.25, 0.02), (-8.0, 0.4, -0.1), (6.0, 0.1, 0.2), (-2.0, 0.45, 0.0)],
)
def test_icp_recovers_a_rigid_motion_of_a_room_outline_from_the_grid(
    turn_deg: float, dx: float, dy: float
) -> None:
    """The same points moved rigidly: exact, given the iterations point-to-point ICP needs to
    slide along the walls (10 leave a few tenths of a degree on a dense outline)."""
    a = points(0.5, -0.5, 0.3, keep=181)
    turn = math.radians(turn_deg)
    fit = align(a, moved(a, turn, dx, dy), GRID, 40, 0.15, 0.01)
    assert math.degrees(fit.dtheta) == pytest.approx(turn_deg, abs=1e-6)
    assert (fit.dx, fit.dy) == pytest.approx((dx, dy), abs=1e-6)
    assert fit.overlap == fit.overlap_back == 1.0
    assert fit.inliers == len(a) and fit.rms < 1e-6


def test_icp_of_views_sensed_after_a_motion_is_close_to_it() -> None:
    """Two views cast from poses one command apart: the returns are other points of the walls,
    so the fit is close, not exact (given 30 iterations: point-to-point ICP slides slowly
    along the walls)."""
    rng = np.random.default_rng(5)
    turn_errors, move_errors = [], []
    for _ in range(30):
        x, y, h = float(rng.uniform(-1.5, 1.0)), float(rng.uniform(-1.5, 3.0)), 0.0
        h += float(rng.uniform(-math.pi, math.pi))
        command = Command(float(rng.uniform(-MAX_TURN, MAX_TURN)), float(rng.uniform(0, MAX_MOVE)))
        h1 = h + command.turn
        x1, y1 = x + command.move * math.cos(h1), y + command.move * math.sin(h1)
        a, b = points(x, y, h, keep=181), points(x1, y1, h1, keep=181)
        fit = align(a, b, GRID, 30, 0.15, 0.01)
        turn_errors.append(fit.command.turn - command.turn)
        move_errors.append(fit.command.move - command.move)
    assert math.degrees(float(np.median(np.abs(turn_errors)))) < 0.5
    assert float(np.median(np.abs(move_errors))) < 0.03
    assert math.degrees(float(np.sqrt(np.mean(np.square(turn_errors))))) < 1.5


def test_alignment_reads_the_command_and_the_sideways_part() -> None:
    turn = math.radians(5.0)
    ahead = Alignment(0.3 * math.cos(turn), 0.3 * math.sin(turn), turn, 1.0, 1.0, 10, 0.0)
    assert ahead.command.turn == pytest.approx(turn)
    assert ahead.command.move == pytest.approx(0.3)
    assert ahead.sideways == pytest.approx(0.0, abs=1e-12)
    left = Alignment(0.0, 0.2, 0.0, 0.8, 0.6, 10, 0.0)
    assert left.command.move == pytest.approx(0.0) and left.sideways == pytest.approx(0.2)
    assert left.mutual_overlap == 0.6


def test_overlaps_are_one_for_identical_outlines_and_drop_when_a_wall_appears() -> None:
    a = points(0.0, 0.0, 0.0)
    same = align(a, a.copy(), GRID, 10, 0.1, 0.01)
    assert same.overlap == same.overlap_back == 1.0
    assert (same.dx, same.dy, same.dtheta) == pytest.approx((0.0, 0.0, 0.0), abs=1e-9)
    panel = np.vstack([ROOM, [[2.0, -1.5, 2.0, 1.5]]])  # a wall 2 units ahead, 3 wide
    b = points(0.0, 0.0, 0.0, walls=panel)
    fit = align(a, b, GRID, 10, 0.1, 0.01)
    assert fit.overlap < 0.8  # the new wall's points are not in a ...
    assert fit.overlap_back < 0.8  # ... and it hides walls a saw
    (in_a, seen_a), (in_b, seen_b) = explained(a, b, fit.dtheta, fit.dx, fit.dy, 0.1, 0.01)
    assert in_a.shape == seen_a.shape == (len(a),) and in_b.shape == seen_b.shape == (len(b),)
    assert seen_a.all() and seen_b.all()  # no field of view given: a full circle
    assert in_a.mean() == pytest.approx(fit.overlap_back)
    assert in_b.mean() == pytest.approx(fit.overlap)
    # b's unexplained points are the panel's, at x = 2
    assert np.abs(b[~in_b, 0] - 2.0).max() < 0.01
    # the fit keeps the masks it was measured with
    assert fit.masks is not None
    (kept_a, _), (kept_b, _) = fit.masks
    assert np.array_equal(kept_a, in_a) and np.array_equal(kept_b, in_b)


def test_explained_uses_the_inverse_motion_for_the_other_view() -> None:
    a = points(0.0, 0.0, 0.0, keep=181)
    b = moved(a, math.radians(7.0), 0.3, -0.1)
    fit = align(a, b, GRID, 10, 0.05, 0.01)
    (in_a, _), (in_b, _) = explained(a, b, fit.dtheta, fit.dx, fit.dy, 0.05, 0.01)
    assert in_a.all() and in_b.all()


def test_points_that_leave_the_field_of_view_count_for_neither_overlap() -> None:
    """Turned by 8 degrees, each view sees a strip the other does not: with the views' field
    of view given, those points are not counted against the overlaps."""
    a = points(0.0, 0.0, 0.0, keep=181)
    turn = math.radians(8.0)
    b = points(0.0, 0.0, turn, keep=181)
    blind = align(a, b, GRID, 10, 0.1, 0.01)
    fit = align(a, b, GRID, 10, 0.1, 0.01, math.pi)
    assert math.degrees(fit.dtheta) == pytest.approx(8.0, abs=0.5)
    assert blind.mutual_overlap < 0.97
    assert fit.mutual_overlap > 0.97
    (_, seen_a), (_, seen_b) = explained(a, b, fit.dtheta, fit.dx, fit.dy, 0.1, 0.01, math.pi)
    # about 8 / 180 of each view lies outside the other's field of view
    assert 0.02 < 1.0 - seen_a.mean() < 0.07 and 0.02 < 1.0 - seen_b.mean() < 0.07
