"""The default heavy-change test ``levenshtein``: THC by analysing the editorial prescription.

The paper (section 2.3) compares two codes, strings of singular points, by the Levenshtein
distance: "If ... EP is empty then the strings are equivalent and there is no HC between
corresponding views; otherwise a decision on occurrence of HC is taken by a deeper analysis of
EP". This plugin is that deeper analysis (``docs/heavy_change.md``):

1. **The EP.** :func:`rapidfuzz.distance.Levenshtein.opcodes` aligns the two symbol strings.
2. **Descriptor veto.** An aligned pair of equal letters is a match only when its descriptors
   are compatible (:meth:`Levenshtein.compatible`): bearings within what one command can
   shift, ``max_turn + bearing_tol + atan(max_move / r)``; ranges within
   ``max_move + range_tol_rel * r``; vertex angles within ``vertex_tol``. Otherwise the pair is
   a deletion plus an insertion: descriptors veto substitutions between symbols that only share
   a letter.
3. **Re-pairing.** The leftover deletions and insertions are paired greedily by descriptor
   distance, nearest first, among compatible pairs: the same letter, or a step and a vertex
   pointing toward the robot at the same bearing and range (the same object corner, its far
   side changed). A re-paired symbol costs nothing.
4. **Weights.** Each symbol left unmatched costs ``w = base * min(1, (near_range / r) **
   range_power)``: near objects appearing or vanishing cost most, far ones little; ``base`` is 1
   for a step and ``angle_weight`` for a vertex (vertices flicker more). A symbol in the
   motion-aware edge zone of its own view, ``|bearing| > fov / 2 - (max_turn + edge_margin +
   atan(max_move / r))``, costs nothing: it may have entered or left the field of view.
5. **Decision.** Heavy change when the sum of the costs (the score) exceeds ``threshold``.

The decision is symmetric: the analysis always runs with the pair in one canonical order and the
prescription is mirrored back, and every cost is a function of one symbol.

:meth:`Levenshtein.compare_many` (the loop-closure search) gives the decisions of
:meth:`Levenshtein.compare` on every pair, batched: a lower bound of the score, computed for all
stored codes at once from per-code bit masks, proves most pairs heavy without analysing them
(:class:`BoundIndex`; the proof is in ``docs/heavy_change.md``).

Example:
    >>> import numpy as np
    >>> from viewatlas.core.contracts import Code, CommandLimits, ComponentContext
    >>> context = ComponentContext(CommandLimits(0.07, 3.0), np.random.default_rng(0))
    >>> thc = Levenshtein(LevenshteinOptions(), context)
    >>> def code(symbols, rows):
    ...     return Code(symbols, np.array(rows, dtype=np.float32), np.pi, 141.0)
    >>> a = code("DU", [[-0.20, 8.0], [0.20, 8.0]])  # a near block ahead
    >>> thc.compare(a, a)
    HeavyChange(heavy=False, score=0.0, prescription=())
    >>> thc.compare(a, code("DU", [[-0.18, 7.5], [0.22, 7.5]])).heavy  # one move closer
    False
    >>> thc.compare(a, code("", [])).heavy  # the block vanished
    True
"""

from __future__ import annotations

import math
from collections import OrderedDict
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Annotated

import numpy as np
from numpy.typing import NDArray
from rapidfuzz.distance import Levenshtein as _Levenshtein

from viewatlas.core.contracts import (
    ANGLE_OUTWARD,
    ANGLE_TOWARD,
    BEARING,
    RANGE,
    STEP_DOWN,
    STEP_UP,
    Code,
    CodeSelection,
    ComponentContext,
    HeavyChange,
)
from viewatlas.core.errors import ConfigError
from viewatlas.core.hookspecs import hookimpl
from viewatlas.core.registry import Registry
from viewatlas.core.validation import (
    FINITE,
    FlagOption,
    Fraction,
    NonNegative,
    PositiveOption,
    Share,
    rule,
    validate_options,
)

_WHERE = "heavy_change 'levenshtein'"
_TWO_PI = 2.0 * math.pi
_FULL_CIRCLE = _TWO_PI - 1e-6
_CROSS_LETTER_PENALTY = 0.5
"""Added to the re-pairing distance of a step-vertex pair: a same-letter partner goes first."""
_CROSS_LETTERS = frozenset(
    {
        (ANGLE_TOWARD, STEP_UP),
        (ANGLE_TOWARD, STEP_DOWN),
        (STEP_UP, ANGLE_TOWARD),
        (STEP_DOWN, ANGLE_TOWARD),
    }
)
"""The letter pairs that may be a compatible replacement: a vertex toward the robot and a step
whose near point is that vertex (one face of the corner turned out of sight)."""
_ANGLES = frozenset({ANGLE_TOWARD, ANGLE_OUTWARD})
_MIRROR = {"delete": "insert", "insert": "delete", "replace": "replace"}
_PREPARED_CACHE = 256
"""Codes whose per-symbol arrays are kept (the learner compares each view a few times)."""
_BATCH_MIN = 48
"""Below this many codes :meth:`Levenshtein.compare_many` just loops over :meth:`compare`."""
_BOUND_SLACK = 1e-9
"""A pair is skipped only when its bound exceeds the threshold by more than this (rounding)."""

Edit = tuple[str, int, int]
"""One edit operation ``(op, i, j)`` of a prescription."""


# The rules of the options below (module constants: an annotation is evaluated in the class's
# namespace, where a lambda would not see this module's names).
_NOT_ZERO = rule("> 0 (0 would weigh far objects like near ones)", lambda v: v > 0)
_VERTEX_COLUMN = rule(
    "an integer >= -1 (-1: no vertex angles)", lambda v: type(v) is int and v >= -1
)
_FACE_COLUMNS = rule(
    "two column numbers >= 0 or empty",
    lambda v: (
        isinstance(v, tuple | list)
        and len(v) in (0, 2)
        and all(type(c) is int and c >= 0 for c in v)
    ),
)


