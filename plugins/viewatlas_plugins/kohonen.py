"""The default inverse memory ``kohonen``: the paper's associative memory indexed by distance.

The paper: "The associative memory is represented as a vector with components indexed by
possible distances to objects in a view ... any pair of matching objects in them contributes
with its own impact into the estimate of the command. This impact is computed by a component
of the vector of associative memory that corresponds to a distance to this particular object."

Here the memory is learned from cause-and-effect pairs, never written down from the geometry
(``docs/memory.md``: the geometry is how its result is checked):

* **The forward memory, indexed by distance.** An object (a singular point) of view ``a`` at
  range ``r`` and bearing ``b`` shifts by ``(db, dr)`` in view ``b`` when the robot executes
  ``(turn, move)``. The memory holds one component per distance ``range_bins[k]`` (multiples
  of the largest move): a ``2 x 4`` matrix mapping the command features
  ``[turn, move, move sin b, move cos b]`` to the shift. An object between two distances is
  shared between their components linearly in ``log r``. All components together are one
  optimal linear associative memory ``M = Y X+`` (Kohonen), fitted by ridge least squares on
  the matched objects of the training pairs, with residual trimming and a second round of
  matching around the positions the executed command predicts. Each component also learns,
  per symbol, how far objects scatter around its prediction (``sigma``): step bearings are
  quantised by the beams, vertex ranges are noisier, near objects follow the first-order
  model less well. The scatter weighs each object when estimating.
* **Estimating** the command that turns view ``a`` into view ``b``: match the objects of the
  two codes (same symbol, a shift one command within the limits can cause, mutual nearest
  neighbours), invert the memory by weighted least squares over every matched object with
  Cauchy reweighting of large residuals, then, unless every object already agrees, match
  again around the positions the estimate predicts and solve once more. The solution is
  kept inside the command limits (the constrained least-squares minimum). Near objects swing
  with the move, far ones only with the turn: the distance components sort out which says
  what.
* **The test on reachability (TR)** solves for the motion ``(turn, move, sideways)``: the
  sideways column of each object's Jacobian is the memory's own move component read at the
  bearing relative to a motion to the left (``b - pi/2``), since a sideways step is a step
  ahead in a turned frame. A zero-mean prior of ``sideways_tolerance`` on it keeps
  ill-determined cases at no sideways motion. TR accepts when at least ``min_matches``
  objects match, the turn and move lie inside the command limits (widened by
  ``limit_tolerance``), the sideways part is at most ``sideways_tolerance`` (views from a
  later lap, offset by about a unit, still pass; the heading is held to the turn limit), and
  the RMS residual of the objects (bearing in radians, range relative to the range) is at
  most ``residual_threshold``. Both tolerances are absolute: they do not grow with the
  sensor's noise.

``estimate(a, a)`` is exactly the zero command: the memory has no constant term, so no object
shift gives no command (equal codes are answered at once).
"""

from __future__ import annotations

import ctypes
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Any

import numpy as np
from llvmlite import ir  # type: ignore[import-untyped]
from numba import njit, types
from numba.extending import intrinsic
from numpy.typing import NDArray

from viewatlas.core.contracts import (
    BEARING,
    RANGE,
    ZERO_COMMAND,
    Code,
    Command,
    CommandPair,
    ComponentContext,
    Reachability,
)
from viewatlas.core.errors import UserError
from viewatlas.core.geometry import wrap_angle
from viewatlas.core.hookspecs import hookimpl
from viewatlas.core.registry import Registry
from viewatlas.core.validation import FINITE, Fraction, at_most, integer, rule, validate_options

_WHERE = "inverse_memory 'kohonen'"

STATE_FORMAT = 1
"""The version of the data :meth:`Kohonen.state` returns."""

FEATURES = ("turn", "move", "move*sin(b)", "move*cos(b)")
"""The command features each distance component maps to an object's shift."""

DEFAULT_RANGE_BINS: tuple[float, ...] = tuple(round(0.5 * 1.35**k, 4) for k in range(17))
"""The distances of the memory's components, in multiples of the largest move (0.5 to 61)."""

_F = len(FEATURES)
_TINY = 1e-300
FloatArray = NDArray[np.float64]


# Rules are module constants: an annotation is evaluated in the class's namespace, where a
# lambda would not see this module's names.
_INCREASING = rule(
    "at least two positive, strictly increasing numbers",
    lambda v: (
        isinstance(v, tuple)
        and len(v) >= 2
        and all(type(b) in (int, float) and math.isfinite(b) and b > 0 for b in v)
        and list(v) == sorted(set(v))
    ),
)
_Positive = Annotated[float, rule("a finite number > 0", lambda v: v > 0), FINITE]
_NonNegative = Annotated[float, rule("a finite number >= 0", lambda v: v >= 0), FINITE]


@dataclass(frozen=True, slots=True)
class KohonenOptions:
    """The options of ``kohonen`` (the ``[inverse_memory]`` table of the config).

    Attributes:
        range_bins: the distances of the memory's components, increasing, in multiples of the
            largest move (``max_move``); an object between two of them is shared linearly in
            log range, one nearer or farther than all belongs to the first or the last.
        ridge: the ridge regularisation of the least-squares fit, relative to the mean
            diagonal of the normal matrix.
        min_matches: the fewest matched objects an estimate is made from (at least 2).
        bearing_margin_deg: slack on the bearing shift one command can cause when matching,
            degrees.
        range_margin: slack on the range shift one command can cause, a fraction of the range.
        rematch_sigmas: how many learned scatters (``sigma``) around an object's predicted
            position its match may lie when matching again after the first estimate.
        robust_rounds: rounds of Cauchy reweighting of large residuals per solve.
        residual_threshold: TR accepts only when the RMS of the object residuals (bearing in
            radians, range relative to the range) is at most this. Absolute: it does not grow
            with the sensor's noise.
        limit_tolerance: TR accepts estimates up to this fraction beyond the command limits.
        min_match_fraction: TR accepts only when the matched objects are at least this
            fraction of the objects of the smaller code.
        sideways_tolerance: the largest sideways offset TR accepts, in multiples of the
            largest move; also the scale of the prior that keeps it at 0 when the objects
            do not tell it from a turn.
    """

    range_bins: Annotated[tuple[float, ...], _INCREASING] = DEFAULT_RANGE_BINS
    ridge: _Positive = 1e-6
    min_matches: Annotated[int, integer(2)] = 2
    bearing_margin_deg: _NonNegative = 2.0
    range_margin: _NonNegative = 0.05
    rematch_sigmas: _Positive = 4.0
    robust_rounds: Annotated[int, at_most(100), integer(0)] = 2
    residual_threshold: _Positive = 0.04
    limit_tolerance: _NonNegative = 0.1
    min_match_fraction: Fraction = 0.0
    sideways_tolerance: _Positive = 0.5


