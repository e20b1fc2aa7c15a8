"""Every loop-closure candidate the learner tested: ``closures.csv``, the precision-recall
curve (``pr_curve`` in ``report.json``) and ``pr.png``.

The learner reports each candidate it tries (:class:`~viewatlas.learning.events.ClosureTested`:
the step, the old RV, THC's score, TR's decision, the points TR matched, whether it was
accepted). This observer, on the evaluator's side, adds what the reference poses say: whether
the candidate shows the same place as the current scan.

**The curve.** A search accepts the first candidate, in the order tried, that passes every
test (``eligible``: TR reaches it, within ``closure_max_turn_deg``) with at least
``closure_min_matches`` matched points. The curve varies that final threshold ``m`` over every
value seen: at ``m`` a search accepts the first eligible candidate with at least ``m``
matches. Precision is the share of accepted closures that are correct; recall is the
share of searches made at a revisit (a scan that shows a place seen at least ``revisit_gap``
scans earlier) that accepted a correct closure. The learner's own threshold is the operating
point. Raising ``m`` above TR's own demand is all the curve shows: candidates TR refused are
refused at every ``m``.
"""

from __future__ import annotations

import csv
import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any

import numpy as np
from matplotlib.figure import Figure

from viewatlas.core.atomic import write_with
from viewatlas.drawing import save_figure
from viewatlas.learning.events import ClosureTested
from viewatlas.learning.learner import Learner

COLUMNS = (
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
"""The columns of ``closures.csv`` (``correct`` is empty without a reference)."""


@dataclass
class ClosureLog:
    """Records every loop-closure candidate the learner tests.

    Args:
        same_place: ``same_place(step_a, step_b)`` by the reference poses, or ``None`` when the
            log has none (then ``correct`` stays empty and there is no curve).
        revisit: per step, whether it is a revisit (for recall); ``None`` without a reference.
        min_matches: the learner's final acceptance threshold (``closure_min_matches``).
    """

    same_place: Callable[[int, int], bool] | None
    revisit: np.ndarray[Any, np.dtype[np.bool_]] | None
    min_matches: int
    rows: list[ClosureTested] = field(default_factory=list)
    rv_step: dict[int, int] = field(default_factory=dict)

    def connect(self, learner: Learner) -> None:
        """Listen to the learner's ``closure_tested`` and ``view_added`` signals."""
        learner.closure_tested.connect(self.rows.append)
        learner.view_added.connect(lambda e: self.rv_step.__setitem__(e.view, e.step))

    def state(self) -> dict[str, Any]:
        """The candidates tested so far, for a checkpoint (steps, ids and figures: no pose);
        ``residual`` is ``None`` where it is ``inf``."""
        return {
            "rows": [
                [
                    r.step,
                    r.view,
                    r.neighbourhood,
                    r.score,
                    r.reachable,
                    r.eligible,
                    r.matched,
                    r.residual if math.isfinite(r.residual) else None,
                    r.accepted,
                ]
                for r in self.rows
            ]
        }

    def load_state(self, state: Mapping[str, Any], learner: Learner) -> None:
        """Restore :meth:`state`, and the step of each RV from ``learner``'s atlas."""
        self.rows = []
        for step, view, owner, score, reachable, eligible, matched, residual, ok in state["rows"]:
            residual = math.inf if residual is None else float(residual)
            self.rows.append(
                ClosureTested(
                    int(step),
                    int(view),
                    int(owner),
                    float(score),
                    bool(reachable),
                    bool(eligible),
                    int(matched),
                    residual,
                    bool(ok),
                )
            )
        self.rv_step.update(enumerate(learner.atlas.views.steps.tolist()))

    def correct(self) -> list[bool | None]:
        """Per row, whether the candidate shows the same place (``None`` without reference)."""
        if self.same_place is None:
            return [None] * len(self.rows)
        judge = self.same_place
        return [judge(r.step, self.rv_step[r.view]) for r in self.rows]

    def write_csv(self, path: Path) -> Path:
        """Write ``closures.csv`` atomically."""
        correct = self.correct()

        def write(fh: IO[str]) -> None:
            out = csv.writer(fh)
            out.writerow(COLUMNS)
            for row, ok in zip(self.rows, correct, strict=True):
                out.writerow(
                    [
                        row.step,
                        row.view,
                        self.rv_step[row.view],
                        row.neighbourhood,
                        f"{row.score:.4f}",
                        int(row.reachable),
                        int(row.eligible),
                        row.matched,
                        f"{row.residual:.4f}" if math.isfinite(row.residual) else "inf",
                        int(row.accepted),
                        "" if ok is None else int(ok),
                    ]
                )

        return write_with(path, write)

    def pr_curve(self) -> dict[str, Any] | None:
        """The precision-recall curve over the final threshold, or ``None`` without a
        reference or without any eligible candidate."""
        if self.same_place is None or self.revisit is None:
            return None
        correct = self.correct()
        searches: dict[int, list[tuple[int, bool]]] = {}
        for row, ok in zip(self.rows, correct, strict=True):
            tried = searches.setdefault(row.step, [])
            if row.eligible:
                tried.append((row.matched, bool(ok)))
        thresholds = sorted({m for tried in searches.values() for m, _ in tried})
        if not thresholds:
            return None
        revisits = sum(bool(self.revisit[step]) for step in searches)
        points = []
        for m in thresholds:
            accepted = correct_accepted = recalled = 0
            for step, tried in searches.items():
                first = next((ok for matched, ok in tried if matched >= m), None)
                if first is None:
                    continue
                accepted += 1
                correct_accepted += first
                recalled += first and bool(self.revisit[step])
            points.append(
                {
                    "min_matches": m,
                    "accepted": accepted,
                    "precision": correct_accepted / accepted if accepted else None,
                    "recall": recalled / revisits if revisits else None,
                }
            )
        return {
            "threshold": "closure_min_matches",
            "operating_point": self.min_matches,
            "searches": len(searches),
            "searches_at_revisits": revisits,
            "points": points,
        }

    def write_png(self, path: Path, title: str) -> Path | None:
        """Write ``pr.png``: precision against recall, the operating point marked; ``None``
        (nothing written) without a curve."""
        curve = self.pr_curve()
        if curve is None:
            return None
        pts = [p for p in curve["points"] if p["precision"] is not None]
        recall = [p["recall"] or 0.0 for p in pts]
        precision = [p["precision"] for p in pts]
        fig = Figure(figsize=(5.5, 4.5), dpi=100.0, layout="constrained")
        ax = fig.add_subplot()
        ax.plot(recall, precision, "-o", markersize=3, color="tab:blue", label="min matches varies")
        at = [p for p in pts if p["min_matches"] >= curve["operating_point"]][:1]
        if at:
            ax.plot(
                [at[0]["recall"] or 0.0],
                [at[0]["precision"]],
                "*",
                markersize=14,
                color="tab:red",
                label=f"operating point (min matches {curve['operating_point']})",
            )
        ax.set_xlabel(f"recall (of {curve['searches_at_revisits']} searches at revisits)")
        ax.set_ylabel("precision")
        ax.set_xlim(0.0, max(1e-3, max(recall, default=0.0)) * 1.1)
        ax.set_ylim(min(0.5, min(precision, default=1.0)) - 0.02, 1.02)
        ax.set_title(title, fontsize="medium")
        ax.grid(True, linewidth=0.3)
        ax.legend(loc="lower left", fontsize="small")
        return save_figure(fig, path)