@dataclass(frozen=True, slots=True)
class LevenshteinOptions:
    """The options of ``levenshtein`` (the ``[heavy_change]`` table of the config).

    Distances are in world units, angles in degrees. The defaults are tuned on the paper world
    (size 100, 181 beams over 180 degrees, the ``singular-points`` encoder), with and without
    1 % range noise; ``docs/heavy_change.md`` gives the figures.

    Attributes:
        threshold: heavy change when the score (the summed cost of the unmatched symbols)
            exceeds this; a near step appearing costs 1.
        motion_commands: how many commands of motion the tolerances and the edge zone allow
            for: 1 for views one command apart (the previous view, CRV); more to compare with a
            view several commands back (a neighbourhood's anchor).
        near_range: symbols nearer than this cost the full weight, farther ones
            ``(near_range / r) ** range_power`` of it; ``0`` means 8 largest moves.
        range_power: how fast the cost falls with range beyond ``near_range``.
        angle_weight: the cost of a vertex relative to a step (vertices flicker more).
        angle_weak_deg: a vertex whose faces turn by at most this (degrees; ``pi`` minus the
            vertex angle) costs ``angle_floor`` of ``angle_weight``: range noise makes and
            unmakes such weak vertices from one view to the next.
        angle_sharp_deg: a vertex whose faces turn by at least this costs the full
            ``angle_weight``; the cost grows linearly in between.
        face_weak_deg: a vertex whose shorter face subtends at most this (degrees; its
            length over the vertex's range) costs ``angle_floor`` of ``angle_weight``: range
            noise makes zigzags of vertices with tiny faces on straight walls.
        face_full_deg: a vertex whose shorter face subtends at least this costs the full
            ``angle_weight`` (as far as its turn allows); linear in between.
        angle_floor: the fraction of ``angle_weight`` the weakest vertex costs, in ``[0, 1]``.
        edge_margin_deg: added to the motion of one command to make the edge zone: a symbol
            with ``|bearing| > fov / 2 - (max_turn + edge_margin + atan(max_move / r))`` may
            have just entered or be about to leave the field of view, and costs nothing.
        bearing_tol_deg: added to the motion of one command (``max_turn + atan(max_move /
            r)``) to make the bearing tolerance of a match.
        range_tol_rel: two ranges match when they differ by at most
            ``max_move + range_tol_rel * max(r1, r2)``.
        vertex_tol_deg: two vertices match only when their vertex angles differ by at most
            this.
        vertex_angle_column: the descriptor column holding the vertex angle (radians), as the
            ``singular-points`` encoder writes it; ``-1`` when the encoder has none.
        face_columns: the descriptor columns holding the lengths of a vertex's two faces
            (world units), as ``singular-points`` writes them; empty when there are none.
        compatible_replace: whether a step and a vertex toward the robot at the same bearing
            and range match (at no cost).
        repair: whether leftover deletions and insertions are re-paired by descriptors.
    """

    threshold: NonNegative = 1.5
    motion_commands: PositiveOption = 1.0
    near_range: NonNegative = 0.0
    range_power: Annotated[float, _NOT_ZERO, FINITE] = 1.0
    angle_weight: NonNegative = 0.5
    angle_weak_deg: NonNegative = 25.0
    angle_sharp_deg: NonNegative = 60.0
    face_weak_deg: NonNegative = 2.0
    face_full_deg: NonNegative = 8.0
    angle_floor: Fraction = 0.2
    edge_margin_deg: NonNegative = 2.0
    bearing_tol_deg: NonNegative = 2.0
    range_tol_rel: Share = 0.05
    vertex_tol_deg: NonNegative = 30.0
    vertex_angle_column: Annotated[int, _VERTEX_COLUMN] = 4
    face_columns: Annotated[tuple[int, ...], _FACE_COLUMNS] = (5, 6)
    compatible_replace: FlagOption = True
    repair: FlagOption = True


def _validate(options: LevenshteinOptions) -> None:
    """Raise :class:`ConfigError` with one sentence for the first option out of range: the
    rules its fields declare, then the relations between options."""
    validate_options(options, _WHERE)
    if not options.face_weak_deg < options.face_full_deg:
        raise ConfigError(
            f"{_WHERE}: option 'face_weak_deg' ({options.face_weak_deg!r}) must be below "
            f"'face_full_deg' ({options.face_full_deg!r})."
        )
    if not options.angle_weak_deg < options.angle_sharp_deg:
        raise ConfigError(
            f"{_WHERE}: option 'angle_weak_deg' ({options.angle_weak_deg!r}) must be below "
            f"'angle_sharp_deg' ({options.angle_sharp_deg!r})."
        )


class _Prepared:
    """The per-symbol quantities of one code that the analysis reads, as Python lists."""

    __slots__ = ("alpha", "b", "r", "s", "symbols", "w", "wrap")

    def __init__(
        self,
        symbols: str,
        b: list[float],
        r: list[float],
        s: list[float],
        w: list[float],
        alpha: list[float] | None,
        wrap: bool,
    ) -> None:
        self.symbols = symbols
        self.b = b
        self.r = r
        self.s = s
        self.w = w
        self.alpha = alpha
        self.wrap = wrap