class _Objects:
    """The singular points of one code, ready for matching and, as view ``a``, for the memory.

    ``pos`` holds ``[bearing, range]`` (float64) per object. ``key`` is the match key: the
    bearing, and the range with the symbol folded in
    (``range + SYMBOL_SPACING * max_move * symbol id``), so that objects of different symbols
    are never within a match gate of each other; ``kb`` and ``kr`` are its two columns. What
    the memory says of the objects as view ``a`` is computed on first use, by
    :meth:`prepare`, and kept until the memory changes.
    """

    __slots__ = (
        "gate1",
        "gate2",
        "jac",
        "kb",
        "key",
        "kr",
        "n",
        "pos",
        "symbols",
        "terms",
        "version",
        "wrap",
    )

    def __init__(self, code: Code, memory: Kohonen) -> None:
        d = code.descriptors
        n = len(code.symbols)
        if n == 0 or d.ndim != 2 or d.shape[0] != n or d.shape[1] <= max(BEARING, RANGE):
            n = 0
            self.pos: FloatArray = np.empty((0, 2), dtype=np.float64)
            self.key: FloatArray = self.pos
        else:
            self.pos = d[:, (BEARING, RANGE)].astype(np.float64)
            self.key = self.pos.copy()
            self.key[:, 1] += memory.symbol_offsets(code.symbols)
        self.kb: FloatArray = np.ascontiguousarray(self.key[:, 0])
        self.kr: FloatArray = np.ascontiguousarray(self.key[:, 1])
        self.n = n
        self.symbols = code.symbols if n else ""
        self.wrap = bool(code.fov > 1.9 * math.pi)
        self.version = -1
        self.gate1 = self.gate2 = _NO_GATES
        self.jac: FloatArray = np.empty((0, 2, 3), dtype=np.float64)
        self.terms: FloatArray = np.empty((0, 5, 2 * _H), dtype=np.float64)

    def prepare(self, memory: Kohonen) -> None:
        """Compute what the memory says of these objects as view ``a``, unless current.

        ``gate1`` (first match: any command within the limits) and ``gate2`` (second match:
        around the predicted position) are ``(2, n)`` inverse gates of bearing and range;
        ``jac`` is the ``(n, 2, 3)`` Jacobian of each object's shift ``[db, dr]`` in the
        motion ``[turn, move, sideways]``; ``terms`` is the ``(n, 5, 20)`` map from an observed
        shift's features ``[db^2, dr^2, db, dr, 1]`` to the object's terms of the normal
        equations ``[y'Wy, J'Wy (3), J'WJ (6)]``, first with ``W`` the inverse squared
        scatter (for the estimate), then with ``W = diag(1, 1 / r^2)`` (for the residual of
        TR).
        """
        if self.version == memory.version:
            return
        bearings = self.pos[:, 0]
        ranges = self.pos[:, 1]
        n = self.n
        options = memory.options
        reach = np.arcsin(np.minimum(1.0, memory.max_move / np.maximum(ranges, _TINY)))
        gate1 = np.empty((2, n), dtype=np.float64)
        gate1[0] = memory.max_turn + reach + memory.bearing_margin
        gate1[1] = memory.max_move + options.range_margin * ranges
        jac, sigma = memory.keys(bearings, ranges, self.symbols)
        weights = np.empty((n, 2, 2), dtype=np.float64)  # (object, weighting, output)
        weights[:, 0, :] = 1.0 / (sigma * sigma)
        weights[:, 1, 0] = 1.0
        weights[:, 1, 1] = 1.0 / (ranges * ranges)
        wj = weights[:, :, :, None] * jac[:, None, :, :]  # (n, 2, 2, 3)
        jwj = np.einsum("nwoi,noj->nwij", wj, jac)  # (n, 2, 3, 3)
        blocks = np.zeros((n, 5, 2, _H), dtype=np.float64)
        blocks[:, 0:2, :, 0] = weights.transpose(0, 2, 1)
        blocks[:, 2:4, :, 1:4] = wj.transpose(0, 2, 1, 3)
        blocks[:, 4, :, 4:] = jwj[:, :, _PAIR_I, _PAIR_J]
        terms: FloatArray = blocks.reshape(n, 5, 2 * _H)
        gate2 = np.empty((2, n), dtype=np.float64)
        gate2[0] = options.rematch_sigmas * sigma[:, 0] + 0.5 * memory.bearing_margin
        gate2[1] = options.rematch_sigmas * sigma[:, 1] + 0.01 * ranges
        self.gate1 = 1.0 / gate1
        self.gate2 = 1.0 / gate2
        self.jac = jac
        self.terms = terms
        self.version = memory.version


_NO_GATES: FloatArray = np.empty((2, 0), dtype=np.float64)

_SHRINK = 10.0
"""How many objects' worth of the pooled scatter a symbol's own scatter is shrunk toward."""

_PAIR_I = np.array([0, 1, 2, 0, 0, 1])
_PAIR_J = np.array([0, 1, 2, 1, 2, 2])
"""The entries of the symmetric 3 x 3 normal matrix, in the order ``terms`` holds them."""
_H = 10
"""Terms per weighting: ``y'Wy``, ``J'Wy`` (3), ``J'WJ`` (6)."""

_CLEAN = 9.0
"""A first estimate is clean when no matched object lies over 3 scatters from its prediction."""
_COMPLETE = 0.8
"""... and when at least this share of the smaller code's objects is matched."""

SYMBOL_SPACING = 1e6
"""How far apart (in largest moves) the range keys of different symbols are put."""


