"""The array version of ``kohonen``'s matching and inversion before they were compiled with
numba: about 60 small numpy calls a test on reachability. Kept only as the reference the
compiled kernel must match answer for answer, bit for bit
(``tests/unit/plugins/test_kohonen_kernel.py``).

:class:`ReferenceKohonen` is the plugin's memory with its estimating path (``_solve``) and its
training matches (``_samples``) done by the array code; the rest (options, fit, scatter,
prepared objects, state) is the plugin's own.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from viewatlas.core.contracts import Command
from viewatlas.core.geometry import wrap_angle
from viewatlas_plugins.kohonen import _CLEAN, _COMPLETE, _H, Kohonen, _Objects, _shift, _Solution

FloatArray = NDArray[np.float64]


class ReferenceKohonen(Kohonen):
    """``kohonen`` with the array version of its matching and inversion."""

    def _solve(
        self, a: _Objects, b: _Objects, prior: float, box: tuple[float, float] | None = None
    ) -> _Solution | None:
        n_min = self.options.min_matches
        candidates = min(a.n, b.n)
        if candidates < n_min:
            return None
        a.prepare(self)
        rounds = self.options.robust_rounds
        ia, ib = mutual_nearest(a, b, a.key, a.gate1)
        if ia.size < n_min:
            return None
        solution = invert(a, ia, _shift(a, b, ia, ib), rounds, prior, box)
        if solution is None:
            return None
        matched = ia.size
        if solution[1] > _CLEAN or matched < _COMPLETE * candidates:
            ja, jb = mutual_nearest(a, b, a.key + a.jac @ solution[0], a.gate2)
            if ja.size >= n_min:
                second = invert(a, ja, _shift(a, b, ja, jb), rounds, prior, box)
                if second is not None:
                    solution, matched = second, ja.size
        turn, move, sideways = solution[0].tolist()
        return _Solution(turn, move, sideways, solution[2], int(matched), candidates)

    def _samples(
        self, prepared: Sequence[tuple[_Objects, Command, _Objects]], *, rematch: bool
    ) -> tuple[FloatArray, ...]:
        cols: list[list[FloatArray]] = [[], [], [], [], [], [], []]
        for a, command, b in prepared:
            if a.n == 0 or b.n == 0:
                continue
            a.prepare(self)
            if rematch:
                c = np.array([command.turn, command.move])
                ia, ib = mutual_nearest(a, b, a.key + a.jac[:, :, :2] @ c, a.gate2)
            else:
                ia, ib = mutual_nearest(a, b, a.key, a.gate1)
            if ia.size == 0:
                continue
            shift = _shift(a, b, ia, ib)
            cols[0].append(a.pos[ia, 1])
            cols[1].append(a.pos[ia, 0])
            cols[2].append(np.full(ia.size, command.turn))
            cols[3].append(np.full(ia.size, command.move))
            cols[4].append(shift[:, 0])
            cols[5].append(shift[:, 1])
            cols[6].append(self._sigma_rows(a.symbols, a.n)[ia].astype(np.float64))
        if not cols[0]:
            return tuple(np.empty(0, dtype=np.float64) for _ in cols)
        return tuple(np.concatenate(c) for c in cols)


def invert(
    a: _Objects,
    ia: NDArray[np.intp],
    shift: FloatArray,
    rounds: int,
    prior: float,
    box: tuple[float, float] | None = None,
) -> tuple[FloatArray, float, float] | None:
    """The motion, the largest weighted squared residual and TR's RMS residual, or ``None``."""
    m = ia.size
    q = np.empty((m, 1, 5), dtype=np.float64)
    q[:, 0, 0:2] = shift * shift
    q[:, 0, 2:4] = shift
    q[:, 0, 4] = 1.0
    h = np.matmul(q, a.terms.take(ia, axis=0)).reshape(m, 2 * _H)
    hw = h[:, :_H]
    c = _ONES[:m] if m <= _ONES.size else np.ones(m)
    v = c[:_H]
    z2 = hw[:, 0]
    x = (0.0, 0.0, 0.0)
    for round_ in range(rounds + 1):
        _, g0, g1, g2, n00, n11, n22, n01, n02, n12 = (c @ hw).tolist()
        if math.isinf(prior):
            n22, n02, n12, g2 = 1.0, 0.0, 0.0, 0.0
        else:
            n22 += prior
        c00 = n11 * n22 - n12 * n12
        c01 = n02 * n12 - n01 * n22
        c02 = n01 * n12 - n02 * n11
        det = n00 * c00 + n01 * c01 + n02 * c02
        if not (det > 1e-12 * n00 * n11 * n22 and math.isfinite(det)):
            return None
        c11 = n00 * n22 - n02 * n02
        c12 = n01 * n02 - n00 * n12
        c22 = n00 * n11 - n01 * n01
        x0 = (c00 * g0 + c01 * g1 + c02 * g2) / det
        x1 = (c01 * g0 + c11 * g1 + c12 * g2) / det
        x2 = (c02 * g0 + c12 * g1 + c22 * g2) / det
        if box is not None and not (abs(x0) <= box[0] and 0.0 <= x1 <= box[1]):
            x0, x1 = boxed(n00, n01, n11, g0, g1, box)
        x = (x0, x1, x2)
        v = np.array(
            [
                1.0,
                -2.0 * x0,
                -2.0 * x1,
                -2.0 * x2,
                x0 * x0,
                x1 * x1,
                x2 * x2,
                2.0 * x0 * x1,
                2.0 * x0 * x2,
                2.0 * x1 * x2,
            ]
        )
        z2 = hw @ v
        if round_ < rounds:
            c = 9.0 / (9.0 + np.maximum(z2, 0.0))
    residual = math.sqrt(max(0.0, float(h[:, _H:].sum(axis=0) @ v)) / m)
    return np.array(x), float(z2.max()), residual