class Levenshtein:
    """The ``levenshtein`` heavy-change test (THC).

    Args:
        options: the test's options.
        context: the command limits (the motion of one command sets the tolerances and the
            edge zone) and the test's generator (unused: the test is deterministic).

    Raises:
        ConfigError: an option is out of range; the message names it.
    """

    Options = LevenshteinOptions
    """The options dataclass (for selecting the class as ``module:attr``)."""
    capabilities = ("symmetric",)
    """What the test declares: its decision and score do not depend on the order of the pair."""

    def __init__(self, options: LevenshteinOptions, context: ComponentContext) -> None:
        _validate(options)
        self.options = options
        self.context = context
        self.max_turn = float(context.limits.max_turn) * options.motion_commands
        self.max_move = float(context.limits.max_move) * options.motion_commands
        self.threshold = float(options.threshold)
        self.near_range = (
            float(options.near_range)
            if options.near_range > 0
            else 8.0 * float(context.limits.max_move)
        )
        self.bearing_base = self.max_turn + math.radians(options.bearing_tol_deg)
        self.edge_base = self.max_turn + math.radians(options.edge_margin_deg)
        self.vertex_tol = math.radians(options.vertex_tol_deg)
        self.range_tol_rel = float(options.range_tol_rel)
        self._weak = math.radians(options.angle_weak_deg)
        self._sharp = math.radians(options.angle_sharp_deg)
        self._face_weak = math.radians(options.face_weak_deg)
        self._face_full = math.radians(options.face_full_deg)
        self._prepared: OrderedDict[Code, _Prepared] = OrderedDict()
        self._index = BoundIndex(self)

    # -- per-symbol quantities -----------------------------------------------------------------

    def table(self, descriptors: NDArray[np.float32]) -> NDArray[np.float64]:
        """The descriptor columns the test reads, as float64 ``[bearing, range, vertex angle,
        left face, right face]``; NaN for a column the encoder does not give."""
        o = self.options
        faces = list(o.face_columns) or [-1, -1]
        columns = [BEARING, RANGE, o.vertex_angle_column, *faces]
        n = descriptors.shape[0] if descriptors.ndim >= 1 else 0
        k = descriptors.shape[1] if descriptors.ndim == 2 else 0
        out = np.full((n, 5), np.nan)
        for position, c in enumerate(columns):
            if 0 <= c < k:
                out[:, position] = descriptors[:, c]
        return out

    def tables(self, codes: Sequence[Code]) -> NDArray[np.float64]:
        """The :meth:`table` rows of all symbols of ``codes``, in order, in one array."""
        o = self.options
        faces = list(o.face_columns) or [-1, -1]
        columns = [BEARING, RANGE, o.vertex_angle_column, *faces]
        need = max(columns) + 1
        if not codes:
            return np.zeros((0, 5))
        descriptors = [c.descriptors for c in codes]
        if min(columns) >= 0 and all(d.ndim == 2 and d.shape[1] >= need for d in descriptors):
            joined: NDArray[np.float64] = np.concatenate(descriptors)[:, columns].astype(np.float64)
            return joined
        return np.concatenate([self.table(d) for d in descriptors])

    def symbol_weights(
        self,
        angle: NDArray[np.bool_],
        table: NDArray[np.float64],
        fov: NDArray[np.float64] | float,
        margin: float = 0.0,
    ) -> NDArray[np.float64]:
        """The cost of each symbol if it is left unmatched (0 in the edge zone), vectorised.

        Args:
            angle: whether each symbol is a vertex (T or O).
            table: the symbols' :meth:`table` rows, ranges sanitised by
                :meth:`sanitise_ranges`.
            fov: the field of view of each symbol's code (or of all of them), radians.
            margin: with ``margin > 0``, a lower bound of the costs :meth:`prepare` computes
                (for the batch bound): the edge zone widened by ``margin`` radians and every
                cost shrunk by the factor ``1 - margin``, so rounding cannot raise it.

        Returns:
            ``base * min(1, (near_range / r) ** range_power)``, with ``base`` 1 for a step and
            ``angle_weight`` times the vertex's strength (:meth:`vertex_strength`) for a
            vertex, and 0 where ``|bearing| > fov / 2 - (max_turn + edge_margin +
            atan(max_move / r))`` (never for a full-circle view).
        """
        o = self.options
        bearings = table[:, 0]
        ranges = table[:, 1]
        vertex = o.angle_weight * self.vertex_strength(table)
        base = np.where(angle, vertex, 1.0)
        w = base * np.minimum(1.0, (self.near_range / ranges) ** o.range_power)
        fov_arr = np.broadcast_to(np.asarray(fov, dtype=np.float64), bearings.shape)
        zone = 0.5 * fov_arr - (self.edge_base + np.arctan2(self.max_move, ranges))
        edge = (np.abs(bearings) > zone - margin) & (fov_arr < _FULL_CIRCLE)
        result: NDArray[np.float64] = np.where(edge, 0.0, w * (1.0 - margin))
        return result

    def vertex_strength(self, table: NDArray[np.float64]) -> NDArray[np.float64]:
        """The fraction of ``angle_weight`` each vertex costs, from ``angle_floor`` to 1.

        The product of two ramps, each from 0 to 1: the turn of the faces (``pi`` minus the
        vertex angle) from ``angle_weak_deg`` to ``angle_sharp_deg``, and the angle the shorter
        face subtends (its length over the range) from ``face_weak_deg`` to ``face_full_deg``.
        A ramp whose descriptor is unknown (NaN) is 1.
        """
        o = self.options
        turn = np.pi - table[:, 2]
        ramp_turn = np.clip((turn - self._weak) / (self._sharp - self._weak), 0.0, 1.0)
        support = np.minimum(table[:, 3], table[:, 4]) / table[:, 1]
        ramp_face = np.clip(
            (support - self._face_weak) / (self._face_full - self._face_weak), 0.0, 1.0
        )
        ramps = np.where(np.isnan(ramp_turn), 1.0, ramp_turn)
        ramps *= np.where(np.isnan(ramp_face), 1.0, ramp_face)
        result: NDArray[np.float64] = o.angle_floor + (1.0 - o.angle_floor) * ramps
        return result

    @staticmethod
    def sanitise_ranges(ranges: NDArray[np.float64]) -> NDArray[np.float64]:
        """Ranges made usable as divisors: NaN and below 1e-6 become 1e-6, inf stays."""
        result: NDArray[np.float64] = np.where(ranges > 1e-6, ranges, 1e-6)
        return result

    def prepare(self, code: Code) -> _Prepared:
        """The per-symbol quantities of ``code`` (cached for the last few codes)."""
        cache = self._prepared
        found = cache.get(code)
        if found is not None:
            cache.move_to_end(code)
            return found
        desc = code.descriptors
        n = len(code.symbols)
        if n and (desc.ndim != 2 or desc.shape[0] != n or desc.shape[1] < 2):
            raise ValueError(
                f"{_WHERE}: a code of {n} symbols has descriptors of shape {desc.shape}; it "
                f"needs one row per symbol with at least the bearing and range columns."
            )
        prepared = self._prepare(code.symbols, desc.tolist(), float(code.fov))
        cache[code] = prepared
        if len(cache) > _PREPARED_CACHE:
            cache.popitem(last=False)
        return prepared

    def _prepare(self, symbols: str, rows: list[list[float]], fov: float) -> _Prepared:
        """:meth:`prepare` in plain Python: codes are short, and numpy's per-call overhead
        would dominate. It computes what :meth:`symbol_weights` computes."""
        o = self.options
        k = len(rows[0]) if rows else 0
        col_alpha = o.vertex_angle_column if 0 <= o.vertex_angle_column < k else -1
        faces = o.face_columns
        col_l, col_r = (faces[0], faces[1]) if len(faces) == 2 and max(faces) < k else (-1, -1)
        move = self.max_move
        near = self.near_range
        power = o.range_power
        full = fov >= _FULL_CIRCLE
        half = 0.5 * fov
        edge_base = self.edge_base
        b_list: list[float] = []
        r_list: list[float] = []
        s_list: list[float] = []
        w_list: list[float] = []
        alphas: list[float] = []
        nan = math.nan
        for letter, row in zip(symbols, rows, strict=True):
            bearing = row[BEARING]
            r = row[RANGE]
            if not r > 1e-6:  # NaN too
                r = 1e-6
            s = math.atan2(move, r)
            w = near / r
            w = 1.0 if w >= 1.0 else w**power
            alpha = row[col_alpha] if col_alpha >= 0 else nan
            if letter in _ANGLES:
                w *= o.angle_weight * self._strength(alpha, row, col_l, col_r, r)
            if not full and abs(bearing) > half - (edge_base + s):
                w = 0.0
            b_list.append(bearing)
            r_list.append(r)
            s_list.append(s)
            w_list.append(w)
            alphas.append(alpha)
        return _Prepared(
            symbols,
            b_list,
            r_list,
            s_list,
            w_list,
            alphas if col_alpha >= 0 else None,
            full,
        )

    def _strength(self, alpha: float, row: list[float], col_l: int, col_r: int, r: float) -> float:
        """:meth:`vertex_strength` of one vertex."""
        ramps = 1.0
        turn = math.pi - alpha
        if turn == turn:  # not NaN
            ramps = min(1.0, max(0.0, (turn - self._weak) / (self._sharp - self._weak)))
        if col_l >= 0:
            left = row[col_l]
            right = row[col_r]
            support = (left if left < right else right) / r
            if support == support and left == left and right == right:
                span = self._face_full - self._face_weak
                ramps *= min(1.0, max(0.0, (support - self._face_weak) / span))
        floor = self.options.angle_floor
        return floor + (1.0 - floor) * ramps

    # -- compatibility ---------------------------------------------------------------------------

    def compatible(self, a: _Prepared, i: int, b: _Prepared, j: int) -> float | None:
        """Whether symbol ``i`` of ``a`` and symbol ``j`` of ``b`` may be the same object.

        Returns:
            ``None`` when they may not; otherwise their descriptor distance (0 for equal
            descriptors), the bearing and range differences over their tolerances, plus a
            penalty for a step-vertex pair.
        """
        la = a.symbols[i]
        lb = b.symbols[j]
        cross = la != lb
        if cross and not (self.options.compatible_replace and (la, lb) in _CROSS_LETTERS):
            return None
        ra = a.r[i]
        rb = b.r[j]
        dr = abs(ra - rb)
        relative = self.range_tol_rel * (ra if ra > rb else rb)
        if not dr - relative <= self.max_move:  # NaN: an infinite range never matches
            return None
        range_tol = self.max_move + relative
        db = abs(a.b[i] - b.b[j])
        if db > math.pi and (a.wrap or b.wrap):
            db = _TWO_PI - db
        sa = a.s[i]
        sb = b.s[j]
        bearing_tol = self.bearing_base + (sa if sa > sb else sb)
        if not db <= bearing_tol:  # nor does a NaN bearing
            return None
        if (
            not cross
            and la in _ANGLES
            and a.alpha is not None
            and b.alpha is not None
            and abs(a.alpha[i] - b.alpha[j]) > self.vertex_tol
        ):
            return None
        distance = db / bearing_tol + dr / range_tol
        return distance + _CROSS_LETTER_PENALTY if cross else distance

    # -- the analysis ------------------------------------------------------------------------------

    def analyse(self, a: Code, b: Code) -> tuple[float, list[Edit]]:
        """The score and the final prescription of ``a`` against ``b``, in this order.

        :meth:`compare` calls it with the pair in canonical order; call it directly only to
        study the analysis.

        Returns:
            ``(score, prescription)``; the prescription is sorted by ``(i, j)``.
        """
        pa = self.prepare(a)
        pb = self.prepare(b)
        compatible = self.compatible
        dels: list[tuple[int, int]] = []  # (i in a, where in b)
        inss: list[tuple[int, int]] = []  # (where in a, j in b)
        # RapidFuzz 4 types as_list(); earlier releases return Any: the annotation fits both.
        opcodes: list[tuple[str, int, int, int, int]] = _Levenshtein.opcodes(
            pa.symbols, pb.symbols
        ).as_list()
        for tag, i1, i2, j1, j2 in opcodes:
            if tag == "equal":
                for k in range(i2 - i1):
                    i = i1 + k
                    j = j1 + k
                    if compatible(pa, i, pb, j) is None:
                        dels.append((i, j))
                        inss.append((i, j))
            else:
                last_j = max(j1, j2 - 1)
                last_i = max(i1, i2 - 1)
                dels.extend((i, min(j1 + (i - i1), last_j)) for i in range(i1, i2))
                inss.extend((min(i1 + (j - j1), last_i), j) for j in range(j1, j2))
        edits: list[Edit] = []
        used_a: set[int] = set()
        used_b: set[int] = set()
        if dels and inss and self.options.repair:
            candidates = []
            for i, _ in dels:
                for _, j in inss:
                    distance = compatible(pa, i, pb, j)
                    if distance is not None:
                        candidates.append((distance, i, j))
            candidates.sort()
            for _, i, j in candidates:
                if i not in used_a and j not in used_b:
                    used_a.add(i)
                    used_b.add(j)
                    edits.append(("replace", i, j))
        score = 0.0
        wa = pa.w
        wb = pb.w
        for i, j in dels:
            if i not in used_a:
                score += wa[i]
                edits.append(("delete", i, j))
        for i, j in inss:
            if j not in used_b:
                score += wb[j]
                edits.append(("insert", i, j))
        edits.sort(key=lambda e: (e[1], e[2]))
        return score, edits

    def compare(self, a: Code, b: Code) -> HeavyChange:
        """THC of two codes: heavy change when the weighted cost of the EP exceeds the threshold.

        Args:
            a: the first code (not changed).
            b: the second code (not changed).

        Returns:
            The decision, the score and the final prescription (after the veto and the
            re-pairing): ``("replace", i, j)`` for a matched pair of different letters or
            positions, ``("delete", i, j)`` for symbol ``i`` of ``a`` lost (``j``: where it
            would be in ``b``), ``("insert", i, j)`` for symbol ``j`` of ``b`` gained.
        """
        if a is b:
            return HeavyChange(False, 0.0, ())
        if _canonical_first(a, b):
            score, edits = self.analyse(a, b)
        else:
            score, mirrored = self.analyse(b, a)
            edits = sorted(((_MIRROR[op], j, i) for op, i, j in mirrored), key=_position)
        return HeavyChange(score > self.threshold, score, tuple(edits))

    def compare_many(self, a: Code, others: Sequence[Code]) -> list[HeavyChange]:
        """THC of ``a`` against each of ``others``: the decisions of :meth:`compare`, batched.

        A lower bound of the score (:meth:`BoundIndex.lower_bounds`) is computed for every
        code at once; a pair whose bound exceeds the threshold is heavy without analysis and
        gets the shared result ``HeavyChange(True, inf, ())`` (the score was not computed).
        Every other pair gets exactly what :meth:`compare` gives.

        Args:
            a: the current code (not changed).
            others: the codes to compare it with, for example every stored reference view.

        Returns:
            One result per code of ``others``, in order.
        """
        n = len(others)
        if n < _BATCH_MIN:
            return [self.compare(a, other) for other in others]
        bounds = self._index.lower_bounds(a, others)
        results: list[HeavyChange] = [_PROVEN_HEAVY] * n
        for k in np.flatnonzero(bounds <= self.threshold + _BOUND_SLACK).tolist():
            results[k] = self.compare(a, others[k])
        return results

    @property
    def index(self) -> BoundIndex:
        """The bit-mask index of the codes :meth:`compare_many` has seen."""
        return self._index


