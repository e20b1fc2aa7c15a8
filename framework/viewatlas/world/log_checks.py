"""Degenerate input in a recorded log: what ``viewatlas replay`` warns about.

A log can read without a single malformed line and still be useless or misleading for the
learner. :func:`inspect_scans` looks at the scans once, after they are read, and names what it
finds as :class:`LogWarning` records (a short ``code`` and one sentence with the measured
figure). ``viewatlas replay`` prints each one to standard error and records them in
``report.json``; none of them stops the replay.

- ``odometry-zero``: more than :data:`ODOMETRY_ZERO_SHARE` of the odometry increments are
  exactly zero. The odometry is missing, or it echoes the scans' own poses (a corrected log
  whose ``ODOM`` lines only repeat the previous scan's pose), so the learner gets no commands.
- ``timestamps-equal``: every time stamp is the same.
- ``timestamps-backwards``: more than :data:`TIMESTAMPS_BACKWARDS_SHARE` of the steps between
  consecutive time stamps go back.
- ``saturation``: one exact reading below the max range holds at least
  :data:`SATURATION_SHARE` of the finite readings and :data:`SATURATION_RATIO` times as many as
  the typical value near it: a sensor's no-return value that the max range does not catch.
- ``beam-convention``: a scan format without angles (CARMEN's ``FLASER``) has a beam count
  that fits more than one bearing layout, and the evidence of the scans themselves
  (:func:`weigh_bearings`) does not settle it with the layout the count suggests.

The beam-convention evidence is measured by the reader, which alone knows the candidate
layouts: a source that has it exposes it as an attribute ``beam_evidence`` (a
:class:`BeamEvidence`, or ``None``); :func:`beam_evidence_of` reads it.
"""

from __future__ import annotations

import math
import sys
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, Literal, TextIO

import numpy as np
from numpy.typing import NDArray

from viewatlas.core.geometry import compose
from viewatlas.core.limits import MAX_BEAMS
from viewatlas.world.protocols import Scan

TURN = 2.0 * math.pi

ODOMETRY_ZERO_SHARE = 0.5
"""``odometry-zero`` is raised when more than this share of the increments are exactly zero.

A robot that stands still logs zero increments too (3.4 % of the dense Intel log's, 2.9 % of the
dense Freiburg 079 log's), but a log is recorded to move: when most increments are zero, the
odometry is missing, not the motion."""

TIMESTAMPS_BACKWARDS_SHARE = 0.1
"""``timestamps-backwards`` is raised when more than this share of the steps go back in time.

The replay orders scans by their place in the file, never by their stamps, so a stamp that
goes back a little changes nothing for the learner. Recordings do have such jitter: the dense
Intel log has 631 of its 13630 steps going back (4.6 %, each by under 0.9 s, about ten scan
periods, as in the original recording) and the corrected Intel log 4 of 909; they do not warn.
A shuffled log goes back at about every second step, and two logs interleaved often; 10 % lies
between, twice the jitter measured."""

SATURATION_SHARE = 0.01
"""``saturation`` needs one exact reading to hold at least this share of the finite readings.

In the Intel and Freiburg 079 logs the commonest reading (a distance to a wall, at 1 cm
resolution) holds under 0.5 % of them."""

SATURATION_RATIO = 10.0
"""... and at least this many times the count of the typical (median) distinct reading within
:data:`SATURATION_WINDOW` of it.

Walls at similar distances make the histogram of a real log smooth: its commonest readings hold
under 1.4 times as many as their neighbours in the Intel and Freiburg 079 logs. A saturation
value is a spike: every beam without a return reads it."""

SATURATION_WINDOW = 0.5
"""Metres either side of a reading that make up its neighbourhood in the histogram."""

BEAM_PAIRS = 200
""":func:`weigh_bearings` compares at most this many pairs of scans (the first of the log)."""

BEAM_MIN_PAIRS = 10
"""With fewer pairs than this that moved enough, the bearing evidence counts as weak."""

