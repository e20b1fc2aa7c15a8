"""Payloads of the simulator's signals. Receivers must not change them."""

from __future__ import annotations

from dataclasses import dataclass

from viewatlas.core.contracts import Command, View
from viewatlas.world.pose import Pose


@dataclass(frozen=True, slots=True)
class StepDone:
    """The simulator executed one command.

    Attributes:
        step: the index of this step (0 for the first command).
        requested: the command the driver asked for.
        executed: the command actually executed: the move is shortened to stop before contact
            when the requested one would collide.
        shortened: whether the move was shortened.
        before: the true pose before the command.
        pose: the true pose after it.
    """

    step: int
    requested: Command
    executed: Command
    shortened: bool
    before: Pose
    pose: Pose


@dataclass(frozen=True, slots=True, eq=False)
class ViewSensed:
    """The sensor produced a view at the true pose ``pose`` after ``step`` commands."""

    step: int
    pose: Pose
    view: View