@dataclass(frozen=True, slots=True)
class _Solution:
    """One inversion: the command, the residual, and the objects it rests on."""

    turn: float
    move: float
    sideways: float
    residual: float
    matched: int
    candidates: int


class Kohonen:
    """The paper's inverse memory: one learned component per distance of the matched objects.

    Args:
        options: the memory's options.
        context: the command limits and the memory's seeded generator (the fit is exact
            least squares and draws no random number).

    Raises:
        ConfigError: an option is out of range; the message names it.
    """

    CACHE_SIZE = 4096
    """How many codes' prepared objects the memory keeps (a reference view's are reused)."""

    def __init__(self, options: KohonenOptions, context: ComponentContext) -> None:
        validate_options(options, _WHERE)
        self.options = options
        self.limits = context.limits
        self.rng = context.rng
        self.max_turn = float(context.limits.max_turn)
        self.max_move = float(context.limits.max_move)
        self.bearing_margin = math.radians(options.bearing_margin_deg)
        self._sideways = options.sideways_tolerance * self.max_move
        self._sideways_prior = 1.0 / self._sideways**2
        self._box = (self.max_turn * (1.0 - 1e-6), self.max_move * (1.0 - 1e-6))
        self._centres = np.asarray(options.range_bins, dtype=np.float64) * self.max_move
        self._log_centres = np.log(self._centres)
        self._positions = np.arange(self._centres.size, dtype=np.float64)
        k = self._centres.size
        self._memory: FloatArray = np.zeros((k, 2, _F), dtype=np.float64)
        self._alphabet = ""
        self._alphabet_index: dict[str, int] = {}
        self._sigma: FloatArray = np.ones((1, k, 2), dtype=np.float64)
        self._trained_pairs = 0
        self._trained_objects = 0
        self.version = 0
        self._cache: dict[int, tuple[Code, _Objects]] = {}
        self._symbol_ids: dict[str, int] = {}

    def symbol_offsets(self, symbols: str) -> FloatArray:
        """The range-key offset of each symbol: its id times ``SYMBOL_SPACING * max_move``."""
        ids = self._symbol_ids
        spacing = SYMBOL_SPACING * self.max_move
        return np.array([ids.setdefault(ch, len(ids)) for ch in symbols], dtype=np.float64) * (
            spacing
        )

    # -- learning ------------------------------------------------------------------------

    @property
    def trained(self) -> bool:
        """Whether the memory has learned from pairs (or loaded what it learned)."""
        return self._trained_pairs > 0

    def train(self, pairs: Sequence[CommandPair]) -> None:
        """Learn from cause-and-effect pairs, replacing what was learned before.

        Each pair's objects are matched with the gates any command within the limits allows;
        the memory is fitted by least squares on all matched objects; objects whose residual
        is far beyond their component's scatter are dropped and the memory fitted again; then
        each pair is matched again around the positions the memory predicts for its executed
        command, and the memory is fitted a last time.

        Args:
            pairs: the training pairs (not changed).

        Raises:
            ValueError: ``pairs`` is empty.
            UserError: no pair has a matched object (views without returns, say).
        """
        if len(pairs) == 0:
            raise ValueError(f"{_WHERE}: train() needs at least one command pair.")
        self._cache.clear()
        self._trained_pairs = 0
        self._set_alphabet("".join(sorted({ch for p in pairs for ch in p.before.symbols})))
        self._memory[:] = 0.0
        self._sigma = np.ones((len(self._alphabet) + 1, self._centres.size, 2))
        prepared = [(_Objects(p.before, self), p.command, _Objects(p.after, self)) for p in pairs]
        samples = self._samples(prepared, rematch=False)
        if samples[0].size == 0:
            raise UserError(
                f"{_WHERE}: no singular point of any training pair could be matched, so there is "
                "nothing to learn from; do the views hold any returns (the sensor's or the log's "
                "max_range)?"
            )
        self._fit(*samples)
        self.version += 1
        samples = self._samples(prepared, rematch=True)
        self._fit(*samples)
        self.version += 1
        self._trained_pairs = len(pairs)
        self._trained_objects = int(samples[0].size)

    def _set_alphabet(self, alphabet: str) -> None:
        self._alphabet = alphabet
        self._alphabet_index = {ch: i for i, ch in enumerate(alphabet)}

    def _samples(
        self, prepared: Sequence[tuple[_Objects, Command, _Objects]], *, rematch: bool
    ) -> tuple[FloatArray, ...]:
        """The matched objects of every pair: range, bearing, turn, move, db, dr, symbol row."""
        cols: list[list[FloatArray]] = [[], [], [], [], [], [], []]
        for a, command, b in prepared:
            if a.n == 0 or b.n == 0:
                continue
            a.prepare(self)
            if rematch:
                c = np.array([command.turn, command.move])
                ia, ib = _mutual_nearest(a, b, a.key + a.jac[:, :, :2] @ c, a.gate2)
            else:
                ia, ib = _mutual_nearest(a, b, a.key, a.gate1)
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

    def _fit(
        self,
        r: FloatArray,
        bearing: FloatArray,
        turn: FloatArray,
        move: FloatArray,
        db: FloatArray,
        dr: FloatArray,
        symbol: FloatArray,
    ) -> None:
        """Fit ``M = Y X+`` (ridge) and each component's scatter, trimming outliers once."""
        k = self._centres.size
        k0, t = self._bins(r)
        phi = np.column_stack([turn, move, move * np.sin(bearing), move * np.cos(bearing)])
        y = np.column_stack([db, dr])
        keep = np.ones(r.size, dtype=bool)
        for round_ in range(2):
            rows = np.flatnonzero(keep)
            x = np.zeros((rows.size, k * _F), dtype=np.float64)
            at = np.arange(rows.size)
            for f in range(_F):
                x[at, k0[rows] * _F + f] = (1.0 - t[rows]) * phi[rows, f]
                x[at, (k0[rows] + 1) * _F + f] = t[rows] * phi[rows, f]
            normal = x.T @ x
            scale = float(np.trace(normal)) / normal.shape[0]
            normal[np.diag_indices_from(normal)] += self.options.ridge * max(scale, _TINY)
            solved = np.linalg.solve(normal, x.T @ y[rows])  # (k * F, 2)
            self._memory = np.ascontiguousarray(solved.reshape(k, _F, 2).transpose(0, 2, 1))
            jac, _ = self.keys(bearing, r)
            predicted = np.einsum("nok,nk->no", jac[:, :, :2], np.column_stack([turn, move]))
            residual = y - predicted
            sym = symbol.astype(np.intp)
            self._sigma = self._scatter(k0, t, residual, keep, sym)
            if round_ == 0:
                table = self._sigma[sym]
                at = np.arange(r.size)
                sigma = (1.0 - t)[:, None] * table[at, k0] + t[:, None] * table[at, k0 + 1]
                keep = np.all(np.abs(residual) < 4.0 * sigma, axis=1)
                if keep.sum() < 2 * k:
                    break

    def _scatter(
        self,
        k0: NDArray[np.intp],
        t: FloatArray,
        residual: FloatArray,
        keep: NDArray[np.bool_],
        symbol: NDArray[np.intp],
    ) -> FloatArray:
        """Each component's RMS residual (bearing, range) per symbol, weighted by membership.

        Returns ``(S + 1, K, 2)``: one row per symbol of the alphabet, shrunk toward the
        pooled scatter where it has few objects, and the pooled scatter last.
        """
        k = self._centres.size
        floor = np.array([1e-4, 1e-4 * self.max_move])
        w = np.zeros((residual.shape[0], k), dtype=np.float64)
        rows = np.arange(residual.shape[0])
        w[rows, k0] = 1.0 - t
        w[rows, k0 + 1] += t
        w[~keep] = 0.0
        e2 = residual * residual
        mass = w.sum(axis=0)
        sums = w.T @ e2  # (K, 2)
        pooled = np.sqrt(sums / np.maximum(mass, _TINY)[:, None])
        empty = mass < 3.0
        if np.any(~empty):
            pooled[empty] = 10.0 * pooled[~empty].max(axis=0)
        else:
            pooled[:] = 1.0
        pooled = np.maximum(pooled, floor)
        s_count = len(self._alphabet)
        sigma = np.empty((s_count + 1, k, 2), dtype=np.float64)
        sigma[s_count] = pooled
        for s in range(s_count):
            ws = w * (symbol == s)[:, None]
            ms = ws.sum(axis=0)[:, None]
            var = (ws.T @ e2 + _SHRINK * pooled**2) / (ms + _SHRINK)
            sigma[s] = np.maximum(np.sqrt(var), floor)
        return sigma

    def _bins(self, r: FloatArray) -> tuple[NDArray[np.intp], FloatArray]:
        """Each range's lower component and its share of the upper one, linear in log r."""
        p = np.interp(np.log(np.maximum(r, _TINY)), self._log_centres, self._positions)
        k0 = np.minimum(p.astype(np.intp), self._centres.size - 2)
        return k0, p - k0

    def keys(
        self, bearings: FloatArray, ranges: FloatArray, symbols: str | None = None
    ) -> tuple[FloatArray, FloatArray]:
        """What the memory says of objects at ``bearings`` and ``ranges`` in view ``a``.

        Args:
            bearings: the objects' bearings (radians).
            ranges: the objects' ranges.
            symbols: the objects' symbols, which select the learned scatter of each; the
                scatter pooled over all symbols when ``None`` or for a symbol not trained on.

        Returns:
            The Jacobian ``(n, 2, 3)`` of each object's shift ``[db, dr]`` with respect to the
            motion ``[turn, move, sideways]``, and the scatter ``(n, 2)`` of the shift around
            it. The sideways column is the memory's move component read at the bearing
            relative to a motion to the left (``b - pi/2``): the memory learned how objects
            shift when the robot moves ahead, and a sideways move is a move ahead in a turned
            frame.
        """
        k0, t = self._bins(ranges)
        w1 = t[:, None, None]
        lower = self._memory[k0]
        m = lower + w1 * (self._memory[k0 + 1] - lower)  # (n, 2, F)
        sin = np.sin(bearings)[:, None]
        cos = np.cos(bearings)[:, None]
        jac = np.empty((ranges.size, 2, 3), dtype=np.float64)
        jac[:, :, 0] = m[:, :, 0]
        jac[:, :, 1] = m[:, :, 1] + m[:, :, 2] * sin + m[:, :, 3] * cos
        # A sideways move is a move ahead in a frame turned by 90 degrees: the object's
        # bearing relative to the motion is b - pi/2.
        jac[:, :, 2] = m[:, :, 1] - m[:, :, 2] * cos + m[:, :, 3] * sin
        flat = self._sigma.reshape(-1, 2)
        at = self._sigma_rows(symbols, ranges.size) * self._centres.size + k0
        low = flat[at]
        sigma = low + t[:, None] * (flat[at + 1] - low)
        return jac, sigma

    def _sigma_rows(self, symbols: str | None, n: int) -> NDArray[np.intp]:
        """The row of :attr:`_sigma` of each symbol (the last row: pooled)."""
        pooled = len(self._alphabet)
        if symbols is None:
            return np.full(n, pooled, dtype=np.intp)
        index = self._alphabet_index
        return np.array([index.get(ch, pooled) for ch in symbols], dtype=np.intp)

    # -- estimating --------------------------------------------------------------------------

    def _objects(self, code: Code) -> _Objects:
        """The prepared objects of ``code``, from the cache when it was seen before.

        The cache holds the code itself beside its objects, so that its ``id`` cannot be
        reused while it is cached; the least recently used code leaves it first.
        """
        key = id(code)
        entry = self._cache.pop(key, None)
        if entry is None or entry[0] is not code:
            entry = (code, _Objects(code, self))
            if len(self._cache) >= self.CACHE_SIZE:
                del self._cache[next(iter(self._cache))]
        self._cache[key] = entry
        return entry[1]

    def _solve(
        self, a: _Objects, b: _Objects, prior: float, box: tuple[float, float] | None = None
    ) -> _Solution | None:
        """Match, invert the memory; unless every matched object then agrees with the
        estimate and few are left unmatched, match again around the positions the estimate
        predicts and invert again.

        ``prior`` is the weight of the prior "no sideways motion": ``inf`` estimates a
        command (turn, move), a finite one the motion (turn, move, sideways). ``box`` keeps
        the command inside the limits (see :func:`_invert`)."""
        n_min = self.options.min_matches
        candidates = min(a.n, b.n)
        if candidates < n_min:
            return None
        a.prepare(self)
        ok, turn, move, sideways, residual, matched = _solve_kernel(
            a.pos,
            a.key,
            a.jac,
            a.terms,
            a.gate1,
            a.gate2,
            b.pos,
            b.kb,
            b.kr,
            a.wrap,
            n_min,
            self.options.robust_rounds,
            prior,
            box is not None,
            *(box or (0.0, 0.0)),
            candidates,
            _GEMV,
            _DOT,
        )
        if not ok:
            return None
        return _Solution(turn, move, sideways, residual, matched, candidates)

    def estimate(self, a: Code, b: Code) -> Command | None:
        """The command estimated to turn view ``a`` into view ``b``.

        Args:
            a: the code of the view before (not changed).
            b: the code of the view after (not changed).

        Returns:
            The estimate (not clipped to the limits: an unreachable ``b`` may give a turn
            beyond them or a negative move), exactly the zero command when the codes are
            equal, or ``None`` when fewer than ``min_matches`` objects match or the memory is
            untrained.
        """
        if a is b or a.equals(b):
            return ZERO_COMMAND
        if not self.trained:
            return None
        solution = self._solve(self._objects(a), self._objects(b), math.inf, self._box)
        if solution is None:
            return None
        return Command(solution.turn, solution.move)

    def reachable(self, a: Code, b: Code) -> Reachability:
        """The test on reachability (TR) of view ``b`` from view ``a`` by one command.

        Solves for the motion ``(turn, move, sideways)`` from the matched objects. Reachable
        when at least ``min_matches`` objects match (and ``min_match_fraction`` of the smaller
        code's), the turn and move lie inside the command limits widened by
        ``limit_tolerance``, the sideways part is at most ``sideways_tolerance`` largest moves,
        and the RMS residual is at most ``residual_threshold``.

        Args:
            a: the code of the reference view (not changed).
            b: the code of the current view (not changed).

        Returns:
            The decision, the turn and move of the motion (not clipped to the limits), the
            residual (bearing in radians and range relative to the range, RMS over the
            matched objects) and the number of matched objects.
        """
        if a is b or a.equals(b):
            return Reachability(True, ZERO_COMMAND, 0.0, len(a))
        if not self.trained:
            return Reachability(False, None)
        solution = self._solve(self._objects(a), self._objects(b), self._sideways_prior)
        if solution is None:
            return Reachability(False, None)
        command = Command(solution.turn, solution.move)
        tol = self.options.limit_tolerance
        ok = (
            abs(solution.turn) < self.max_turn * (1.0 + tol)
            and -tol * self.max_move <= solution.move < self.max_move * (1.0 + tol)
            and abs(solution.sideways) <= self._sideways
            and solution.matched >= self.options.min_match_fraction * solution.candidates
            and solution.residual <= self.options.residual_threshold
        )
        return Reachability(ok, command, solution.residual, solution.matched)

    # -- the model file ----------------------------------------------------------------------

    def state(self) -> dict[str, Any]:
        """What was learned, as JSON-compatible data (lists and floats)."""
        return {
            "format": STATE_FORMAT,
            "features": list(FEATURES),
            "range_bins": [float(v) for v in self.options.range_bins],
            "max_move": self.max_move,
            "max_turn": self.max_turn,
            "memory": self._memory.tolist(),
            "alphabet": self._alphabet,
            "sigma": self._sigma.tolist(),
            "trained_pairs": self._trained_pairs,
            "trained_objects": self._trained_objects,
        }

    def load_state(self, state: Mapping[str, Any]) -> None:
        """Restore what :meth:`state` returned.

        Raises:
            UserError: the state is of another format, or its distances, limits or arrays do
                not fit this memory's options; the message says which.
        """
        where = f"{_WHERE}: the saved memory"
        if not isinstance(state, Mapping) or state.get("format") != STATE_FORMAT:
            found = state.get("format") if isinstance(state, Mapping) else type(state).__name__
            raise UserError(f"{where} has format {found!r}; this version reads {STATE_FORMAT}.")
        try:
            bins = [float(v) for v in state["range_bins"]]
            memory = np.asarray(state["memory"], dtype=np.float64)
            sigma = np.asarray(state["sigma"], dtype=np.float64)
            max_move = float(state["max_move"])
            max_turn = float(state["max_turn"])
            pairs = int(state["trained_pairs"])
            objects = int(state.get("trained_objects", 0))
            features = list(state["features"])
            alphabet = str(state["alphabet"])
        except (KeyError, TypeError, ValueError) as exc:
            raise UserError(f"{where} is incomplete or malformed ({exc}).") from None
        k = self._centres.size
        if features != list(FEATURES):
            raise UserError(f"{where} maps features {features}, not {list(FEATURES)}.")
        if len(bins) != k or not np.allclose(bins, self.options.range_bins, rtol=1e-9, atol=0.0):
            raise UserError(
                f"{where} has range_bins {bins}, which differ from the configured ones."
            )
        if not (
            math.isclose(max_move, self.max_move, rel_tol=1e-9)
            and math.isclose(max_turn, self.max_turn, rel_tol=1e-9)
        ):
            raise UserError(
                f"{where} was learned for command limits max_turn {max_turn:g} rad, max_move "
                f"{max_move:g}, not {self.max_turn:g} rad, {self.max_move:g}."
            )
        s_rows = len(alphabet) + 1
        if memory.shape != (k, 2, _F) or sigma.shape != (s_rows, k, 2):
            raise UserError(
                f"{where} has arrays of shapes {memory.shape} and {sigma.shape}, expected "
                f"{(k, 2, _F)} and {(s_rows, k, 2)}."
            )
        if not (np.all(np.isfinite(memory)) and np.all(np.isfinite(sigma)) and sigma.min() > 0):
            raise UserError(f"{where} holds non-finite values or a scatter <= 0.")
        self._memory = memory.copy()
        self._sigma = sigma.copy()
        self._set_alphabet(alphabet)
        self._trained_pairs = pairs
        self._trained_objects = objects
        self.version += 1
        self._cache.clear()