def boxed(
    n00: float, n01: float, n11: float, g0: float, g1: float, box: tuple[float, float]
) -> tuple[float, float]:
    """The minimum of ``x'Nx - 2 g'x`` over the box of the command limits."""
    t_max, m_max = box
    best = (0.0, 0.0)
    best_f = math.inf
    for t_edge in (-t_max, t_max):
        m = min(max((g1 - n01 * t_edge) / n11, 0.0), m_max)
        f = (
            n00 * t_edge * t_edge
            + 2.0 * n01 * t_edge * m
            + n11 * m * m
            - 2.0 * (g0 * t_edge + g1 * m)
        )
        if f < best_f:
            best, best_f = (t_edge, m), f
    for m_edge in (0.0, m_max):
        t = min(max((g0 - n01 * m_edge) / n00, -t_max), t_max)
        f = (
            n00 * t * t
            + 2.0 * n01 * t * m_edge
            + n11 * m_edge * m_edge
            - 2.0 * (g0 * t + g1 * m_edge)
        )
        if f < best_f:
            best, best_f = (t, m_edge), f
    return best


_ONES = np.ones(4096)
_ROWS = np.arange(4096)


def mutual_nearest(
    a: _Objects, b: _Objects, expected: FloatArray, gate: FloatArray
) -> tuple[NDArray[np.intp], NDArray[np.intp]]:
    """Pairs (i of ``a``, j of ``b``) of the same symbol that are each other's nearest."""
    db = b.kb - expected[:, 0:1]
    if a.wrap:
        db = wrap_angle(db)
    db *= gate[0][:, None]
    np.square(db, out=db)
    dr = b.kr - expected[:, 1:2]
    dr *= gate[1][:, None]
    np.square(dr, out=dr)
    db += dr
    best_j = db.argmin(axis=1)
    best_i = db.argmin(axis=0)
    n = best_j.size
    rows = _ROWS[:n] if n <= _ROWS.size else np.arange(n)
    ok = best_i.take(best_j) == rows
    ok &= db.ravel().take(rows * db.shape[1] + best_j) <= 1.0
    ia = np.flatnonzero(ok)
    return ia, best_j.take(ia)
