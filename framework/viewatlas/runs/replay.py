"""``viewatlas replay``: learn an atlas from a recorded laser log, judged by its reference poses.

The same learner as ``viewatlas learn`` gets the log's flow: one view per scan, and between
two scans the command the odometry gives. Nothing else crosses: the reference pose of each
scan (the SLAM-corrected pose of a CARMEN log, a ground-truth topic of a bag) goes to the
:class:`ReplayTruth` only.

**Commands.** The odometry increment ``(dx, dy, dtheta)`` between two scans, in the earlier
scan's frame, becomes the paper's command: ``turn = dtheta`` and ``move`` = the displacement's
component along the new heading. What lies across it is dropped: on Intel, under 0.33 m in 99 %
of the increments; on Freiburg 079, under 7 mm. The command limits of the inverse memory
are the log's own: ``recorded.limit_quantile`` of its turns and moves, times
``recorded.limit_margin``.

**Stages.** (1) read the log; (2) train the inverse memory on the log's own consecutive pairs
(every ``recorded.held_out_every``-th one held out to measure it); (3) learn VIEWS and ATLAS
over the flow; (4) write the model, the statistics, ``replay.png`` and ``report.json``.

**Checkpoints.** As ``learn`` does, a replay writes ``checkpoint.json`` (a model with the
statistics and the judged events so far) at the end of training and then every
``recorded.checkpoint_scans`` scans (or :data:`~viewatlas.runs.learn.CHECKPOINT_SECONDS`), and
renames the last one onto ``model.json`` when everything else is written.
``viewatlas replay LOG --resume DIR`` continues a killed replay from its checkpoint: the log
is read and encoded again (both are deterministic), the memory is restored rather than
trained, and the scans after the checkpoint are learnt, to the outputs of an uninterrupted
replay.

**Reference.** The poses come from a ``--reference`` file (:mod:`viewatlas.truth.reference`) if
one is given, else from the log's scans. Without any (a bag without a reference topic), the run
learns and writes everything but the ground-truth figures, which ``report.json`` gives as
``null`` beside ``"reference": null``, and ``replay.png`` draws the dead-reckoned odometry. A
scan without a pose in a partial reference is unknown to :class:`ReplayTruth`, never wrong.
"""

from __future__ import annotations

import math
import sys
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray
from tqdm import tqdm

from viewatlas.core.config import Config
from viewatlas.core.contracts import Command, CommandLimits, CommandPair
from viewatlas.core.errors import ConfigError, LogError
from viewatlas.core.geometry import compose, same_place
from viewatlas.drawing import (
    atlas_figure,
    range_figure,
    save_figure,
    statistics_figure,
    trajectory_figure,
)
from viewatlas.learning.atlas import Atlas
from viewatlas.learning.events import Localised, LoopClosed, NeighbourhoodsMerged
from viewatlas.learning.geography import GEOGRAPHY_KEY, Geography
from viewatlas.learning.learner import Learner, LearnerOptions
from viewatlas.learning.model import (
    CHECKPOINT_FILE,
    Model,
    ModelError,
    latest_model,
    promote_checkpoint,
    recorded_config,
    save_model,
)
from viewatlas.learning.statistics import LapStatistics
from viewatlas.runs.job import Job, Stage
from viewatlas.runs.learn import CHECKPOINT_SECONDS, build_components
from viewatlas.runs.runinfo import describe_plugins
from viewatlas.runs.training import memory_error
from viewatlas.truth.closures import ClosureLog
from viewatlas.truth.evaluation import EventJudge
from viewatlas.truth.reference import read_reference
from viewatlas.world.log_checks import beam_evidence_of, inspect_scans, print_warnings
from viewatlas.world.protocols import ReplayContext, ReplaySource, Scan

NAMED_CONFIG = "laser-logs"
"""The named config ``viewatlas replay`` starts from (``viewatlas/defaults/laser-logs.toml``)."""


def command_of(odometry: tuple[float, float, float]) -> Command:
    """The paper's command for an odometry increment ``(dx, dy, dtheta)``: turn by
    ``dtheta``, then move along the new heading by the displacement's component on it."""
    dx, dy, dtheta = odometry
    return Command(dtheta, dx * math.cos(dtheta) + dy * math.sin(dtheta))