_PROVEN_HEAVY = HeavyChange(True, math.inf, ())
"""The result of a pair the bound proves heavy without analysis."""


def _position(edit: Edit) -> tuple[int, int]:
    return edit[1], edit[2]


def _canonical_first(a: Code, b: Code) -> bool:
    """Whether ``a`` goes first in the canonical order of the pair (a total order on codes)."""
    if a.symbols != b.symbols:
        return a.symbols < b.symbols
    da = a.descriptors
    db = b.descriptors
    if da.shape != db.shape:
        return da.shape < db.shape
    return da.tobytes() <= db.tobytes()


# -- the batch bound -------------------------------------------------------------------------------

BEARING_BINS = 64
"""Bearing bins of the bit masks, over the full circle (5.6 degrees each)."""
_KINDS = {STEP_UP: 0, STEP_DOWN: 1, ANGLE_TOWARD: 2, ANGLE_OUTWARD: 3}
_OTHER = len(_KINDS)
"""The kind of a letter outside {U, D, T, O}."""
_KIND_IS_ANGLE = np.array([False, False, True, True, False])
_CROSS_KINDS = np.zeros((_OTHER + 1, _OTHER + 1), dtype=bool)
for _x, _y in _CROSS_LETTERS:
    _CROSS_KINDS[_KINDS[_x], _KINDS[_y]] = True