def _shift(a: _Objects, b: _Objects, ia: NDArray[np.intp], ib: NDArray[np.intp]) -> FloatArray:
    """The observed shift ``[db, dr]`` of each matched object, from ``a`` to ``b``."""
    shift: FloatArray = b.pos.take(ib, axis=0) - a.pos.take(ia, axis=0)
    if a.wrap:
        shift[:, 0] = wrap_angle(shift[:, 0])
    return shift


def _mutual_nearest(
    a: _Objects, b: _Objects, expected: FloatArray, gate: FloatArray
) -> tuple[NDArray[np.intp], NDArray[np.intp]]:
    """Pairs (i of ``a``, j of ``b``) of the same symbol that are each other's nearest.

    Object ``i`` of ``a`` is expected at the key ``expected[i]`` in ``b`` (bearing, and range
    with the symbol folded in), within ``1 / gate[:, i]`` of each; the distance is normalised
    by the gates, and a pair farther than the gates is no match.
    """
    e_b = np.ascontiguousarray(expected[:, 0])
    e_r = np.ascontiguousarray(expected[:, 1])
    return _nearest_pairs(b.kb, b.kr, e_b, e_r, gate[0], gate[1], a.wrap)


# -- the compiled kernel -----------------------------------------------------------------
#
# TR is answered many times a learning step, on a few objects each time: as numpy code it was
# about 60 small calls, each costing more than its arithmetic. The kernel below does the
# matching and the inversion in one compiled call. Every step mirrors, operation for
# operation, the array version it replaced (kept in tests/kohonen_reference.py), so that every
# answer is bit-identical. numpy's matmul hands its small products to OpenBLAS, whose FMA
# kernels set the last bits; the kernel calls the very same OpenBLAS functions (cblas_dgemv,
# cblas_ddot, from the library numpy loaded) with the arguments numpy passes. Without that
# library (a numpy built against another BLAS) it sums in plain loops: the same answers up to
# rounding.