def log_limits(
    commands: Sequence[Command],
    quantile: float,
    margin: float,
    least: CommandLimits | None = None,
) -> CommandLimits:
    """Command limits that hold a log's commands: the ``quantile`` of ``|turn|`` and
    ``|move|``, times ``margin``, and never below ``least`` (the smallest limits of a robot,
    whatever rate its log was recorded at)."""
    turns = np.abs([c.turn for c in commands]) if commands else np.zeros(1)
    moves = np.abs([c.move for c in commands]) if commands else np.zeros(1)
    turn = float(np.quantile(turns, quantile)) * margin
    move = float(np.quantile(moves, quantile)) * margin
    floor = least or CommandLimits(math.radians(0.5), 1e-3)
    return CommandLimits(max(turn, floor.max_turn), max(move, floor.max_move))


@dataclass
class ReplayTruth(EventJudge):
    """Judges the learner's events by the log's reference poses (the evaluator's side).

    A scan whose reference pose is NaN (a partial reference, or none at all) is *unknown*, never
    a wrong answer: it is no revisit and no earlier visit; a loop closure at it, or onto an RV
    read at it, is not judged (``loop_closures_unjudged``); an RV read at it takes no part in
    judging a merge, and a merge with no known RV on one side is not judged
    (``merges_unjudged``). Without a single known pose, every ground-truth figure of
    :meth:`report` is ``None``.

    Args:
        poses: the reference pose of each scan, rows ``x, y, heading`` (metres, radians); NaN
            where the scan has none.
        distance: two poses show the same place within this many metres ...
        heading: ... and this many radians.
        revisit_gap: a revisit comes at least this many scans after the earlier visit.
    """

    poses: NDArray[np.float64]
    distance: float
    heading: float
    revisit_gap: int
    recalled: dict[int, bool] = field(default_factory=dict)
    unjudged_closures: list[tuple[int, int]] = field(default_factory=list)
    unjudged_merges: list[tuple[int, int]] = field(default_factory=list)

    def __post_init__(self) -> None:
        self.known: NDArray[np.bool_] = np.all(np.isfinite(self.poses), axis=1)
        self.revisit = self._revisits()
        self._learner: Learner | None = None

    def _known_steps(self, views: list[int]) -> list[int]:
        """The steps of those of ``views`` read at a scan with a known reference pose."""
        return [s for v in views if self.known[s := self.rv_step[v]]]

    def _near(self, a: NDArray[np.float64], b: NDArray[np.float64]) -> NDArray[np.bool_]:
        """Whether each pose of ``a`` is the same place as each of ``b`` (an ``a x b`` mask)."""
        return same_place(a, b, self.distance, self.heading)

    def _revisits(self) -> NDArray[np.bool_]:
        """Per scan: whether a scan at least ``revisit_gap`` earlier shows the same place."""
        n = len(self.poses)
        revisit = np.zeros(n, dtype=np.bool_)
        if not self.known.any():
            return revisit
        for start in range(self.revisit_gap, n, 512):
            block = np.arange(start, min(n, start + 512))
            near = self._near(self.poses[block], self.poses[: block[-1] - self.revisit_gap + 1])
            earlier = np.arange(near.shape[1])[None, :] <= (block[:, None] - self.revisit_gap)
            known = self.known[None, : near.shape[1]]  # an unknown scan is no earlier visit
            revisit[block] = (near & earlier & known).any(axis=1) & self.known[block]
        return revisit

    def same_place(self, step_a: int, step_b: int) -> bool:
        """Whether the reference poses of two scans show the same place."""
        return bool(self._near(self.poses[[step_a]], self.poses[[step_b]])[0, 0])

    def sets_meet(self, a: list[int], b: list[int]) -> bool:
        """Whether an RV of ``a`` and one of ``b`` show the same place (RVs of unknown pose
        take no part)."""
        steps_a = self._known_steps(a)
        steps_b = self._known_steps(b)
        return bool(
            steps_a and steps_b and self._near(self.poses[steps_a], self.poses[steps_b]).any()
        )

    def _on_loop_closed(self, event: LoopClosed) -> None:
        super()._on_loop_closed(event)
        if not (self.known[event.step] and self.known[self.rv_step[event.view]]):
            step, view, _ = self.closures.pop()  # unknown, not wrong
            self.unjudged_closures.append((step, view))

    def _on_merged(self, event: NeighbourhoodsMerged) -> None:
        judgeable = bool(
            self._known_steps(self.members.get(event.kept, []))
            and self._known_steps(self.members.get(event.removed, []))
        )
        super()._on_merged(event)
        if not judgeable:
            kept, removed, _ = self.merges.pop()  # unknown, not wrong
            self.unjudged_merges.append((kept, removed))

    def connect(self, learner: Learner) -> None:
        """Listen to the learner's signals (revisits need its atlas)."""
        self._learner = learner
        super().connect(learner)

    def _on_localised(self, event: Localised) -> None:
        step = event.step
        if not self.revisit[step] or self._learner is None:
            return
        known = False
        if event.neighbourhood is not None:
            atlas = self._learner.atlas
            # An RV of the earlier visit: read at least revisit_gap scans before this one (the
            # RV of this very scan would show the place trivially).
            steps = [
                s
                for v in atlas.neighbourhood(event.neighbourhood).views
                if (s := atlas.views.step_of(v)) <= step - self.revisit_gap and self.known[s]
            ]
            known = bool(steps) and bool(self._near(self.poses[[step]], self.poses[steps]).any())
        self.recalled[step] = known

    def state(self) -> dict[str, Any]:
        """The judged events so far, for a checkpoint (steps, ids and verdicts: no pose)."""
        return {
            "closures": [list(c) for c in self.closures],
            "merges": [list(m) for m in self.merges],
            "recalled": [[step, known] for step, known in self.recalled.items()],
            "unjudged_closures": [list(c) for c in self.unjudged_closures],
            "unjudged_merges": [list(m) for m in self.unjudged_merges],
        }

    def load_state(self, state: Mapping[str, Any], learner: Learner) -> None:
        """Restore :meth:`state`, and the RVs and neighbourhoods of ``learner``'s atlas."""
        self.adopt(learner)
        self.closures = [(int(a), int(b), bool(c)) for a, b, c in state["closures"]]
        self.merges = [(int(a), int(b), bool(c)) for a, b, c in state["merges"]]
        self.recalled = {int(step): bool(known) for step, known in state["recalled"]}
        self.unjudged_closures = [(int(a), int(b)) for a, b in state["unjudged_closures"]]
        self.unjudged_merges = [(int(a), int(b)) for a, b in state["unjudged_merges"]]

    def extent_p90(self, atlas: Atlas) -> float | None:
        """The 0.9 quantile over the neighbourhoods of ``atlas`` of their extent: the largest
        distance between the reference positions of two of their RVs (0 for one RV; RVs of
        unknown pose take no part). ``None`` without a reference pose."""
        if not self.known.any():
            return None
        extents = []
        for n in atlas:
            steps = [s for v in n.views if self.known[s := atlas.views.step_of(v)]]
            p = self.poses[steps, :2]
            d = np.hypot(p[:, None, 0] - p[None, :, 0], p[:, None, 1] - p[None, :, 1])
            extents.append(float(d.max()) if len(steps) > 1 else 0.0)
        return float(np.quantile(extents, 0.9)) if extents else None

    def report(self) -> dict[str, Any]:
        """The measures of the replay so far: the learner's loop closures and merges, and
        the ground-truth figures (``None`` when no scan has a reference pose)."""
        closures = [c for _, _, c in self.closures]
        merges = [c for _, _, c in self.merges]
        recalled = list(self.recalled.values())
        truth = bool(self.known.any())
        return {
            "loop_closures": len(closures) + len(self.unjudged_closures),
            "loop_closures_unjudged": len(self.unjudged_closures) if truth else None,
            "loop_closures_correct": sum(closures) if truth else None,
            "loop_closure_precision": sum(closures) / len(closures) if closures else None,
            "merges": len(merges) + len(self.unjudged_merges),
            "merges_unjudged": len(self.unjudged_merges) if truth else None,
            "merge_precision": sum(merges) / len(merges) if merges else None,
            "revisits": int(self.revisit.sum()) if truth else None,
            "revisit_recall": sum(recalled) / len(recalled) if recalled else None,
            "thresholds": {
                "distance_m": self.distance,
                "heading_deg": math.degrees(self.heading),
                "revisit_gap_scans": self.revisit_gap,
            },
        }