_CORE_KINDS = (0, 1, 2, 3, 4, 5)
"""The letters of a ``core`` mask: U, D, weak T, strong T, weak O, strong O."""
_CORE_LETTER = (0, 1, 2, 2, 3, 3)
"""The letter (kind) of each core kind."""
_STRONG = 0.5
"""A vertex whose strength is at least this is *strong* in the ``core`` masks."""
_RANGE_EDGES = (0.25, 0.5, 1.0, 2.0)
"""Range bin edges, in units of ``near_range``."""
_ALL_BITS = np.uint64(0xFFFF_FFFF_FFFF_FFFF)
_WIDEN = 1e-9
"""Relative widening of the tolerances in the bounds, so that floating-point rounding never
makes a bound call incompatible what :meth:`Levenshtein.compatible` calls compatible."""


class BoundIndex:
    """What :meth:`Levenshtein.compare_many` needs to prove pairs heavy without analysing them.

    The bound (``docs/heavy_change.md`` has the proof): a symbol that has no compatible partner
    at all in the other code is unmatched in every analysis, so it adds its cost to the score.
    The sum of those costs, over both codes, never exceeds the score. It is computed in three
    stages, each on the pairs the one before left at most the threshold:

    1. **bit masks**, all stored codes at once. A *cell* is a letter (vertices split into weak
       and strong by :meth:`Levenshtein.vertex_strength`) and a range bin; for each indexed code
       and cell the index holds a 64-bit word whose bit ``k`` says that the code has a symbol of
       that cell in bearing bin ``k``: ``core`` only the symbols that cost something when
       unmatched (outside the edge zone), ``any`` every symbol (letters without the strength
       split). A stored symbol whose cell and bearing bin no symbol of the query could be
       compatible with costs at least the smallest weight of its cell; a query symbol none of
       whose possible partner cells holds a stored symbol costs its weight;
    2. **exact relaxation**, vectorised over the survivors' symbols: the same sum, with every
       pair of symbols tested by the compatibility rule itself instead of by cells;
    3. the survivors are analysed in full by :meth:`Levenshtein.compare`.

    Codes are held by identity (codes are immutable), so a code passed again is not indexed
    again; codes with a letter outside {U, D, T, O} skip stage 1.
    """

    def __init__(self, owner: Levenshtein) -> None:
        self.owner = owner
        edges = [e * owner.near_range for e in _RANGE_EDGES]
        self.range_edges = np.array(edges, dtype=np.float64)
        self.range_bins = len(edges) + 1
        self.words = len(_KINDS) * self.range_bins
        """Words of an ``any`` mask (and of a partner mask): one per letter and range bin."""
        self.core_words = len(_CORE_KINDS) * self.range_bins
        """Words of a ``core`` mask: one per letter (vertices weak or strong) and range bin."""
        self._expand = np.array(
            [
                _CORE_LETTER[kind] * self.range_bins + rb
                for kind in _CORE_KINDS
                for rb in range(self.range_bins)
            ],
            dtype=np.intp,
        )
        self.clear()

    def clear(self) -> None:
        """Forget every indexed code."""
        self.rows: dict[Code, int] = {}
        self._store_rows: dict[int, tuple[Sequence[Code], NDArray[np.intp]]] = {}
        """By ``id`` of a :class:`CodeSelection`'s store: the store (kept alive, so that its
        id is not reused) and the row of each of its positions seen so far."""
        self.core = np.zeros((0, self.core_words), dtype=np.uint64)
        self.any = np.zeros((self.words, 0), dtype=np.uint64)
        """Transposed: one row per word, one column per code (stage 1 reads a few words)."""
        self.exotic = np.zeros(0, dtype=bool)
        self.count = 0
        self.max_range = 0.0
        self.survivors = (0, 0)
        """The pairs left after stage 1 and after stage 2 by the last :meth:`lower_bounds`."""

    def __len__(self) -> int:
        return self.count

    @property
    def bytes_per_code(self) -> int:
        """The bytes the index holds per code (both masks and the flag)."""
        return (self.core_words + self.words) * 8 + 1

    # -- adding codes --------------------------------------------------------------------------

    def lookup(self, codes: Sequence[Code]) -> NDArray[np.intp]:
        """The rows of ``codes``, indexing those not seen before.

        For a :class:`~viewatlas.core.contracts.CodeSelection` (the learner's candidates) the
        rows of the store's positions are kept in an array, so that 1e5 candidates cost one
        gather instead of 1e5 dictionary lookups; its store only grows.
        """
        if isinstance(codes, CodeSelection) and len(codes):
            store, index = codes.store, codes.positions
            cached = self._store_rows.get(id(store))
            known = cached[1] if cached is not None and cached[0] is store else None
            if known is None:
                known = np.zeros(0, dtype=np.intp)
            top = int(index.max()) + 1
            if top > known.shape[0]:
                fresh = [store[k] for k in range(known.shape[0], top)]
                known = np.concatenate([known, self._lookup(fresh)])
                self._store_rows[id(store)] = (store, known)
            rows: NDArray[np.intp] = known[index]
            return rows
        return self._lookup(codes)

    def _lookup(self, codes: Sequence[Code]) -> NDArray[np.intp]:
        """The rows of ``codes`` by the dictionary, indexing those not seen before."""
        n = len(codes)
        try:
            return np.fromiter(map(self.rows.__getitem__, codes), dtype=np.intp, count=n)
        except KeyError:
            missing = [c for c in dict.fromkeys(codes) if c not in self.rows]
            self.add(missing)
            return np.fromiter(map(self.rows.__getitem__, codes), dtype=np.intp, count=n)

    def add(self, codes: Sequence[Code]) -> None:
        """Index ``codes`` (none of them indexed yet), vectorised over all their symbols."""
        k = len(codes)
        if not k:
            return
        start = self.count
        self._grow(start + k)
        flat = _Flat(self.owner, codes)
        row = flat.segment + start
        self.exotic[np.unique(row[flat.kind == _OTHER])] = True
        good = flat.kind != _OTHER
        if good.any():
            finite = flat.r[good & np.isfinite(flat.r)]
            if finite.size:
                self.max_range = max(self.max_range, float(finite.max()))
            rbin = self.range_bin(flat.r)
            bit = np.left_shift(np.uint64(1), self.bearing_bin(flat.b).astype(np.uint64))
            word = flat.kind * self.range_bins + rbin
            np.bitwise_or.at(self.any, (word[good], row[good]), bit[good])
            strong = flat.strength >= _STRONG
            core_kind = np.where(_KIND_IS_ANGLE[flat.kind], 2 * flat.kind - 2 + strong, flat.kind)
            core_word = core_kind * self.range_bins + rbin
            core = good & (flat.w > 0)
            np.bitwise_or.at(self.core, (row[core], core_word[core]), bit[core])
        self.rows.update(zip(codes, range(start, start + k), strict=True))
        self.count = start + k

    def _grow(self, size: int) -> None:
        if size <= self.core.shape[0]:
            return
        capacity = max(size, 2 * self.core.shape[0], 1024)
        core = np.zeros((capacity, self.core_words), dtype=np.uint64)
        core[: self.core.shape[0]] = self.core
        self.core = core
        any_ = np.zeros((self.words, capacity), dtype=np.uint64)
        any_[:, : self.any.shape[1]] = self.any
        self.any = any_
        exotic = np.zeros(capacity, dtype=bool)
        exotic[: self.exotic.shape[0]] = self.exotic
        self.exotic = exotic

    def range_bin(self, r: NDArray[np.float64]) -> NDArray[np.intp]:
        """The range bin of each range."""
        result: NDArray[np.intp] = np.searchsorted(self.range_edges, r, side="right")
        return result

    @staticmethod
    def bearing_bin(b: NDArray[np.float64]) -> NDArray[np.intp]:
        """The bearing bin of each bearing (wrapped into ``[-pi, pi)``)."""
        wrapped = np.nan_to_num(np.mod(b + math.pi, _TWO_PI), nan=0.0)  # NaN matches nothing
        bins = np.floor(wrapped * (BEARING_BINS / _TWO_PI)).astype(np.intp)
        result: NDArray[np.intp] = np.clip(bins, 0, BEARING_BINS - 1)
        return result

    # -- stage 1: bit masks ----------------------------------------------------------------------

    def partner_masks(self, flat: _Flat) -> NDArray[np.uint64]:
        """For each symbol of a (flattened) code: the cells where a compatible partner could lie.

        ``masks[s]`` has one word per (letter, range bin) of the other code, with the bits of
        every bearing bin a partner of symbol ``s`` could fall in: a superset of what
        :meth:`Levenshtein.compatible` accepts. A symbol with a letter outside {U, D, T, O}
        gets all bits.
        """
        owner = self.owner
        n = flat.kind.shape[0]
        masks = np.zeros((n, self.words), dtype=np.uint64)
        edges = self.range_edges.tolist()
        lows = [0.0, *edges]
        highs = [*edges, math.inf]
        move = owner.max_move
        t = owner.range_tol_rel
        cross = owner.options.compatible_replace
        for sym, (kind, b, r, s) in enumerate(
            zip(flat.kind.tolist(), flat.b.tolist(), flat.r.tolist(), flat.s.tolist(), strict=True)
        ):
            if kind == _OTHER:
                masks[sym] = _ALL_BITS
                continue
            kinds = [kind]
            if cross:
                kinds += np.flatnonzero(_CROSS_KINDS[kind]).tolist()
            r_lo = (r * (1.0 - t) - move) * (1.0 - _WIDEN) - _WIDEN
            r_hi = (r + move) / (1.0 - t) * (1.0 + _WIDEN) + _WIDEN
            for rb in range(self.range_bins):
                lo = max(lows[rb], r_lo)
                hi = min(highs[rb], r_hi)
                if lo > hi:
                    continue
                s_other = math.atan2(move, lo) if lo > 0 else 0.5 * math.pi
                tol = (owner.bearing_base + max(s, s_other)) * (1.0 + _WIDEN) + _WIDEN
                bits = _window_bits(b, tol)
                for kd in kinds:
                    masks[sym, kd * self.range_bins + rb] |= bits
        return masks

    def cell_weights(self) -> NDArray[np.float64]:
        """The smallest cost of a core symbol in each cell of a ``core`` mask."""
        o = self.owner.options
        highs = np.append(self.range_edges, max(self.max_range, float(self.range_edges[-1])))
        falloff = np.minimum(1.0, (self.owner.near_range / highs) ** o.range_power)
        weak = o.angle_weight * o.angle_floor
        strong = o.angle_weight * max(o.angle_floor, _STRONG)
        base = np.array([1.0, 1.0, weak, strong, weak, strong])
        result: NDArray[np.float64] = (base[:, None] * falloff[None, :]).ravel()
        return result * (1.0 - _WIDEN)

    # -- the bound -------------------------------------------------------------------------------

    def lower_bounds(self, code: Code, others: Sequence[Code]) -> NDArray[np.float64]:
        """A lower bound of the score of ``code`` against each of ``others``.

        Pairs whose bound stage 1 already puts above the threshold keep that bound; the
        others get the tighter bound of stage 2 (see the class docstring).
        """
        threshold = self.owner.threshold + _BOUND_SLACK
        rows = self.lookup(others)
        query = _Flat(self.owner, [code])
        masks = self.partner_masks(query)
        n = rows.shape[0]
        reach = (
            np.bitwise_or.reduce(masks, axis=0)
            if masks.shape[0]
            else np.zeros(self.words, dtype=np.uint64)
        )
        first = int(rows[0]) if n else 0
        if n and int(rows[-1]) - first == n - 1 and bool((np.diff(rows) == 1).all()):
            core = self.core[first : first + n]  # consecutive rows: a view, no copy
        else:
            core = self.core[rows]
        lonely = np.bitwise_count(core & ~reach[self._expand])
        bounds: NDArray[np.float64] = lonely @ self.cell_weights()
        open_ = np.flatnonzero(bounds <= threshold)
        # The query's symbols with no stored symbol in any of their partner cells, the
        # costliest first, dropping the pairs whose bound passes the threshold as it grows.
        for sym in sorted(np.flatnonzero(query.w > 0).tolist(), key=lambda k: -query.w[k]):
            if not open_.size:
                break
            open_rows = rows[open_]
            hit = np.zeros(open_.size, dtype=bool)
            for w in np.flatnonzero(masks[sym]).tolist():
                hit |= (self.any[w, open_rows] & masks[sym, w]) != 0
            lonely_rows = open_[~hit]
            bounds[lonely_rows] += query.w[sym]
            open_ = open_[hit | (bounds[open_] <= threshold)]
        exotic = self.exotic[rows]
        if exotic.any():
            bounds[exotic] = 0.0
        open_ = np.flatnonzero(bounds <= threshold)
        first_survivors = int(open_.size)
        if open_.size:
            bounds[open_] = np.maximum(
                bounds[open_], self.exact_bounds(query, [others[k] for k in open_.tolist()])
            )
        self.survivors = (first_survivors, int(np.sum(bounds <= threshold)))
        return bounds

    # -- stage 2: the exact relaxation -------------------------------------------------------------

    def exact_bounds(self, query: _Flat, codes: Sequence[Code]) -> NDArray[np.float64]:
        """Stage 2: the summed cost of the symbols of both codes with no compatible partner,
        for the (flattened) query against each of ``codes``, the pairs tested one by one."""
        owner = self.owner
        other = _Flat(owner, codes)
        nq = query.kind.shape[0]
        m = len(codes)
        if nq == 0 or other.kind.shape[0] == 0:
            lonely_b = np.bincount(other.segment, weights=other.w, minlength=m)
            return lonely_b + float(query.w.sum()) * (other.lengths > 0)
        ok = _compatible_matrix(owner, query, other)
        lonely_b = np.bincount(other.segment, weights=other.w * ~ok.any(axis=0), minlength=m)
        has = other.lengths > 0
        starts = other.starts[has]
        found = np.zeros((nq, m), dtype=bool)
        found[:, has] = np.logical_or.reduceat(ok, starts, axis=1)
        lonely_q = query.w @ ~found
        result: NDArray[np.float64] = lonely_b + lonely_q
        return result


