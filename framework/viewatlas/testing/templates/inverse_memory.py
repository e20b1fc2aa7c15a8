"""``example-memory``: a viewatlas inverse memory (TR), as ``viewatlas new-plugin inverse_memory``
writes it.

It learns nothing: the command between two views comes from their geometry. Singular points
of one symbol, as points in the robot frame, are matched (each the other's nearest, within one
command of motion), and the rigid motion that carries the first view's points onto the
second's is fitted in closed form (2D Procrustes); then the points are matched again under
that motion, ``rounds`` times. A turn ``t`` then a move ``m`` carry a
point ``p`` to ``R(-t) p - (m, 0)``, so the fit's rotation gives the turn and its translation the
move. The second view is reachable when the command is inside the limits (within
``limit_tolerance``) and the fit predicts the matched bearings within ``max_residual_deg``.
Replace ``train`` and ``estimate`` with your own memory; ``viewatlas check-plugin
example-memory`` says what the contract still needs.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Annotated, Any

import numpy as np
from numpy.typing import NDArray

from viewatlas.core.contracts import (
    BEARING,
    RANGE,
    Code,
    Command,
    CommandPair,
    ComponentContext,
    Reachability,
)
from viewatlas.core.geometry import wrap_angle
from viewatlas.core.hookspecs import hookimpl
from viewatlas.core.registry import Registry
from viewatlas.core.validation import NonNegative, PositiveOption, integer


@dataclass(frozen=True)
class ExampleMemoryOptions:
    """The options of ``example-memory`` (the ``[inverse_memory]`` table of a config).

    Attributes:
        rounds: how many times points are matched and the motion fitted.
        min_matches: the fewest matched points that give an estimate.
        limit_tolerance: how far beyond the command limits (a fraction) TR still accepts.
        max_residual_deg: TR's largest RMS error of the predicted bearings, degrees.
    """

    rounds: Annotated[int, integer(1, 20)] = 3
    min_matches: Annotated[int, integer(2)] = 3
    limit_tolerance: NonNegative = 0.1
    max_residual_deg: PositiveOption = 1.0


Fit = tuple[Command, float, int]
"""An estimated command, its RMS bearing residual (radians) and the number of matches."""


class ExampleMemory:
    """A geometric inverse model; see the module's docstring."""

    Options = ExampleMemoryOptions
    capabilities = ("deterministic",)

    def __init__(self, options: ExampleMemoryOptions, context: ComponentContext) -> None:
        self.options = options
        self.limits = context.limits

    def train(self, pairs: Sequence[CommandPair]) -> None:
        """Nothing to learn: the geometry gives the command."""

    def _matches(
        self, p: NDArray[np.float64], q: NDArray[np.float64], same: NDArray[np.bool_], tol: float
    ) -> tuple[NDArray[np.intp], NDArray[np.intp]]:
        """The positions in ``p`` and ``q`` of mutually nearest points of one symbol, within
        ``tol`` (plus that fraction of the range)."""
        gap = np.hypot(*(q[None, :, :] - p[:, None, :]).transpose(2, 0, 1))
        reach = tol * (self.limits.max_move + np.hypot(p[:, 0], p[:, 1]) * self.limits.max_turn)
        gap = np.where(same & (gap <= reach[:, None]), gap, np.inf)
        if gap.size == 0:
            return np.empty(0, np.intp), np.empty(0, np.intp)
        j = np.argmin(gap, axis=1)
        i = np.arange(len(p))
        keep = np.isfinite(gap[i, j]) & (np.argmin(gap, axis=0)[j] == i)
        return i[keep], j[keep]

    def _fit(self, a: Code, b: Code) -> Fit | None:
        """Match, fit, and match again with the fitted motion, ``rounds`` times."""
        p_all, q_all = _points(a), _points(b)
        same = np.array(list(a.symbols))[:, None] == np.array(list(b.symbols))[None, :]
        angle, shift = 0.0, np.zeros(2)
        fit: Fit | None = None
        for k in range(self.options.rounds):
            # The first round allows a whole command of motion, the later ones a quarter.
            moved = p_all @ _rotation(angle).T + shift
            i, j = self._matches(moved, q_all, same, 1.0 if k == 0 else 0.25)
            if i.size < self.options.min_matches:
                return fit
            p, q = p_all[i], q_all[j]
            pc, qc = p - p.mean(axis=0), q - q.mean(axis=0)
            angle = math.atan2(
                float(np.sum(pc[:, 0] * qc[:, 1] - pc[:, 1] * qc[:, 0])),
                float(np.sum(pc[:, 0] * qc[:, 0] + pc[:, 1] * qc[:, 1])),
            )
            shift = q.mean(axis=0) - _rotation(angle) @ p.mean(axis=0)
            predicted = p @ _rotation(angle).T + shift
            error = wrap_angle(
                np.arctan2(predicted[:, 1], predicted[:, 0]) - np.arctan2(q[:, 1], q[:, 0])
            )
            residual = math.sqrt(float(np.mean(np.square(error))))
            fit = Command(-angle, -float(shift[0])), residual, int(i.size)
        return fit

    def estimate(self, a: Code, b: Code) -> Command | None:
        """The command estimated to turn view ``a`` into view ``b``, or ``None`` when too few
        points match."""
        fit = self._fit(a, b)
        return None if fit is None else fit[0]

    def reachable(self, a: Code, b: Code) -> Reachability:
        """Whether one command inside the limits turns ``a``'s view into ``b``'s."""
        fit = self._fit(a, b)
        if fit is None:
            return Reachability(False, None)
        command, residual, matched = fit
        slack = 1.0 + self.options.limit_tolerance
        inside = (
            abs(command.turn) < self.limits.max_turn * slack
            and -self.options.limit_tolerance * self.limits.max_move
            <= command.move
            < self.limits.max_move * slack
        )
        fits = residual <= math.radians(self.options.max_residual_deg)
        return Reachability(bool(inside and fits), command, residual, matched)

    def state(self) -> dict[str, Any]:
        """What was learnt: nothing."""
        return {}

    def load_state(self, state: Mapping[str, Any]) -> None:
        """Restore what :meth:`state` returned: nothing."""


def _rotation(angle: float) -> NDArray[np.float64]:
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, -s], [s, c]])


def _points(code: Code) -> NDArray[np.float64]:
    """The singular points of ``code`` as points ``x, y`` in the robot frame."""
    bearing = code.descriptors[:, BEARING].astype(np.float64)
    r = code.descriptors[:, RANGE].astype(np.float64)
    return np.column_stack([r * np.cos(bearing), r * np.sin(bearing)])


@hookimpl
def viewatlas_register_inverse_memory(registry: Registry) -> None:
    """Register ``example-memory``."""
    registry.add(
        "example-memory",
        ExampleMemory,
        options=ExampleMemoryOptions,
        summary="the rigid motion between matched singular points, in closed form",
        capabilities=ExampleMemory.capabilities,
    )
