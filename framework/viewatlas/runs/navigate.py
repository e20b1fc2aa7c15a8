"""``viewatlas navigate``: trials of navigation with a learnt model, judged by the simulator.

For each trial the supervisor picks a start RV and a goal (another RV, or a named region),
places the robot near the start RV's true pose (a small random offset) and lets the
:class:`~viewatlas.learning.navigation.Navigator` drive with views only, within a step budget
of three times the command count of the route from the start RV. A trial succeeds when the
robot's true pose ends within 0.06 L and 15 degrees of a goal RV's true pose. SPL weights each
success by the shortest collision-free path length over the path driven (``docs/navigation.md``).
"""

from __future__ import annotations

import math
import time
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray
from tqdm import tqdm

from viewatlas.core.config import load_config
from viewatlas.core.contracts import Command, LoopFilterContext
from viewatlas.core.errors import ConfigError, UserError
from viewatlas.core.geometry import angle_between, wrap_angle
from viewatlas.core.seeding import rng_for
from viewatlas.drawing import routes_figure, save_figure
from viewatlas.learning.geography import GTModel, gt_model
from viewatlas.learning.learner import LearnerOptions
from viewatlas.learning.model import CORRUPT_CONTENT, Model, ModelError, load_model
from viewatlas.learning.navigation import Navigator, NavigatorOptions
from viewatlas.runs.job import Job, Stage
from viewatlas.runs.learn import build_components
from viewatlas.runs.runinfo import world_record
from viewatlas.runs.session import Session
from viewatlas.truth.evaluation import Thresholds
from viewatlas.truth.geodesic import FreeSpace
from viewatlas.truth.supervisor import model_config, model_world, require_simulated, rv_poses
from viewatlas.world.pose import Pose

BUDGET_FACTOR = 3
"""A trial may take this many times the command count of the route from its start RV."""

OFFSET_FRACTION = 0.01
"""The start pose is at most this fraction of the workspace size from the start RV's pose."""

OFFSET_DEG = 2.0
"""... and at most this many degrees off its heading."""

MAX_DRAWS = 100
"""Draws of a start and a goal a trial may take to find a pair G connects."""

DRAWN_TRIALS = 12
"""How many trials ``routes.png`` draws."""

CAUSES = {
    "reached": "the robot arrived at the goal",
    "no-route": "G has no route from the start to the goal",
    "arrived-elsewhere": "the navigator said it had arrived, away from the goal (an arrival "
    "its views did not confirm)",
    "lost": "the budget ran out while the navigator had lost track for most of the steps",
    "drifted": "the budget ran out while the navigator was tracking: the replayed commands "
    "drifted off the route or made no progress",
}
"""The causes a trial ends with, for ``report.json``'s ``causes``."""


def cause_of(success: bool, route: int | None, arrived: bool, steps: int, lost: int) -> str:
    """Why a trial ended as it did: one of :data:`CAUSES`."""
    if success:
        return "reached"
    if route is None:
        return "no-route"
    if arrived:
        return "arrived-elsewhere"
    return "lost" if 2 * lost > steps else "drifted"


@dataclass(frozen=True)
class Trial:
    """One navigation trial, as the simulator saw it."""

    start_view: int
    goal: str
    success: bool
    steps: int
    budget: int
    route_commands: int | None
    path_length: float
    shortest_length: float
    final_distance: float
    final_heading_deg: float
    replans: int
    lost_steps: int
    stuck_steps: int
    cause: str = "reached"
    """Why the trial ended as it did (:data:`CAUSES`)."""