class _Flat:
    """The symbols of several codes as flat arrays, for the vectorised bounds.

    ``w`` is a lower bound of each symbol's cost (:meth:`Levenshtein.symbol_weights` with a
    margin), ``segment`` the position of each symbol's code in the list.
    """

    lengths: NDArray[np.intp]
    starts: NDArray[np.intp]
    segment: NDArray[np.intp]
    codepoint: NDArray[np.uint32]
    kind: NDArray[np.intp]
    b: NDArray[np.float64]
    r: NDArray[np.float64]
    alpha: NDArray[np.float64]
    s: NDArray[np.float64]
    w: NDArray[np.float64]
    strength: NDArray[np.float64]
    wrap: NDArray[np.bool_]

    def __init__(self, owner: Levenshtein, codes: Sequence[Code]) -> None:
        k = len(codes)
        self.lengths = np.fromiter(map(len, codes), dtype=np.intp, count=k)
        self.starts = np.cumsum(self.lengths) - self.lengths
        self.segment = np.repeat(np.arange(k), self.lengths)
        text = "".join(c.symbols for c in codes)
        self.codepoint = np.frombuffer(text.encode("utf-32-le"), dtype=np.uint32)
        kind = np.full(self.codepoint.shape, _OTHER, dtype=np.intp)
        for letter, value in _KINDS.items():
            kind[self.codepoint == ord(letter)] = value
        self.kind = kind
        n = self.codepoint.shape[0]
        table = owner.tables(codes)
        if table.shape[0] != n:
            raise ValueError(
                f"{_WHERE}: codes of {n} symbols in all have {table.shape[0]} descriptor rows; "
                f"a code needs one row per symbol."
            )
        table[:, 1] = owner.sanitise_ranges(table[:, 1])
        fov = np.fromiter((c.fov for c in codes), dtype=np.float64, count=k)
        fov_each = np.repeat(fov, self.lengths)
        angle = _KIND_IS_ANGLE[kind]
        self.b = table[:, 0]
        self.r = table[:, 1]
        self.alpha = table[:, 2]
        self.s = np.arctan2(owner.max_move, self.r)
        self.w = owner.symbol_weights(angle, table, fov_each, margin=_WIDEN)
        self.strength = np.where(angle, owner.vertex_strength(table), 1.0)
        self.wrap = fov_each >= _FULL_CIRCLE