_ROW_MAJOR, _COL_MAJOR, _TRANS = 101, 102, 112
"""The CBLAS enums of numpy's calls: ``vector @ matrix`` passes a row-major matrix,
``matrix @ vector`` a column-major one, both transposed."""


def _openblas() -> tuple[int, int]:
    """The addresses of ``cblas_dgemv`` and ``cblas_ddot`` in the OpenBLAS numpy loaded (the
    64-bit-integer build pip wheels ship), or ``(0, 0)`` when there is none."""
    root = Path(np.__file__).parent
    for lib in sorted([*root.parent.glob("numpy.libs/*openblas64*"), *root.glob(".dylibs/*")]):
        try:
            dll = ctypes.CDLL(str(lib))
            gemv = ctypes.cast(dll.scipy_cblas_dgemv64_, ctypes.c_void_p).value
            dot = ctypes.cast(dll.scipy_cblas_ddot64_, ctypes.c_void_p).value
        except (OSError, AttributeError):
            continue
        if gemv and dot:
            return int(gemv), int(dot)
    return 0, 0


_GEMV, _DOT = _openblas()
BLAS_BOUND = bool(_GEMV and _DOT)
"""Whether the kernel calls numpy's own OpenBLAS (answers bit-identical to numpy's)."""


@intrinsic
def _cblas_dgemv(typingctx, fn, order, m, n, a, lda, x, y):  # type: ignore[no-untyped-def]  # pragma: no cover
    """``cblas_dgemv(order, Trans, m, n, 1.0, a, lda, x, 1, 0.0, y, 1)`` at address ``fn``."""
    sig = types.void(*([types.intp] * 8))

    def codegen(context, builder, signature, args):  # type: ignore[no-untyped-def]
        i32, i64, f64 = ir.IntType(32), ir.IntType(64), ir.DoubleType()
        ptr = f64.as_pointer()
        fnty = ir.FunctionType(
            ir.VoidType(), [i32, i32, i64, i64, f64, ptr, i64, ptr, i64, f64, ptr, i64]
        )
        call, order_, m_, n_, a_, lda_, x_, y_ = args
        one = ir.Constant(i64, 1)
        builder.call(
            builder.inttoptr(call, fnty.as_pointer()),
            [
                builder.trunc(order_, i32),
                ir.Constant(i32, _TRANS),
                m_,
                n_,
                ir.Constant(f64, 1.0),
                builder.inttoptr(a_, ptr),
                lda_,
                builder.inttoptr(x_, ptr),
                one,
                ir.Constant(f64, 0.0),
                builder.inttoptr(y_, ptr),
                one,
            ],
        )

    return sig, codegen