class NavigationRun(Job):
    """``viewatlas navigate``: trials with a model file.

    Args:
        model_path: a model file or a run folder holding one.
        out_dir: where ``report.json``, ``routes.png`` and the run records go.
        trials: how many trials.
        seed: the seed of the trials (default: the model's).
        navigation: the ``[navigation]`` table (default: the embedded defaults); navigating
            is not part of learning, so its options come from the navigate run, not the model.
        progress: show a progress bar.
        command: the command line, recorded in ``run.json``.

    Raises:
        ModelError: the model file is missing, corrupt or of another version.
        GeographyError: the model's atlas is empty.
    """

    def __init__(
        self,
        model_path: Path,
        out_dir: Path,
        *,
        trials: int = 100,
        seed: int | None = None,
        navigation: Mapping[str, Any] | None = None,
        progress: bool = True,
        command: Sequence[str] = (),
    ) -> None:
        if trials <= 0:
            raise UserError(f"--trials must be a positive number, not {trials}.")
        self.model: Model = load_model(model_path)
        require_simulated(self.model, "navigate")
        config = model_config(self.model).with_values({"observers.use": []}, "navigate")
        if seed is not None:
            config = config.with_values({"seed": seed}, "--seed")
        super().__init__(config, out_dir, progress=progress, command=command)
        self.trials = trials
        self.world = model_world(self.model)
        self.session = Session(config, self.host, self.world)
        components = build_components(config, self.host, self.session.limits, None)
        self.components = components
        try:
            components.memory.load_state(self.model.memory)
            options = LearnerOptions(**config.data["learner"])
        except CORRUPT_CONTENT as exc:
            raise ModelError(f"the model's memory or learner options are corrupt: {exc}.") from None
        self.learner = components.make_learner(options)
        try:
            self.learner.load_state(self.model.learner)
        except CORRUPT_CONTENT as exc:
            raise ModelError(f"the model's atlas is incomplete or corrupt: {exc}.") from None
        self.gt: GTModel = gt_model(self.model, self.learner.atlas)
        table = dict(navigation or load_config().data["navigation"])
        self.navigation = table
        filters = [
            self.host.build(
                "loop_filters",
                name,
                config.plugin_table("loop_filters", name),
                LoopFilterContext(self.session.limits, rng_for(config.seed, "navigate", name)),
            )
            for name in table["localisation_filters"]
        ]
        try:
            following = NavigatorOptions(
                **{k: v for k, v in table.items() if k != "localisation_filters"}
            )
        except (TypeError, ValueError) as exc:
            raise ConfigError(f"the [navigation] table is invalid: {exc}.") from None
        self.navigator = Navigator(self.learner, self.gt, self.session.limits, following, filters)
        self.poses = rv_poses(self.model, self.learner.atlas, self.world)
        self.thresholds = Thresholds.for_world(self.world.size)
        self.free_space = FreeSpace(self.world, self.session.scene)
        self.results: list[Trial] = []
        self.paths: list[NDArray[np.float64]] = []
        self.goal_poses: list[NDArray[np.float64]] = []
        self.seconds = 0.0
        """Wall-clock seconds of every trial (the navigation stage)."""
        self.unreachable_draws = 0

    # -- trials -----------------------------------------------------------------------

    def _start_pose(self, view: int, rng: np.random.Generator) -> Pose:
        x, y, heading = self.poses[view]
        simulator = self.session.simulator
        for _ in range(20):
            r = OFFSET_FRACTION * self.world.size * math.sqrt(rng.uniform())
            a = rng.uniform(-math.pi, math.pi)
            turn = math.radians(rng.uniform(-OFFSET_DEG, OFFSET_DEG))
            pose = Pose(x + r * math.cos(a), y + r * math.sin(a), wrap_angle(heading + turn))
            if not simulator.collides(pose):
                return pose
        return Pose(x, y, heading)

    def _goal(self, start: int, rng: np.random.Generator) -> tuple[str, frozenset[int]]:
        named = self.gt.geography.named
        if named and rng.uniform() < 0.5:
            region = named[int(rng.integers(len(named)))]
            return region.name, self.gt.resolve(region.name)
        count = len(self.learner.atlas.views)
        goal = int(rng.integers(count - 1))
        goal += goal >= start
        return f"v{goal}", frozenset({goal})

    def _at_goal(self, pose: Pose, goal: frozenset[int]) -> tuple[bool, float, float]:
        g = self.poses[sorted(goal)]
        d = np.hypot(g[:, 0] - pose.x, g[:, 1] - pose.y)
        dh = angle_between(g[:, 2], pose.heading)
        ok = (d <= self.thresholds.distance) & (dh <= self.thresholds.heading)
        best = int(np.argmin(d / self.thresholds.distance + dh / self.thresholds.heading))
        return bool(ok.any()), float(d[best]), math.degrees(float(dh[best]))

    def trial(self, rng: np.random.Generator) -> Trial:
        """Run one trial."""
        count = len(self.learner.atlas.views)
        if count < 2:
            raise UserError("the model has fewer than two RVs: there is nowhere to navigate.")
        # Draw until the start is outside the goal and G has a route from it to the goal: an
        # RV no transition leads to (the first views of a drive, say) is no test of navigation.
        for _ in range(MAX_DRAWS):
            start = int(rng.integers(count))
            name, goal = self._goal(start, rng)
            if start in goal:
                continue
            planned = self.gt.route_views([start], goal)
            if planned is not None:
                break
            self.unreachable_draws += 1
        route_commands = None if planned is None else int(planned.cost)
        budget = BUDGET_FACTOR * max(1, route_commands or 0)
        session, navigator, limits = self.session, self.navigator, self.session.limits
        pose = self._start_pose(start, rng)
        session.simulator.reset(pose)
        view = session.sense()
        navigator.start(view, goal)
        path = [session.pose.as_array()]
        length = 0.0
        steps = stuck = 0
        while steps < budget and not navigator.arrived:
            command = navigator.next_command()
            if command is None:
                # Lost, or no estimate toward the route: look around (turn in place, creep)
                # and try again, as a robot would.
                stuck += 1
                command = Command(
                    float(rng.uniform(-0.9, 0.9)) * limits.max_turn, 0.3 * limits.max_move
                )
            done, view = session.step(command)
            navigator.observe(done.executed, view)
            length += done.executed.move
            path.append(session.pose.as_array())
            steps += 1
        final = session.pose
        success, distance, heading = self._at_goal(final, goal)
        shortest = self.free_space.shortest((pose.x, pose.y), self.poses[sorted(goal)][:, :2])
        self.paths.append(np.asarray(path))
        self.goal_poses.append(self.poses[sorted(goal)])
        return Trial(
            start_view=start,
            goal=name,
            success=success,
            steps=steps,
            budget=budget,
            route_commands=route_commands,
            path_length=length,
            shortest_length=shortest,
            final_distance=distance,
            final_heading_deg=heading,
            replans=navigator.replans,
            lost_steps=navigator.lost_steps,
            stuck_steps=stuck,
            cause=cause_of(success, route_commands, navigator.arrived, steps, navigator.lost_steps),
        )

    def run_trials(self) -> list[Trial]:
        """Every trial, in order; one random stream drives them all."""
        rng = rng_for(self.config.seed, "navigate")
        started = time.perf_counter()
        with tqdm(
            total=self.trials, unit="trial", desc="navigating", disable=not self.progress
        ) as bar:
            for _ in range(self.trials):
                self.results.append(self.trial(rng))
                bar.update(1)
                bar.set_postfix(success=sum(t.success for t in self.results))
        self.seconds = time.perf_counter() - started
        return self.results

    # -- outputs ----------------------------------------------------------------------

    def report(self) -> dict[str, Any]:
        """``report.json``: the success rate, SPL and steps, and every trial."""
        results = self.results
        successes = sum(t.success for t in results)
        steps = sum(t.steps for t in results)
        spl = [
            (t.shortest_length / max(t.path_length, t.shortest_length))
            if t.success and math.isfinite(t.shortest_length) and t.shortest_length > 0
            else float(t.success)
            for t in results
        ]
        return {
            "world": self.world.name,
            "seed": self.config.seed,
            "trials": len(results),
            "successes": successes,
            "success_rate": successes / len(results) if results else None,
            "spl": float(np.mean(spl)) if results else None,
            "mean_steps": float(np.mean([t.steps for t in results])) if results else None,
            "no_route": sum(t.route_commands is None for t in results),
            "unreachable_draws": self.unreachable_draws,
            "thresholds": {
                "distance": self.thresholds.distance,
                "heading_deg": math.degrees(self.thresholds.heading),
            },
            "budget_factor": BUDGET_FACTOR,
            "spl_reference": (
                "the shortest collision-free path of the robot's disc from the start position to "
                "the nearest position of a goal RV, on the visibility graph of the world's free "
                "space (truth/geodesic.py)"
            ),
            "causes": {c: sum(t.cause == c for t in results) for c in CAUSES},
            "navigation": self.navigation,
            "seconds": self.seconds,
            "steps": steps,
            "steps_per_second": steps / self.seconds if self.seconds > 0 else None,
            "trials_detail": [asdict(t) for t in results],
        }

    def stages(self) -> list[Stage]:
        """Navigation (every trial), then images."""
        return [("navigation", self.navigate), ("images", self.draw)]

    def navigate(self) -> None:
        """Stage "navigation": run every trial."""
        self.run_trials()

    def draw(self) -> list[Path]:
        """Stage "images": ``routes.png``, the first trials' paths and goals."""
        drawn = min(DRAWN_TRIALS, len(self.results))
        successes = sum(t.success for t in self.results)
        rate = successes / len(self.results) if self.results else float("nan")
        fig = routes_figure(
            self.world,
            self.paths[:drawn],
            self.goal_poses[:drawn],
            [t.success for t in self.results[:drawn]],
            labels=[
                f"{t.cause} in {t.steps} steps" if t.success else f"failed, {t.cause}"
                for t in self.results[:drawn]
            ],
            title=(
                f"{self.world.name}: {drawn} of {len(self.results)} trials, success rate {rate:.2f}"
            ),
        )
        return [save_figure(fig, self.out_dir / "routes.png")]

    def plugins(self) -> dict[str, Any]:
        """The plugins of the model navigated with, as the model records them."""
        return dict(self.model.plugins)

    def ran_on(self) -> dict[str, Any]:
        """The model's world, for ``run.json``."""
        return world_record(self.world)
