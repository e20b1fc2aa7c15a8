"""The ground-truth evaluator: the learner's events against the true poses (the measures of
``docs/learning.md``).

It sits on the simulator side: it records the true pose at which each view of the flow was
read and the learner's signals (which carry steps and ids, never poses), and measures
loop-closure and merge precision, localisation accuracy, and the spread of neighbourhoods.
It also answers the supervisor's oracle. Nothing it knows flows back to the learner except
the oracle's yes or no.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from viewatlas.core.geometry import angle_between, same_place, wrap_angle
from viewatlas.learning.events import Localised, LoopClosed, NeighbourhoodsMerged, ViewAdded
from viewatlas.learning.learner import Learner
from viewatlas.world.events import ViewSensed
from viewatlas.world.pose import Pose


@dataclass(frozen=True)
class Thresholds:
    """When two true poses are "the same place": within ``distance`` world units and
    ``heading`` radians."""

    distance: float
    heading: float

    @classmethod
    def for_world(
        cls, size: float, fraction: float = 0.06, heading_deg: float = 15.0
    ) -> Thresholds:
        """The same place: within 0.06 L and 15 degrees (``docs/learning.md``)."""
        return cls(fraction * size, math.radians(heading_deg))


@dataclass(kw_only=True)
class EventJudge:
    """Judges the learner's loop closures and merges by the reference poses of the flow.

    It keeps, from the learner's signals, the step at which each RV was read and the RVs of
    each neighbourhood. Subclasses say when two steps show the same place (:meth:`same_place`)
    and when two sets of RVs meet (:meth:`sets_meet`): the simulator's true poses, or a
    recorded log's reference trajectory.
    """

    rv_step: dict[int, int] = field(default_factory=dict)
    members: dict[int, list[int]] = field(default_factory=dict)
    closures: list[tuple[int, int, bool]] = field(default_factory=list)
    merges: list[tuple[int, int, bool]] = field(default_factory=list)

    def same_place(self, step_a: int, step_b: int) -> bool:
        """Whether the reference poses at two steps of the flow show the same place."""
        raise NotImplementedError

    def sets_meet(self, a: list[int], b: list[int]) -> bool:
        """Whether an RV of ``a`` and one of ``b`` show the same place."""
        raise NotImplementedError

    def connect(self, learner: Learner) -> None:
        """Listen to the learner's signals."""
        learner.view_added.connect(self._on_view_added)
        learner.loop_closed.connect(self._on_loop_closed)
        learner.neighbourhoods_merged.connect(self._on_merged)
        learner.localised.connect(self._on_localised)

    def _on_view_added(self, event: ViewAdded) -> None:
        self.rv_step[event.view] = event.step
        self.members.setdefault(event.neighbourhood, []).append(event.view)

    def _on_loop_closed(self, event: LoopClosed) -> None:
        correct = self.same_place(event.step, self.rv_step[event.view])
        self.closures.append((event.step, event.view, correct))

    def _on_merged(self, event: NeighbourhoodsMerged) -> None:
        kept = self.members.get(event.kept, [])
        removed = self.members.pop(event.removed, [])
        correct = self.sets_meet(kept, removed)
        self.merges.append((event.kept, event.removed, correct))
        self.members[event.kept] = kept + removed

    def adopt(self, learner: Learner) -> None:
        """Take the RVs and neighbourhoods of a learner restored from a model file."""
        atlas = learner.atlas
        for n in atlas:
            self.members[n.id] = list(n.views)
            for vid in n.views:
                self.rv_step[vid] = atlas.views.step_of(vid)

    def _on_localised(self, event: Localised) -> None:
        """Subclasses that measure localisation override this."""