def _compatible_matrix(owner: Levenshtein, a: _Flat, b: _Flat) -> NDArray[np.bool_]:
    """Which symbols of ``a`` may be the same object as which of ``b``: a superset of
    :meth:`Levenshtein.compatible`, pair by pair, with the tolerances widened by
    :data:`_WIDEN` (``(len(a), len(b))`` booleans)."""
    with np.errstate(invalid="ignore"):  # infinite and NaN descriptors match nothing
        return _compatible_pairs(owner, a, b)


def _compatible_pairs(owner: Levenshtein, a: _Flat, b: _Flat) -> NDArray[np.bool_]:
    same = a.codepoint[:, None] == b.codepoint[None, :]
    if owner.options.compatible_replace:
        letters = same | _CROSS_KINDS[a.kind[:, None], b.kind[None, :]]
    else:
        letters = same
    ra = a.r[:, None]
    rb = b.r[None, :]
    relative = owner.range_tol_rel * np.maximum(ra, rb) * (1.0 + _WIDEN)
    ok = letters & (np.abs(ra - rb) - relative <= owner.max_move * (1.0 + _WIDEN) + _WIDEN)
    db = np.abs(a.b[:, None] - b.b[None, :])
    wrap = (a.wrap[:, None] | b.wrap[None, :]) & (db > math.pi)
    db = np.where(wrap, _TWO_PI - db, db)
    tol = (owner.bearing_base + np.maximum(a.s[:, None], b.s[None, :])) * (1.0 + _WIDEN)
    ok &= db <= tol + _WIDEN
    if owner.options.vertex_angle_column >= 0:
        vertex = same & _KIND_IS_ANGLE[a.kind][:, None]
        far_apart = np.abs(a.alpha[:, None] - b.alpha[None, :]) > owner.vertex_tol * (1 + _WIDEN)
        ok &= ~(vertex & far_apart)
    result: NDArray[np.bool_] = ok
    return result