BEAM_PAIR_MOVE = 0.25
"""A pair of scans for the bearing evidence: the next scan after the robot moved this many
metres ...

Two bearing layouts of one beam count differ by a turn of half a beam spacing and a stretch of
one spacing over the field of view, which only motion between two scans shows: at the dense
logs' rate (5 cm and 0.35 degrees a scan on Intel) consecutive scans show nearly none of it, so
a pair spans enough motion rather than one scan."""

BEAM_PAIR_TURN = math.radians(10.0)
"""... or turned this many radians."""

BEAM_MARGIN = 0.02
"""The bearing evidence is clear when the best layout's residual is at least this share smaller
than the other's; below it, the evidence is weak.

On the first 200 pairs of the Intel and Freiburg 079 logs the residual is 3.5 % to 6.8 %
smaller under the layout the reader always assumed. Later stretches of the same logs give
-1.5 % to +5.4 % (windows of 200 pairs): the odometry's own errors move the measure by a
few percent."""

BEAM_OVERTURN = 0.1
"""Reading a beam count against its round spacing (:data:`ROUND_RESOLUTIONS_DEG`) takes this
margin.

Scanners are built with round resolutions, and the evidence trusts the odometry: a bias of the
odometry shifts the measure by a few percent (as above; the conformance kit's sample, whose
odometry turns 17 % too far, gives 7.6 % for the wrong layout). The wrong layout under exact
odometry shows 87 % to 94 % on the crafted logs of the tests."""

ROUND_RESOLUTIONS_DEG = (1.0, 0.5, 0.25)
"""The angular resolutions a scanner's beams come at (the SICK LMS ones), degrees. A layout whose
spacing is one of these is the one a beam count suggests."""

MIN_POINTS = 10
"""A pair of scans counts only if at least this many points of the later one have a residual."""

SEGMENT_JUMP = (0.1, 0.05)
"""Two neighbouring beams make a surface segment when their points lie within
``0.1 * range + 0.05`` metres of each other; farther apart, they straddle a depth jump."""

_CHUNK = 2_000_000
"""How many point-to-point distances one vectorised block of :func:`pair_residuals` holds."""

_FAR = 1e6
"""Metres: where the no-return beams of a scan are put for the nearest-neighbour search."""

Decision = Literal["option", "evidence", "prior", "default"]
"""How a layout was chosen: named in the config, by the evidence, by the beam count's round
spacing, or the reader's default when neither decides."""


@dataclass(frozen=True, slots=True)
class LogWarning:
    """Degenerate input found in a log.

    Attributes:
        code: a short name: ``odometry-zero``, ``timestamps-equal``, ``timestamps-backwards``,
            ``saturation`` or ``beam-convention``.
        message: one sentence that gives the measured figure.
    """

    code: str
    message: str

    def to_dict(self) -> dict[str, str]:
        """The warning as ``report.json`` holds it."""
        return {"code": self.code, "message": self.message}


