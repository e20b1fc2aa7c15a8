"""Test doubles of exact, known behaviour for the learner's logic (paper, Fig. 2).

A view is a place letter and a position along a corridor; THC calls a change of letter heavy;
TR reaches a view from an RV of the same place up to 1.5 positions ahead. With them, every
neighbourhood, exit, loop closure and merge of a flow can be worked out by hand
(``tests/test_learner.py``, ``tests/test_closures.py``, ``tests/test_learner_closures.py``).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from viewatlas.core.contracts import Candidates, Code, Command, HeavyChange, Reachability, View


def view(place: int, position: float) -> View:
    """A synthetic view: the place's letter and the position along it."""
    return View(np.array([float(place), position]), np.array([-0.5, 0.5]), 100.0)


class PlaceEncoder:
    """A view's code: its place letter three times, its position in the range column."""

    def encode(self, v: View) -> Code:
        place, position = int(v.ranges[0]), float(v.ranges[1])
        descriptors = np.array([[0.0, position]] * 3, dtype=np.float32)
        return Code(chr(65 + place) * 3, descriptors, fov=1.0, max_range=100.0)


class LetterChange:
    """THC: a change of letter is heavy."""

    def compare(self, a: Code, b: Code) -> HeavyChange:
        heavy = a.symbols != b.symbols
        return HeavyChange(heavy, float(heavy), (("replace", 0, 0),) if heavy else ())

    def compare_many(self, a: Code, others: Sequence[Code]) -> list[HeavyChange]:
        return [self.compare(a, b) for b in others]


class AheadMemory:
    """TR: the same place, up to 1.5 positions ahead, matching 3 points."""

    def train(self, pairs: Sequence[Any]) -> None:
        pass

    def estimate(self, a: Code, b: Code) -> Command | None:
        return Command(0.0, float(b.ranges[0] - a.ranges[0]))

    def reachable(self, a: Code, b: Code) -> Reachability:
        command = self.estimate(a, b)
        assert command is not None
        ok = a.symbols == b.symbols and 0.0 <= command.move <= 1.5
        return Reachability(ok, command, 0.0, 3)

    def state(self) -> dict[str, Any]:
        return {}

    def load_state(self, state: Any) -> None:
        pass


class DropFirst:
    """A loop filter that rejects every candidate during the first ``n`` searches."""

    def __init__(self, n: int) -> None:
        self.n = n

    def select(self, current: Code, current_step: int, candidates: Candidates) -> Any:
        self.n -= 1
        if self.n >= 0:
            return np.empty(0, dtype=np.intp)
        return np.arange(len(candidates), dtype=np.intp)