@intrinsic
def _cblas_ddot(typingctx, fn, n, x, y):  # type: ignore[no-untyped-def]  # pragma: no cover
    """``cblas_ddot(n, x, 1, y, 1)`` at address ``fn``."""
    sig = types.float64(*([types.intp] * 4))

    def codegen(context, builder, signature, args):  # type: ignore[no-untyped-def]
        i64, f64 = ir.IntType(64), ir.DoubleType()
        ptr = f64.as_pointer()
        fnty = ir.FunctionType(f64, [i64, ptr, i64, ptr, i64])
        call, n_, x_, y_ = args
        one = ir.Constant(i64, 1)
        return builder.call(
            builder.inttoptr(call, fnty.as_pointer()),
            [n_, builder.inttoptr(x_, ptr), one, builder.inttoptr(y_, ptr), one],
        )

    return sig, codegen


@njit(cache=True, error_model="numpy")
def _gemv(
    fn: int, order: int, m: int, n: int, a: FloatArray, at: int, lda: int, x: FloatArray
) -> FloatArray:  # pragma: no cover
    """``y = A' x`` as numpy's matmul computes it: ``A`` is ``m x n`` (row-major) or ``n`` rows
    of ``m`` (column-major) in the flat ``a`` from ``at`` with leading dimension ``lda``."""
    y = np.empty(n, dtype=np.float64)
    if fn != 0:
        address = a.ctypes.data + 8 * at
        _cblas_dgemv(fn, order, m, n, address, lda, x.ctypes.data, y.ctypes.data)  # type: ignore[call-arg]
        return y
    for j in range(n):
        s = 0.0
        for i in range(m):
            s += (a[at + i * lda + j] if order == _ROW_MAJOR else a[at + j * lda + i]) * x[i]
        y[j] = s
    return y