@dataclass(frozen=True)
class BeamEvidence:
    """Which bearing layout a reader chose for scans that carry no angles, and why.

    Attributes:
        beams: the beam count of the scans.
        spacing_deg: each candidate layout's beam spacing, degrees.
        picked: the layout the reader used.
        decided_by: ``"option"`` (the config named it), ``"evidence"`` (the scans agree
            clearly best under it, see :func:`weigh_bearings`), ``"prior"`` (the count's
            round spacing, :attr:`prior`, without clear evidence against it) or ``"default"``
            (the reader's default: no round spacing, and no clear evidence).
        prior: the one candidate whose spacing is a round resolution
            (:data:`ROUND_RESOLUTIONS_DEG`), or ``None`` when none or several are.
        scores: per candidate, the median over the pairs of scans of the median point-to-line
            residual, metres; empty when nothing was measured.
        pairs: how many pairs of scans were compared.
        wins: the share of the pairs in which the candidate with the lower score also had the
            lower residual; ``None`` when nothing was measured.
        option: the config key that chooses the layout, for messages.
        kind: what the scans are, for messages (``"FLASER"``).
    """

    beams: int
    spacing_deg: dict[str, float]
    picked: str
    decided_by: Decision
    prior: str | None
    scores: dict[str, float] = field(default_factory=dict)
    pairs: int = 0
    wins: float | None = None
    option: str = "replay.flaser_convention"
    kind: str = "FLASER"

    @property
    def best(self) -> str | None:
        """The candidate with the lowest score, or ``None`` when nothing was measured."""
        return min(self.scores, key=self.scores.__getitem__) if self.scores else None

    @property
    def margin(self) -> float | None:
        """How much smaller the best score is than the next one, a share of the next one."""
        if len(self.scores) < 2:
            return None
        best, second = sorted(self.scores.values())[:2]
        return (second - best) / second if second > 0 else 0.0

    def clear(self, margin: float = BEAM_MARGIN) -> bool:
        """Whether the evidence is clear: enough pairs, and the best layout ahead by at least
        ``margin``."""
        measured = self.margin
        return self.pairs >= BEAM_MIN_PAIRS and measured is not None and measured >= margin

    @property
    def settled(self) -> bool:
        """Whether the layout is beyond doubt: the config named it, or the clear evidence
        agrees with the count's round spacing."""
        if self.decided_by == "option":
            return True
        return self.prior is not None and self.picked == self.prior == self.best and self.clear()

    def to_dict(self) -> dict[str, Any]:
        """The evidence as ``report.json`` holds it (scores in millimetres)."""
        return {
            "kind": self.kind,
            "beams": self.beams,
            "picked": self.picked,
            "decided_by": self.decided_by,
            "prior": self.prior,
            "spacing_deg": dict(self.spacing_deg),
            "scores_mm": {name: 1000.0 * value for name, value in self.scores.items()},
            "pairs": self.pairs,
            "margin": self.margin,
            "wins": self.wins,
        }


# -- the bearing evidence ------------------------------------------------------------------


def motion_pairs(
    increments: Sequence[tuple[float, float, float]],
    usable: Sequence[bool] | None = None,
    *,
    move: float = BEAM_PAIR_MOVE,
    turn: float = BEAM_PAIR_TURN,
    count: int = BEAM_PAIRS,
) -> list[tuple[int, int, tuple[float, float, float]]]:
    """Pairs of scans ``(a, b, motion)`` along a flow: ``b`` is the first usable scan after
    ``a`` by which the odometry moved ``move`` metres or turned ``turn`` radians, ``motion`` the
    odometry from ``a`` to ``b`` in ``a``'s frame, and the next pair starts at ``b``.

    Args:
        increments: per scan, the odometry increment since the previous scan.
        usable: per scan, whether it may be one end of a pair (all, when ``None``).
        move: metres of motion that make a pair ...
        turn: ... or radians of turn.
        count: stop after this many pairs.
    """
    pairs: list[tuple[int, int, tuple[float, float, float]]] = []
    start: int | None = None
    motion = (0.0, 0.0, 0.0)
    for k, increment in enumerate(increments):
        ok = usable is None or usable[k]
        if start is None:
            if ok:
                start, motion = k, (0.0, 0.0, 0.0)
            continue
        motion = compose(motion, increment)
        if ok and (math.hypot(motion[0], motion[1]) >= move or abs(motion[2]) >= turn):
            pairs.append((start, k, motion))
            if len(pairs) >= count:
                break
            start, motion = k, (0.0, 0.0, 0.0)
    return pairs


def _points(ranges: NDArray[np.float64], bearings: NDArray[np.float64]) -> NDArray[np.float64]:
    """Cartesian points of rows of ranges, shape ``(rows, beams, 2)``; NaN for no return."""
    finite = np.isfinite(ranges)
    r = np.where(finite, ranges, np.nan)
    return np.stack([r * np.cos(bearings), r * np.sin(bearings)], axis=-1)


