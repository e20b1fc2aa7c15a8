"""``example-observer``: a viewatlas observer plugin, as ``viewatlas new-plugin observers``
writes it.

It follows a run's ``view_sensed`` signal and, when the run closes, writes
``example-observer.csv`` into the run's folder: one line per view, its step, the true pose and
the mean of its returned ranges. An observer only observes: it never moves the robot, and draws
no random number from the session. Replace ``_on_view`` and ``close`` with your own;
``viewatlas check-plugin example-observer`` says what the contract still needs.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import numpy as np

from viewatlas.core.atomic import write_text
from viewatlas.core.hookspecs import hookimpl
from viewatlas.core.registry import Registry
from viewatlas.core.validation import integer
from viewatlas.world.events import ViewSensed

if TYPE_CHECKING:
    from viewatlas.runs.session import Session


@dataclass(frozen=True)
class ExampleObserverOptions:
    """The options of ``example-observer`` (its table ``[observers.example-observer]``).

    Attributes:
        every: write one line every this many views.
    """

    every: Annotated[int, integer(1)] = 1


class ExampleObserver:
    """Writes a line per view; see the module's docstring."""

    Options = ExampleObserverOptions
    capabilities = ()

    def __init__(self, options: ExampleObserverOptions, session: Session) -> None:
        self.options = options
        self.lines = ["step,x,y,heading,mean_range"]

    def connect(self, session: Session) -> None:
        """Follow the session's views (called once, before the first step)."""
        session.view_sensed.connect(self._on_view)

    def _on_view(self, event: ViewSensed) -> None:
        if event.step % self.options.every:
            return
        hits = event.view.ranges[event.view.returns]
        mean = float(np.mean(hits)) if hits.size else float("nan")
        pose = event.pose
        self.lines.append(f"{event.step},{pose.x:.6g},{pose.y:.6g},{pose.heading:.6g},{mean:.6g}")

    def close(self, out_dir: Path) -> list[Path]:
        """Write ``example-observer.csv`` into ``out_dir`` (atomically); return its path."""
        return [write_text(out_dir / "example-observer.csv", "\n".join(self.lines) + "\n")]


@hookimpl
def viewatlas_register_observers(registry: Registry) -> None:
    """Register ``example-observer``."""
    registry.add(
        "example-observer",
        ExampleObserver,
        options=ExampleObserverOptions,
        summary="a CSV line per view: step, true pose, mean range",
        capabilities=ExampleObserver.capabilities,
    )