@njit(cache=True, error_model="numpy")
def _argmin_first(d: FloatArray, start: int, step: int, count: int) -> int:  # pragma: no cover
    """numpy's ``argmin`` of ``d[start::step][:count]``: the first minimum, or the first NaN."""
    best = d[start]
    at = 0
    if math.isnan(best):
        return 0
    for k in range(1, count):
        v = d[start + k * step]
        if v < best:
            best, at = v, k
        elif math.isnan(v):
            return k
    return at


@njit(cache=True, error_model="numpy")
def _nearest_pairs(
    kb: FloatArray,
    kr: FloatArray,
    e_b: FloatArray,
    e_r: FloatArray,
    g_b: FloatArray,
    g_r: FloatArray,
    wrap: bool,
) -> tuple[NDArray[np.intp], NDArray[np.intp]]:  # pragma: no cover
    """The mutual nearest pairs of :func:`_mutual_nearest`: ``kb``, ``kr`` the keys of ``b``;
    ``e_b``, ``e_r`` where each object of ``a`` is expected; ``g_b``, ``g_r`` its gates."""
    na, nb = e_b.size, kb.size
    d = np.empty(na * nb, dtype=np.float64)
    for i in range(na):
        for j in range(nb):
            db = kb[j] - e_b[i]
            if wrap:
                db = (db + math.pi) % (2.0 * math.pi) - math.pi
            db *= g_b[i]
            dr = (kr[j] - e_r[i]) * g_r[i]
            d[i * nb + j] = db * db + dr * dr
    ia = np.empty(na, dtype=np.intp)
    ib = np.empty(na, dtype=np.intp)
    count = 0
    for i in range(na):
        j = _argmin_first(d, i * nb, 1, nb)
        if _argmin_first(d, j, nb, na) == i and d[i * nb + j] <= 1.0:
            ia[count] = i
            ib[count] = j
            count += 1
    return ia[:count], ib[:count]


@njit(cache=True, error_model="numpy")
def _boxed(
    n00: float, n01: float, n11: float, g0: float, g1: float, t_max: float, m_max: float
) -> tuple[float, float]:  # pragma: no cover
    """The minimum of ``x'Nx - 2 g'x`` over the box ``|x0| <= t_max``, ``0 <= x1 <= m_max``,
    when the unconstrained one lies outside: on one of its four edges (N is positive
    definite, so the minimum over each edge is the clipped 1-D minimum)."""
    best_t, best_m = 0.0, 0.0
    best_f = math.inf
    for t_edge in (-t_max, t_max):
        m = _clip((g1 - n01 * t_edge) / n11, 0.0, m_max)
        f = (
            n00 * t_edge * t_edge
            + 2.0 * n01 * t_edge * m
            + n11 * m * m
            - 2.0 * (g0 * t_edge + g1 * m)
        )
        if f < best_f:
            best_t, best_m, best_f = t_edge, m, f
    for m_edge in (0.0, m_max):
        t = _clip((g0 - n01 * m_edge) / n00, -t_max, t_max)
        f = (
            n00 * t * t
            + 2.0 * n01 * t * m_edge
            + n11 * m_edge * m_edge
            - 2.0 * (g0 * t + g1 * m_edge)
        )
        if f < best_f:
            best_t, best_m, best_f = t, m_edge, f
    return best_t, best_m


@njit(cache=True, error_model="numpy")
def _clip(v: float, lo: float, hi: float) -> float:  # pragma: no cover
    """``min(max(v, lo), hi)`` as Python's ``min`` and ``max`` take it (NaN stays NaN)."""
    if lo > v:
        v = lo
    return hi if hi < v else v