def pair_residuals(
    earlier: NDArray[np.float64],
    later: NDArray[np.float64],
    motions: NDArray[np.float64],
    bearings: NDArray[np.float64],
) -> NDArray[np.float64]:
    """How well pairs of scans agree under one bearing layout.

    The points of each later scan are mapped into its earlier scan's frame by the odometry
    ``motion`` between them. A point's residual is its distance to the earlier scan's surface:
    to the nearest point or to a segment from that point to a neighbouring beam's, when the two
    lie on one surface (:data:`SEGMENT_JUMP`). Point-to-line distances keep the spacing of the
    beams out of the measure.

    Args:
        earlier: the earlier scans' ranges, one row per pair (``inf`` for no return).
        later: the later scans' ranges, one row per pair.
        motions: rows ``dx, dy, dtheta``: the later scan's pose in the earlier one's frame.
        bearings: the layout's bearings, one per beam.

    Returns:
        Per pair, the median residual in metres; NaN where fewer than :data:`MIN_POINTS`
        points have one.
    """
    pairs, beams = earlier.shape
    out = np.full(pairs, np.nan)
    if pairs == 0 or beams == 0:
        return out
    a_all = _points(earlier, bearings)
    b_all = _points(later, bearings)
    c, s = np.cos(motions[:, 2]), np.sin(motions[:, 2])
    q_all = np.stack(
        [
            c[:, None] * b_all[..., 0] - s[:, None] * b_all[..., 1] + motions[:, None, 0],
            s[:, None] * b_all[..., 0] + c[:, None] * b_all[..., 1] + motions[:, None, 1],
        ],
        axis=-1,
    )
    step = max(1, _CHUNK // (beams * beams))
    for lo in range(0, pairs, step):
        a, q = a_all[lo : lo + step], q_all[lo : lo + step]
        # No-return beams of the earlier scan sit far away, so that no point picks them.
        a0, q0 = np.nan_to_num(a, nan=_FAR), np.nan_to_num(q, nan=0.0)
        d2 = (q0**2).sum(-1)[:, :, None] + (a0**2).sum(-1)[:, None, :]
        d2 -= 2.0 * np.matmul(q0, a0.transpose(0, 2, 1))
        nearest = np.argmin(d2, axis=2)
        best = np.sqrt(np.maximum(np.take_along_axis(d2, nearest[..., None], 2)[..., 0], 0.0))
        best[best > 0.5 * _FAR] = np.nan
        p0 = np.take_along_axis(a, nearest[..., None], 1)
        for offset in (-1, 1):
            other = nearest + offset
            inside = (other >= 0) & (other < beams)
            p1 = np.take_along_axis(a, np.clip(other, 0, beams - 1)[..., None], 1)
            seg = p1 - p0
            length2 = (seg**2).sum(-1)
            with np.errstate(invalid="ignore", divide="ignore"):
                u = np.clip(((q - p0) * seg).sum(-1) / length2, 0.0, 1.0)
                line = np.hypot(*np.moveaxis(q - p0 - u[..., None] * seg, -1, 0))
                radius = np.hypot(p0[..., 0], p0[..., 1])
                surface = np.sqrt(length2) <= SEGMENT_JUMP[0] * radius + SEGMENT_JUMP[1]
            ok = inside & (length2 > 0) & surface & np.isfinite(line)
            best = np.where(ok, np.minimum(best, line), best)
        best[np.isnan(q[..., 0]) | ~np.isfinite(best)] = np.nan
        counts = np.isfinite(best).sum(axis=1)
        enough = counts >= MIN_POINTS
        if enough.any():
            out[lo + np.flatnonzero(enough)] = np.nanmedian(best[enough], axis=1)
    return out


def layout_spacing(candidates: Mapping[str, NDArray[np.float64]]) -> dict[str, float]:
    """Each candidate bearing layout's beam spacing, degrees (rounded to 1e-9)."""
    return {
        name: round(math.degrees(float(b[1] - b[0])), 9) if len(b) > 1 else 0.0
        for name, b in candidates.items()
    }


def round_candidate(spacing_deg: Mapping[str, float]) -> str | None:
    """The one candidate whose spacing is a round resolution (:data:`ROUND_RESOLUTIONS_DEG`),
    or ``None`` when none or several are."""
    fits = [
        name
        for name, spacing in spacing_deg.items()
        if any(abs(spacing - r) < 1e-9 for r in ROUND_RESOLUTIONS_DEG)
    ]
    return fits[0] if len(fits) == 1 else None


def weigh_bearings(
    ranges: Sequence[NDArray[np.float64]],
    increments: Sequence[tuple[float, float, float]],
    candidates: Mapping[str, NDArray[np.float64]],
    *,
    usable: Sequence[bool] | None = None,
    fallback: str | None = None,
    kind: str = "FLASER",
    option: str = "replay.flaser_convention",
) -> BeamEvidence:
    """Choose the bearing layout under which consecutive scans agree best.

    Up to :data:`BEAM_PAIRS` pairs of scans that moved between them (:func:`motion_pairs`)
    are compared under each candidate (:func:`pair_residuals`). A candidate's score is the
    median over the pairs of its per-pair residual; the margin is how much smaller the best
    score is than the next. The choice:

    - when one candidate's spacing is round (the count's ``prior``), it is used unless another
      wins by :data:`BEAM_OVERTURN` or more;
    - otherwise the best one is used when it wins by :data:`BEAM_MARGIN` or more, else
      ``fallback``.

    Either way at least :data:`BEAM_MIN_PAIRS` pairs must have been compared.

    Args:
        ranges: the first scans' ranges (``inf`` for no return), each of one beam count.
        increments: per scan, the odometry increment since the previous scan.
        candidates: the candidate layouts, name to bearings (radians, one per beam).
        usable: per scan, whether it may take part (all, when ``None``).
        fallback: the layout used when neither the evidence nor the count decides; the
            first candidate when ``None``.
        kind: what the scans are, for messages.
        option: the config key that chooses the layout, for messages.
    """
    names = list(candidates)
    if not names:
        raise ValueError("weigh_bearings needs at least one candidate layout.")
    beams = len(candidates[names[0]])
    spacing = layout_spacing(candidates)
    prior = round_candidate(spacing)
    pairs = motion_pairs(increments, usable)
    scores: dict[str, float] = {}
    count, wins = 0, None
    if pairs:
        earlier = np.stack([ranges[a] for a, _, _ in pairs])
        later = np.stack([ranges[b] for _, b, _ in pairs])
        motions = np.array([m for _, _, m in pairs], dtype=np.float64)
        per_pair = {
            name: pair_residuals(earlier, later, motions, b) for name, b in candidates.items()
        }
        valid = np.all([np.isfinite(v) for v in per_pair.values()], axis=0)
        count = int(valid.sum())
        if count:
            scores = {name: float(np.median(v[valid])) for name, v in per_pair.items()}
            lowest = min(scores, key=scores.__getitem__)
            rest = [v[valid] for name, v in per_pair.items() if name != lowest]
            others = np.min(rest, axis=0) if rest else np.full(count, np.inf)
            wins = float(np.mean(per_pair[lowest][valid] < others))
    measured = BeamEvidence(beams, spacing, prior or "", "prior", prior, scores, count, wins)
    best = measured.best
    picked: str
    decided: Decision
    if (
        best is not None
        and best != prior
        and measured.clear(BEAM_OVERTURN if prior else BEAM_MARGIN)
    ):
        picked, decided = best, "evidence"
    elif prior is not None:
        picked, decided = prior, "evidence" if best == prior and measured.clear() else "prior"
    else:
        picked, decided = fallback or names[0], "default"
    return BeamEvidence(beams, spacing, picked, decided, prior, scores, count, wins, option, kind)


# -- the checks ----------------------------------------------------------------------------


def _odometry(scans: Sequence[Scan]) -> list[LogWarning]:
    if len(scans) < 2:
        return []
    increments = np.array([s.odometry for s in scans[1:]], dtype=np.float64).reshape(-1, 3)
    zero = int(np.all(increments == 0.0, axis=1).sum())
    share = zero / len(increments)
    if share <= ODOMETRY_ZERO_SHARE:
        return []
    return [
        LogWarning(
            "odometry-zero",
            f"{share:.1%} of the odometry increments ({zero} of {len(increments)}) are exactly "
            "zero: the log's odometry is missing or echoes the scans' own poses, so the "
            "learner gets no commands.",
        )
    ]


def _timestamps(scans: Sequence[Scan]) -> list[LogWarning]:
    if len(scans) < 2:
        return []
    stamps = np.array([s.timestamp for s in scans], dtype=np.float64)
    if np.all(stamps == stamps[0]):
        return [
            LogWarning(
                "timestamps-equal",
                f"all {len(stamps)} time stamps are equal ({stamps[0]:.3f} s): the log "
                "carries no timing.",
            )
        ]
    steps = np.diff(stamps)
    back = int((steps < 0).sum())
    share = back / len(steps)
    if share <= TIMESTAMPS_BACKWARDS_SHARE:
        return []
    return [
        LogWarning(
            "timestamps-backwards",
            f"{share:.1%} of the steps between time stamps ({back} of {len(steps)}) go "
            f"backwards, more than {TIMESTAMPS_BACKWARDS_SHARE:.0%}: the scans may be out of "
            "order (the replay keeps their order in the file).",
        )
    ]


def _saturation(scans: Sequence[Scan]) -> list[LogWarning]:
    if not scans:
        return []
    ranges = np.concatenate([s.view.ranges for s in scans])
    finite = ranges[np.isfinite(ranges)]
    if finite.size == 0:
        return []
    values, counts = np.unique(finite, return_counts=True)
    shares = counts / finite.size
    candidates = np.flatnonzero(shares >= SATURATION_SHARE)
    if candidates.size == 0:
        return []
    lo = np.searchsorted(values, values[candidates] - SATURATION_WINDOW, side="left")
    hi = np.searchsorted(values, values[candidates] + SATURATION_WINDOW, side="right")
    max_range = max(s.view.max_range for s in scans)
    found: list[tuple[float, LogWarning]] = []
    for i, a, b in zip(candidates, lo, hi, strict=True):
        near = np.concatenate([counts[a:i], counts[i + 1 : b]])
        typical = float(np.median(near)) if near.size else 0.0
        ratio = counts[i] / typical if typical > 0 else math.inf
        if ratio < SATURATION_RATIO:
            continue
        value = float(values[i])
        times = "with no other reading" if math.isinf(ratio) else f"{ratio:.0f} times as many as"
        found.append(
            (
                float(shares[i]),
                LogWarning(
                    "saturation",
                    f"{shares[i]:.1%} of the finite readings ({counts[i]} of {finite.size}) are "
                    f"exactly {value:g} m, {times} the typical reading within "
                    f"{SATURATION_WINDOW:g} m: probably the sensor's no-return value, below the "
                    f"max range {max_range:g} m (set replay.max_range to {value:g} to make it "
                    "a no return).",
                ),
            )
        )
    return [w for _, w in sorted(found, key=lambda item: -item[0])]


def _beam_convention(evidence: BeamEvidence | None) -> list[LogWarning]:
    if evidence is None or evidence.settled:
        return []
    layouts = " and ".join(
        f"{name} ({spacing:.4g} deg apart)" for name, spacing in evidence.spacing_deg.items()
    )
    head = f"{evidence.kind} scans have {evidence.beams} beams, which fit {layouts}"
    scores = ", ".join(f"{n} {1000 * v:.1f} mm" for n, v in evidence.scores.items())
    measured = f"({scores}: median residual over {evidence.pairs} pairs)"
    margin = evidence.margin or 0.0
    picked, prior, best = evidence.picked, evidence.prior, evidence.best
    if evidence.pairs < BEAM_MIN_PAIRS:
        why = (
            f"only {evidence.pairs} pairs of scans moved enough to compare them (fewer than "
            f"{BEAM_MIN_PAIRS})"
        )
    elif not evidence.clear():
        why = f"consecutive scans agree within {margin:.1%} under either {measured}"
    elif picked == best and prior is not None:
        why = (
            f"consecutive scans agree {margin:.1%} better as {best} {measured}, though "
            f"{prior} has the round spacing"
        )
    elif picked == best:
        why = f"neither spacing is round, and consecutive scans agree {margin:.1%} better as {best}"
        why += f" {measured}"
    else:
        why = (
            f"consecutive scans agree {margin:.1%} better as {best} {measured}, short of the "
            f"{BEAM_OVERTURN:.0%} that overturns {prior}'s round spacing"
        )
    if evidence.decided_by == "prior":
        read = f"read as {picked}, whose spacing is round"
    elif evidence.decided_by == "default":
        read = f"read as {picked}, the reader's default"
    else:
        read = f"read as {picked}"
    message = f"{head}; {why}: {read}; set {evidence.option} to choose."
    return [LogWarning("beam-convention", message)]


MIN_BEARING_STEP = 1e-7
"""The least angle (radians) between neighbouring bearings of a scan; a lidar of
:data:`~viewatlas.core.limits.MAX_BEAMS` beams over a whole turn has 6e-5."""


def bearings_problem(bearings: NDArray[np.float64]) -> str | None:
    """What is wrong with the bearings of one scan of a log, or ``None``: checked by the
    readers before a view is made of it.

    A scan has 1 to :data:`~viewatlas.core.limits.MAX_BEAMS` beams; its bearings are finite,
    within two turns of zero, at least :data:`MIN_BEARING_STEP` apart and increasing, and span
    at most one turn.
    """
    count = len(bearings)
    if not 1 <= count <= MAX_BEAMS:
        return f"the scan has {count} beams; a scan has 1 to {MAX_BEAMS}"
    if not np.all(np.isfinite(bearings)):
        return "its bearings are not all finite numbers"
    if float(np.max(np.abs(bearings))) > 2.0 * TURN:
        return "its bearings go beyond two turns (12.57 rad) from zero"
    steps = np.diff(bearings)
    if steps.size and float(steps.min()) < MIN_BEARING_STEP:
        return f"its bearings are not increasing at least {MIN_BEARING_STEP:g} rad a beam"
    if float(bearings[-1] - bearings[0]) > TURN * (1.0 + 1e-9):
        return "its bearings span more than one turn"
    return None


def inspect_scans(
    scans: Sequence[Scan], *, evidence: BeamEvidence | None = None
) -> list[LogWarning]:
    """The degenerate input in a log's scans (see the module docstring for each rule).

    Vectorised over the scans: on the dense Intel log's 13631 scans it takes about 0.1 s.

    Args:
        scans: the scans, as read.
        evidence: how the reader chose the bearings of scans without angles, when it had to
            (:func:`beam_evidence_of`).

    Returns:
        The warnings, in the order odometry, time stamps, saturation, beam convention; empty
        when the log looks sound.
    """
    return [
        *_odometry(scans),
        *_timestamps(scans),
        *_saturation(scans),
        *_beam_convention(evidence),
    ]


def beam_evidence_of(source: object) -> BeamEvidence | None:
    """The bearing evidence a replay source measured (its attribute ``beam_evidence``), or
    ``None`` when it has none (its scans carry their angles)."""
    evidence = getattr(source, "beam_evidence", None)
    return evidence if isinstance(evidence, BeamEvidence) else None


def print_warnings(warnings: Sequence[LogWarning], stream: TextIO | None = None) -> None:
    """Print each warning as ``warning: <message>``, to standard error by default.

    Like the replay's ``note:`` lines, warnings are printed under ``--quiet`` too: that
    silences progress and summaries, not what is wrong with the input."""
    out = sys.stderr if stream is None else stream
    for warning in warnings:
        print(f"warning: {warning.message}", file=out)


__all__ = [
    "BEAM_MARGIN",
    "BEAM_MIN_PAIRS",
    "BEAM_OVERTURN",
    "BEAM_PAIRS",
    "BEAM_PAIR_MOVE",
    "BEAM_PAIR_TURN",
    "ODOMETRY_ZERO_SHARE",
    "ROUND_RESOLUTIONS_DEG",
    "SATURATION_RATIO",
    "SATURATION_SHARE",
    "SATURATION_WINDOW",
    "TIMESTAMPS_BACKWARDS_SHARE",
    "BeamEvidence",
    "LogWarning",
    "beam_evidence_of",
    "inspect_scans",
    "layout_spacing",
    "motion_pairs",
    "pair_residuals",
    "print_warnings",
    "round_candidate",
    "weigh_bearings",
]