def _window_bits(center: float, half_width: float) -> np.uint64:
    """The bits of the bearing bins that ``[center - half_width, center + half_width]`` meets."""
    if center != center:  # NaN: a symbol without a bearing matches nothing
        return np.uint64(0)
    if half_width >= math.pi:
        return _ALL_BITS
    scale = BEARING_BINS / _TWO_PI
    lo = math.floor(((center - half_width + math.pi) % _TWO_PI) * scale)
    hi = math.floor(((center + half_width + math.pi) % _TWO_PI) * scale)
    lo = min(max(lo, 0), BEARING_BINS - 1)
    hi = min(max(hi, 0), BEARING_BINS - 1)
    if lo <= hi:
        value = ((1 << (hi - lo + 1)) - 1) << lo
    else:  # the window wraps through +-pi
        value = ((1 << (hi + 1)) - 1) | (((1 << (BEARING_BINS - lo)) - 1) << lo)
    return np.uint64(value)


@hookimpl
def viewatlas_register_heavy_change(registry: Registry) -> None:
    """Register the default heavy-change test ``levenshtein``."""
    registry.add(
        "levenshtein",
        Levenshtein,
        options=LevenshteinOptions,
        summary="weighted analysis of the Levenshtein editorial prescription of two codes",
        capabilities=Levenshtein.capabilities,
    )


__all__ = ["BEARING_BINS", "BoundIndex", "Levenshtein", "LevenshteinOptions"]