@njit(cache=True, error_model="numpy")
def _invert(
    a_pos: FloatArray,
    terms: FloatArray,
    b_pos: FloatArray,
    ia: NDArray[np.intp],
    ib: NDArray[np.intp],
    wrap: bool,
    rounds: int,
    prior: float,
    boxed: bool,
    t_max: float,
    m_max: float,
    gemv: int,
    dot: int,
) -> tuple[bool, float, float, float, float, float]:  # pragma: no cover
    """Weighted least squares of the motion ``[turn, move, sideways]`` from matched objects,
    with a zero-mean prior of weight ``prior`` on ``sideways`` and Cauchy reweighting.

    Each object contributes ``y'Wy``, ``J'Wy`` and ``J'WJ`` (its row of ``h``, from its
    shift's features and :attr:`_Objects.terms`); the normal equations of a round are one
    weighted sum of the rows, and the objects' weighted squared residuals
    ``y'Wy - 2 x'J'Wy + x'J'WJx`` one product with them.

    Args:
        a_pos: ``[bearing, range]`` of the objects of view ``a``.
        terms: :attr:`_Objects.terms` of view ``a``, prepared.
        b_pos: ``[bearing, range]`` of the objects of view ``b``.
        ia: the matched objects of ``a``.
        ib: their matches in ``b``.
        wrap: whether bearing shifts wrap around (a full circle of beams).
        rounds: reweighting rounds after the first solve.
        prior: the weight (inverse variance) of the prior ``sideways = 0``; ``inf`` solves
            for the command alone (no sideways motion).
        boxed: solve for the command inside ``|turn| <= t_max``, ``0 <= move <= m_max``
            (with ``prior = inf`` only); otherwise unconstrained.
        t_max: the largest turn of the box.
        m_max: the largest move of the box.
        gemv: the address of the OpenBLAS ``cblas_dgemv`` numpy calls (0: plain loops).
        dot: the address of its ``cblas_ddot`` (0: a plain loop).

    Returns:
        Whether the matched objects determine the motion, the motion, the largest weighted
        squared residual of an object (in scatters squared) and the RMS residual of TR
        (bearing in radians, range relative to the range).
    """
    m = ia.size
    flat = terms.reshape(-1)
    h = np.empty((m, 2 * _H), dtype=np.float64)
    q = np.empty(5, dtype=np.float64)
    for k in range(m):
        s0 = b_pos[ib[k], 0] - a_pos[ia[k], 0]
        s1 = b_pos[ib[k], 1] - a_pos[ia[k], 1]
        if wrap:
            s0 = (s0 + math.pi) % (2.0 * math.pi) - math.pi
        q[0], q[1], q[2], q[3], q[4] = s0 * s0, s1 * s1, s0, s1, 1.0
        h[k] = _gemv(gemv, _ROW_MAJOR, 5, 2 * _H, flat, ia[k] * 10 * _H, 2 * _H, q)
    hf = h.reshape(-1)
    c = np.ones(m, dtype=np.float64)
    v = np.empty(_H, dtype=np.float64)
    z2 = np.empty(m, dtype=np.float64)
    for k in range(m):
        z2[k] = h[k, 0]
    x0 = x1 = x2 = 0.0
    for round_ in range(rounds + 1):
        sums = _gemv(gemv, _ROW_MAJOR, m, _H, hf, 0, 2 * _H, c)
        g0, g1, g2 = sums[1], sums[2], sums[3]
        n00, n11, n22, n01, n02, n12 = sums[4], sums[5], sums[6], sums[7], sums[8], sums[9]
        if math.isinf(prior):  # no sideways motion: the 2 x 2 system of turn and move
            n22, n02, n12, g2 = 1.0, 0.0, 0.0, 0.0
        else:
            n22 += prior
        # The symmetric 3 x 3 system by its cofactors.
        c00 = n11 * n22 - n12 * n12
        c01 = n02 * n12 - n01 * n22
        c02 = n01 * n12 - n02 * n11
        det = n00 * c00 + n01 * c01 + n02 * c02
        if not (det > 1e-12 * n00 * n11 * n22 and math.isfinite(det)):
            return False, 0.0, 0.0, 0.0, 0.0, 0.0
        c11 = n00 * n22 - n02 * n02
        c12 = n01 * n02 - n00 * n12
        c22 = n00 * n11 - n01 * n01
        x0 = (c00 * g0 + c01 * g1 + c02 * g2) / det
        x1 = (c01 * g0 + c11 * g1 + c12 * g2) / det
        x2 = (c02 * g0 + c12 * g1 + c22 * g2) / det
        if boxed and not (abs(x0) <= t_max and 0.0 <= x1 <= m_max):
            x0, x1 = _boxed(n00, n01, n11, g0, g1, t_max, m_max)
        v[0], v[1], v[2], v[3] = 1.0, -2.0 * x0, -2.0 * x1, -2.0 * x2
        v[4], v[5], v[6] = x0 * x0, x1 * x1, x2 * x2
        v[7], v[8], v[9] = 2.0 * x0 * x1, 2.0 * x0 * x2, 2.0 * x1 * x2
        z2 = _gemv(gemv, _COL_MAJOR, _H, m, hf, 0, 2 * _H, v)
        if round_ < rounds:
            for k in range(m):
                z = z2[k]
                c[k] = 9.0 / (9.0 + (z if z >= 0.0 or math.isnan(z) else 0.0))
    tr = h[0, _H:].copy()  # numpy's sum over axis 0: row after row
    for k in range(1, m):
        for i in range(_H):
            tr[i] += h[k, _H + i]
    if dot != 0:
        total: float = _cblas_ddot(dot, _H, tr.ctypes.data, v.ctypes.data)  # type: ignore[call-arg]
    else:
        total = 0.0
        for i in range(_H):
            total += tr[i] * v[i]
    residual = math.sqrt((total if total > 0.0 else 0.0) / m)
    z_max = z2[0]
    for k in range(1, m):
        if z2[k] > z_max or math.isnan(z2[k]):
            z_max = z2[k]
            if math.isnan(z_max):
                break
    return True, x0, x1, x2, z_max, residual


@njit(cache=True, error_model="numpy")
def _solve_kernel(
    a_pos: FloatArray,
    a_key: FloatArray,
    jac: FloatArray,
    terms: FloatArray,
    gate1: FloatArray,
    gate2: FloatArray,
    b_pos: FloatArray,
    b_kb: FloatArray,
    b_kr: FloatArray,
    wrap: bool,
    n_min: int,
    rounds: int,
    prior: float,
    boxed: bool,
    t_max: float,
    m_max: float,
    candidates: int,
    gemv: int,
    dot: int,
) -> tuple[bool, float, float, float, float, int]:  # pragma: no cover
    """:meth:`Kohonen._solve` on prepared objects: whether there is a solution, its motion,
    its residual and how many objects it rests on."""
    none = (False, 0.0, 0.0, 0.0, 0.0, 0)
    e_b = np.ascontiguousarray(a_key[:, 0])
    e_r = np.ascontiguousarray(a_key[:, 1])
    ia, ib = _nearest_pairs(b_kb, b_kr, e_b, e_r, gate1[0], gate1[1], wrap)
    if ia.size < n_min:
        return none
    ok, x0, x1, x2, z_max, residual = _invert(
        a_pos, terms, b_pos, ia, ib, wrap, rounds, prior, boxed, t_max, m_max, gemv, dot
    )
    if not ok:
        return none
    matched = ia.size
    if z_max > _CLEAN or matched < _COMPLETE * candidates:
        x = np.array([x0, x1, x2])
        flat = jac.reshape(-1)
        for i in range(e_b.size):
            shift = _gemv(gemv, _COL_MAJOR, 3, 2, flat, 6 * i, 3, x)
            e_b[i] = a_key[i, 0] + shift[0]
            e_r[i] = a_key[i, 1] + shift[1]
        ja, jb = _nearest_pairs(b_kb, b_kr, e_b, e_r, gate2[0], gate2[1], wrap)
        if ja.size >= n_min:
            second = _invert(
                a_pos, terms, b_pos, ja, jb, wrap, rounds, prior, boxed, t_max, m_max, gemv, dot
            )
            if second[0]:
                ok, x0, x1, x2, z_max, residual = second
                matched = ja.size
    return True, x0, x1, x2, residual, matched


@hookimpl
def viewatlas_register_inverse_memory(registry: Registry) -> None:
    """Register the default inverse memory ``kohonen``."""
    registry.add(
        "kohonen",
        Kohonen,
        options=KohonenOptions,
        summary="Kohonen associative memory indexed by object distance, with a residual TR",
        capabilities=("deterministic",),
    )


__all__ = [
    "DEFAULT_RANGE_BINS",
    "FEATURES",
    "STATE_FORMAT",
    "Kohonen",
    "KohonenOptions",
]