@dataclass
class GroundTruth(EventJudge):
    """Records the flow's true poses and judges the learner's events by them."""

    thresholds: Thresholds
    size: float
    poses: dict[int, Pose] = field(default_factory=dict)
    localisations: list[tuple[int, int | None, bool]] = field(default_factory=list)
    measuring_localisation: bool = False
    oracle_calls: int = 0

    # -- recording --------------------------------------------------------------------

    def on_view_sensed(self, event: ViewSensed) -> None:
        """Record the true pose of the view read at ``event.step``."""
        self.poses[event.step] = event.pose

    def _on_localised(self, event: Localised) -> None:
        if not self.measuring_localisation:
            return
        correct = event.view is not None and self.same_place(event.step, self.rv_step[event.view])
        self.localisations.append((event.step, event.view, correct))

    # -- judging ----------------------------------------------------------------------

    def same_place(self, step_a: int, step_b: int) -> bool:
        """Whether the true poses at two steps of the flow are within the thresholds."""
        a, b = self.poses[step_a], self.poses[step_b]
        return (
            a.distance_to(b) <= self.thresholds.distance
            and abs(wrap_angle(a.heading - b.heading)) <= self.thresholds.heading
        )

    def oracle(self, step_a: int, step_b: int) -> bool:
        """The supervisor's answer for the loop-closure filter; counts the calls."""
        self.oracle_calls += 1
        return self.same_place(step_a, step_b)

    def _array(self, views: list[int]) -> NDArray[np.float64]:
        return np.array([self.poses[self.rv_step[v]].as_array() for v in views])

    def sets_meet(self, a: list[int], b: list[int]) -> bool:
        if not a or not b:
            return False
        near = same_place(
            self._array(a), self._array(b), self.thresholds.distance, self.thresholds.heading
        )
        return bool(near.any())

    def spreads(self, learner: Learner) -> tuple[list[float], list[float]]:
        """Per active neighbourhood: the largest distance between two of its RVs' true
        positions (as a fraction of the world size) and the spread of their headings (deg)."""
        distances, headings = [], []
        for n in learner.atlas:
            p = self._array(n.views)
            d = np.hypot(p[:, None, 0] - p[None, :, 0], p[:, None, 1] - p[None, :, 1])
            distances.append(float(d.max()) / self.size)
            h = p[:, 2]
            dh = angle_between(h[:, None], h[None, :])
            headings.append(math.degrees(float(dh.max())))
        return distances, headings

    def rv_poses(self, learner: Learner) -> tuple[NDArray[np.float64], NDArray[np.int64]]:
        """The true pose of every RV (rows x, y, heading) and its neighbourhood."""
        atlas = learner.atlas
        ids = list(range(len(atlas.views)))
        return self._array(ids), np.asarray(atlas.views.owner, dtype=np.int64)

    def report(self, learner: Learner) -> dict[str, Any]:
        """The ground-truth measures of the run so far."""
        closures = [c for _, _, c in self.closures]
        merges = [c for _, _, c in self.merges]
        located = [c for _, _, c in self.localisations]
        unknown = sum(1 for _, v, _ in self.localisations if v is None)
        distances, headings = self.spreads(learner)
        return {
            "loop_closures": len(closures),
            "loop_closure_precision": _share(closures),
            "merges": len(merges),
            "merge_precision": _share(merges),
            "localization_accuracy": _share(located),
            "localization_steps": len(located),
            "localization_unknown": unknown,
            "neighbourhood_spread_p90": _p90(distances),
            "neighbourhood_heading_spread_p90_deg": _p90(headings),
            "views_per_neighbourhood": len(learner.atlas.views) / max(1, len(learner.atlas)),
            "thresholds": {
                "distance": self.thresholds.distance,
                "heading_deg": math.degrees(self.thresholds.heading),
            },
        }

    # -- persistence (ids, steps and booleans only: no pose) --------------------------

    def state(self) -> dict[str, Any]:
        """What must survive a resume: the judged events (no pose)."""
        return {
            "closures": [list(c) for c in self.closures],
            "merges": [list(m) for m in self.merges],
            "oracle_calls": self.oracle_calls,
        }

    def load_state(self, state: Mapping[str, Any]) -> None:
        """Restore :meth:`state`."""
        self.closures = [(int(a), int(b), bool(c)) for a, b, c in state["closures"]]
        self.merges = [(int(a), int(b), bool(c)) for a, b, c in state["merges"]]
        self.oracle_calls = int(state["oracle_calls"])


def _share(values: list[bool]) -> float | None:
    return None if not values else sum(values) / len(values)


def _p90(values: list[float]) -> float | None:
    return None if not values else float(np.percentile(values, 90))