class ReplayRun(Job):
    """One ``viewatlas replay`` run.

    Args:
        config: the resolved configuration (``replay.use`` picks the reader).
        log: the log file or bag.
        out_dir: where the outputs go.
        skip_bad: skip malformed lines or messages instead of stopping.
        reference: a reference trajectory file (:mod:`viewatlas.truth.reference`) whose poses
            replace those the log carries.
        resume: a replay's run folder (its ``checkpoint.json`` or ``model.json``, whichever
            has gone further) to continue, or ``None``. The reference file and ``skip_bad``
            of the replay resumed apply unless given again.
        progress: show progress bars.
        command: the command line, recorded in ``run.json``.
    """

    def __init__(
        self,
        config: Config,
        log: Path,
        out_dir: Path,
        *,
        skip_bad: bool = False,
        reference: Path | None = None,
        resume: Path | None = None,
        progress: bool = True,
        command: Sequence[str] = (),
    ) -> None:
        self.model: Model | None = None
        if resume is not None:
            self.model = latest_model(resume)[0]
            config = _resumed_config(self.model, log)
            # read the log as the checkpoint's replay read it
            recorded = self.model.run.get("reference")
            reference = Path(recorded) if reference is None and recorded else reference
            skip_bad = skip_bad or bool(self.model.run.get("skip_bad"))
        super().__init__(config, out_dir, progress=progress, command=command)
        self.log = log
        self.skip_bad = skip_bad
        self.reference = reference
        chosen = config.selected("replay")
        if not chosen:
            raise ConfigError("no replay is selected: set replay.use to a reader of logs.")
        self.format = chosen[0]
        table = config.plugin_table("replay", self.format)
        self.source: ReplaySource = self.host.build(
            "replay", self.format, table, ReplayContext(log, skip_bad)
        )
        self.scans: list[Scan] = []
        self.codes: list[Any] = []
        self.commands: list[Command] = []
        self.memory_figures: dict[str, Any] = {}
        self.reference_info: dict[str, Any] | None = None
        """``report.json``'s ``reference``: where the poses came from; ``None`` without any."""
        self.learner_checkpointed = 0  # the scan of the last checkpoint
        self.scans_learnt = 0
        self.checkpointed_at = time.perf_counter()

    def read(self) -> list[Scan]:
        """Read every scan of the log, once.

        Raises:
            LogError: the log is malformed (without ``skip_bad``), or holds fewer than two
                scans.
        """
        if self.scans:
            return self.scans
        with tqdm(unit="scan", desc="reading", disable=not self.progress) as bar:
            for scan in self.source.scans():
                self.scans.append(scan)
                bar.update(1)
        if len(self.scans) < 2:
            raise LogError(f"log {self.log} holds {len(self.scans)} scans; replay needs two.")
        return self.scans

    def stages(self) -> list[Stage]:
        """Reading, training, learning, writing the model, images."""
        return [
            ("reading", self.read_log),
            ("training", self.prepare),
            ("learning", self.learn),
            ("writing", self.write_learnt),
            ("images", self.draw),
        ]

    def read_log(self) -> None:
        """Stage "reading": read the log, and say on stderr when it has no reference poses."""
        self.read()
        if not self.has_reference():
            print(
                f"note: {self.log} has no reference poses; ground-truth figures are not "
                "computed (give --reference FILE)",
                file=sys.stderr,
            )

    def prepare(self) -> None:
        """Stage "training": check the scans, derive the command limits from the log, build
        the components, encode every scan once and train the memory on consecutive pairs."""
        # Degenerate input (viewatlas.world.log_checks): warned on stderr, kept in report.json.
        evidence = beam_evidence_of(self.source)
        self.warnings = inspect_scans(self.scans, evidence=evidence)
        print_warnings(self.warnings)
        self.log_checks: dict[str, Any] = {
            "warnings": [w.to_dict() for w in self.warnings],
            "beam_convention": None if evidence is None else evidence.to_dict(),
        }
        recorded = self.config.data["recorded"]
        self.commands = [command_of(s.odometry) for s in self.scans[1:]]
        self.limits = log_limits(
            self.commands,
            recorded["limit_quantile"],
            recorded["limit_margin"],
            CommandLimits(math.radians(recorded["min_turn_deg"]), recorded["min_move"]),
        )
        poses = self.reference_poses()
        self.truth = ReplayTruth(
            poses,
            float(recorded["match_distance"]),
            math.radians(recorded["match_heading_deg"]),
            int(recorded["revisit_gap"]),
        )
        components = build_components(self.config, self.host, self.limits, None)
        self.components = components
        encode = components.encoder.encode
        scans = tqdm(self.scans, unit="scan", desc="encoding", disable=not self.progress)
        self.codes = [encode(s.view) for s in scans]
        if self.model is None:  # a resumed replay restores its memory instead
            with tqdm(total=1, unit="fit", desc="training", disable=not self.progress) as bar:
                self._train(self.codes, self.commands, int(recorded["held_out_every"]))
                bar.update(1)
        options = LearnerOptions(**self.config.data["learner"])
        self.learner = components.make_learner(options)
        known = bool(self.truth.known.any())
        self.closure_log = ClosureLog(
            self.truth.same_place if known else None,
            self.truth.revisit if known else None,
            options.closure_min_matches,
        )
        self.statistics = LapStatistics()
        if self.model is not None:
            self._restore(self.model)
        self.truth.connect(self.learner)
        self.closure_log.connect(self.learner)
        self.statistics.connect(self.learner)
        if self.model is None:
            self.learner.start(self.scans[0].view)
            self.save_checkpoint()

    def _restore(self, model: Model) -> None:
        """Continue from a checkpoint: the memory, the learner, the statistics, the judged
        events and the tested candidates as they were."""
        try:
            self.components.memory.load_state(model.memory)
            self.learner.load_state(model.learner)
            self.memory_figures = dict(model.run["memory"])
            self.statistics = LapStatistics.from_dict(model.run["statistics"])
            self.truth.load_state(model.run["truth"], self.learner)
            self.closure_log.load_state(model.run["closures"], self.learner)
        except (KeyError, TypeError, ValueError) as exc:
            raise ModelError(f"the replay to resume is incomplete or corrupt: {exc}.") from None
        self.learner_checkpointed = self.learner.step
        if not 0 <= self.learner.step < len(self.scans):
            raise ModelError(
                f"the replay to resume has learnt {self.learner.step} scans; {self.log} has "
                f"{len(self.scans)}."
            )

    def learn(self) -> None:
        """Stage "learning": every scan's code and command through the learner (from the
        checkpoint's scan on, when resuming), with a checkpoint about every
        ``recorded.checkpoint_scans`` scans."""
        lap = int(self.config.data["recorded"]["lap_scans"])
        every = int(self.config.data["recorded"]["checkpoint_scans"])
        done = self.learner.step
        self.scans_learnt = len(self.scans) - 1 - done  # by this run: fewer when resumed
        with tqdm(
            total=len(self.scans) - 1,
            initial=done,
            unit="scan",
            desc="learning",
            disable=not self.progress,
        ) as bar:
            # The codes of the memory's training serve the learner too: each scan is encoded once.
            for k in range(done + 1, len(self.scans)):
                self.learner.process_code(self.commands[k - 1], self.codes[k])
                if k % lap == 0:
                    self.statistics.end_lap()
                    if (
                        k - self.learner_checkpointed >= every
                        or time.perf_counter() - self.checkpointed_at > CHECKPOINT_SECONDS
                    ):
                        self.save_checkpoint()
                bar.update(1)
        self.statistics.finish()

    def has_reference(self) -> bool:
        """Whether a scan read so far has a reference pose, or a reference file was given."""
        return self.reference is not None or any(s.reference is not None for s in self.scans)

    def reference_poses(self) -> NDArray[np.float64]:
        """The reference pose of each scan (rows ``x, y, theta``, NaN where there is none):
        from the ``--reference`` file if one was given, else from the log. It also sets
        :attr:`reference_info` (``None`` when no scan has a pose).

        Raises:
            LogError: the reference file is missing or malformed, or does not fit the log.
        """
        kinds: dict[str, int]
        if self.reference is not None:
            reference = read_reference(self.reference)
            poses = reference.for_scans(self.scans)
            source, path, kinds = "file", self.reference, dict(reference.kinds)
        else:
            poses = np.array(
                [
                    (np.nan, np.nan, np.nan)
                    if s.reference is None
                    else (s.reference.x, s.reference.y, s.reference.heading)
                    for s in self.scans
                ]
            ).reshape(-1, 3)
            source, path, kinds = "log", self.log, {}
        count = int(np.isfinite(poses).all(axis=1).sum())
        kinds = kinds or {"pose": count}
        info = {"source": source, "path": str(path), "poses": count, "kinds": kinds}
        self.reference_info = info if count else None
        return poses

    def odometry_trajectory(self) -> NDArray[np.float64]:
        """The dead-reckoned trajectory: the scans' odometry increments composed from
        ``(0, 0, 0)`` (rows ``x, y, theta``), what ``replay.png`` draws without a reference."""
        track = np.zeros((len(self.scans), 3))
        pose = (0.0, 0.0, 0.0)
        for k, scan in enumerate(self.scans[1:], 1):
            pose = compose(pose, scan.odometry)
            track[k] = pose
        return track

    def _train(self, codes: list[Any], commands: list[Command], every: int) -> None:
        """Train the memory on the log's consecutive pairs; measure it on the held-out ones."""
        pairs = [CommandPair(codes[k - 1], commands[k - 1], codes[k]) for k in range(1, len(codes))]
        held = [p for i, p in enumerate(pairs) if every and i % every == every - 1]
        train = [p for i, p in enumerate(pairs) if not (every and i % every == every - 1)]
        if not train:
            raise ConfigError(
                f"recorded.held_out_every = {every} holds out every pair of scans; the memory "
                "needs some to learn from (use 0 to hold none out, or 2 or more)."
            )
        memory = self.components.memory
        memory.train(train)
        error = memory_error(memory, held, self.limits) if held else None
        self.memory_figures = {
            "memory_training_pairs": len(train),
            "memory_held_out_pairs": 0 if error is None else error.count,
            "memory_rmse_turn_deg": None if error is None else error.rmse_turn_deg,
            "memory_rmse_move": None if error is None else error.rmse_move,
            "memory_no_estimate_fraction": None if error is None else error.no_estimate_fraction,
        }

    # -- outputs ----------------------------------------------------------------------

    def report(self) -> dict[str, Any]:
        """``report.json``."""
        atlas = self.learner.atlas
        report: dict[str, Any] = {
            "log": str(self.log),
            "format": self.format,
            "reference": self.reference_info,
            "scans": len(self.scans),
            "skipped": self.source.skipped,
            "views": len(atlas.views),
            "neighbourhoods_introduced": self.statistics.rows[-1].introduced
            if self.statistics.rows
            else len(atlas),
            "neighbourhoods_active": len(atlas),
            "views_per_neighbourhood": len(atlas.views) / max(1, len(atlas)),
        }
        report.update(self.truth.report())
        report["neighbourhood_extent_p90_m"] = self.truth.extent_p90(atlas)
        report["closures_tested"] = len(self.closure_log.rows)
        report["pr_curve"] = self.closure_log.pr_curve()
        report["command_limits"] = {
            "max_turn_deg": math.degrees(self.limits.max_turn),
            "max_move_m": self.limits.max_move,
        }
        report.update(self.memory_figures)
        report.update(self.log_checks)
        learning = self.stage_seconds.get("learning")
        report["scans_per_second"] = self.scans_learnt / learning if learning else None
        report["plugins"] = {slot: ",".join(n) for slot, n in self.components.names.items()}
        report["plugins"]["replay"] = self.format
        return report

    def ran_on(self) -> dict[str, Any]:
        """The log, for ``run.json``."""
        return {"name": self.log.name, "source": str(self.log)}

    def plugins(self) -> dict[str, Any]:
        """Every plugin used, per slot, with its distribution and version."""
        return describe_plugins(self.host, {**self.components.names, "replay": [self.format]})

    def save_checkpoint(self, *, last: bool = False) -> Path:
        """Write the state so far to ``checkpoint.json`` atomically; with ``last``, T's
        regions too (the checkpoint then becomes ``model.json`` in :meth:`finish`)."""
        run = {
            "steps": self.learner.step,
            "log": str(self.log),
            "reference": None if self.reference is None else str(self.reference),
            "skip_bad": self.skip_bad,
            "memory": self.memory_figures,
            "statistics": self.statistics.to_dict(),
            "truth": self.truth.state(),
            "closures": self.closure_log.state(),
        }
        extra: dict[str, Any] = {}
        if last:
            geography = Geography.automatic(self.learner.atlas, self.config.seed)
            extra = {GEOGRAPHY_KEY: geography.to_dict()}
        model = self.components.model(
            self.learner, self.config, self.host, self.plugins(), run, extra
        )
        self.learner_checkpointed = self.learner.step
        self.checkpointed_at = time.perf_counter()
        return save_model(self.out_dir / CHECKPOINT_FILE, model)

    def write_learnt(self) -> list[Path]:
        """Stage "writing": the last checkpoint (the model), ``stats.csv`` and
        ``closures.csv``."""
        self.save_checkpoint(last=True)
        out = self.out_dir
        return [
            self.statistics.write_csv(out / "stats.csv"),
            self.closure_log.write_csv(out / "closures.csv"),
        ]

    def finish(self) -> list[Path]:
        """Everything else is written: the last checkpoint becomes ``model.json``."""
        return [promote_checkpoint(self.out_dir)]

    def draw(self) -> list[Path]:
        """Stage "images": ``stats.png``, ``replay.png``, ``atlas.png``, ``range.png`` and
        ``pr.png``."""
        atlas = self.learner.atlas
        out = self.out_dir
        lap = int(self.config.data["recorded"]["lap_scans"])
        stats = statistics_figure(self.statistics, block_scans=lap)
        written = [save_figure(stats, out / "stats.png")]
        steps = atlas.views.steps
        # Without a reference pose, the dead-reckoned odometry is all there is to draw.
        odometry = self.reference_info is None
        trajectory = self.odometry_trajectory() if odometry else self.truth.poses
        links = [
            (*trajectory[atlas.views.step_of(sv), :2], *trajectory[atlas.views.step_of(tv), :2])
            for _, sv, _, tv in atlas.links()
        ]
        fig = trajectory_figure(
            trajectory,
            reference_views=trajectory[steps],
            neighbourhoods=np.asarray(atlas.views.owner),
            links=np.asarray(links, dtype=np.float64).reshape(-1, 4),
            title=(
                f"{self.log.name}: {len(atlas.views)} RVs in {len(atlas)} neighbourhoods, "
                f"{self.truth.report()['loop_closures']} loop closures"
                + ("\ndead-reckoned odometry: the log has no reference poses" if odometry else "")
            ),
            frame="odometry" if odometry else "reference",
        )
        written.append(save_figure(fig, out / "replay.png"))
        sizes = {n.id: len(n.views) for n in atlas}
        title = f"ATLAS: {len(atlas)} neighbourhoods, {len(atlas.views)} reference views"
        districts = Geography.automatic(atlas, self.config.seed).districts
        owner = np.asarray(atlas.views.owner)
        rv_xy = trajectory[steps, :2]
        positions = {
            n.id: np.nanmean(rv_xy[owner == n.id], axis=0)
            for n in atlas
            if np.isfinite(rv_xy[owner == n.id]).all(axis=1).any()
        }
        fig = atlas_figure(
            atlas.graph,
            sizes,
            districts=[d.neighbourhoods for d in districts],
            positions=positions,
            trajectory=trajectory,
            frame="odometry" if odometry else "reference",
            title=title,
        )
        written.append(save_figure(fig, out / "atlas.png"))
        last = self.scans[-1]
        fig = range_figure(
            last.view,
            code=self.codes[-1],
            title=f"{self.log.name}: the last scan ({last.where})",
        )
        written.append(save_figure(fig, out / "range.png"))
        pr = self.closure_log.write_png(out / "pr.png", f"{self.log.name}: loop closures")
        if pr is not None:
            written.append(pr)
        return written


def _resumed_config(model: Model, log: Path) -> Config:
    """The configuration a replay's checkpoint was learnt with, for ``--resume``.

    Raises:
        ModelError: the model is no replay's, or a replay of another log.
    """
    recorded = model.run.get("log")
    if not isinstance(recorded, str):
        raise ModelError("the model to resume is not a replay's (it records no log).")
    if Path(recorded).name != log.name:
        raise ModelError(f"the replay to resume was of {Path(recorded).name}, not {log.name}.")
    return recorded_config(model.config, "the replay to resume")
