"""The main job, ``viewatlas learn``: train the memory, drive, learn the atlas, evaluate.

A :class:`LearnRun` wires the simulator side (the session, the driver, the ground truth) to the
learning side (the learner and its components) so that only views, commands and compass
readings cross: the learner gets ``(executed command, view)`` pairs, and the ground truth
listens to the learner's signals.

Stages: (1) the inverse memory is trained on random cause-and-effect pairs (its own stage, as in
the paper); (2) the robot is driven and the learner builds VIEWS and ATLAS, with the per-lap
statistics of Fig. 3; (3) one extra lap is driven with the atlas frozen, to measure
localisation; (4) the model, the statistics, the images and the report are written.

A run checkpoints: at the end of training, at every lap that ends at least
:data:`CHECKPOINT_MIN_SECONDS` after the last checkpoint, and at least every
:data:`CHECKPOINT_SECONDS` of learning, it writes ``checkpoint.json`` (a model file)
atomically, and only when everything else is written does that file become ``model.json``.
``--resume`` after a kill at any moment continues from the last checkpoint to the model, the
``stats.csv`` and the report an uninterrupted run writes; a run that fails leaves the model it
was resumed from untouched.
"""

from __future__ import annotations

import time
import tomllib
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from tqdm import tqdm

from viewatlas.core.config import Config
from viewatlas.core.contracts import (
    CommandLimits,
    ComponentContext,
    HeavyChangeTest,
    InverseMemory,
    LoopFilter,
    LoopFilterContext,
    ViewEncoder,
)
from viewatlas.core.errors import ConfigError
from viewatlas.core.files import read_text
from viewatlas.core.seeding import rng_for
from viewatlas.drawing import save_figure, statistics_figure
from viewatlas.host import PluginHost
from viewatlas.learning.geography import GEOGRAPHY_KEY, Geography
from viewatlas.learning.learner import Learner, LearnerOptions
from viewatlas.learning.model import (
    CHECKPOINT_FILE,
    MODEL_FILE,
    Model,
    ModelError,
    latest_model,
    promote_checkpoint,
    recorded_config,
    save_model,
)
from viewatlas.learning.statistics import LapStatistics
from viewatlas.runs.job import Job, Stage
from viewatlas.runs.runinfo import CONFIG_FILE, describe_plugins, resolved_config, world_record
from viewatlas.runs.session import Session
from viewatlas.runs.training import collect_pairs, memory_error
from viewatlas.truth.evaluation import GroundTruth, Thresholds
from viewatlas.world.drivers import Driver, LoopDriver, RandomDriver, driven_route, make_driver
from viewatlas.world.world import load_world

LOCALISATION_STEPS = 1000
"""Steps of the frozen localisation drive for drivers without laps."""

CHECKPOINT_SECONDS = 30.0
"""The longest stretch of learning between two checkpoints (for drivers without laps, or
long laps)."""

CHECKPOINT_MIN_SECONDS = 2.0
"""A lap that ends sooner than this after the last checkpoint writes none: writing one costs
about 10-20 ms, as much as a tenth of a short lap, and a kill then loses at most this much."""


@dataclass(frozen=True)
class Components:
    """The learning-side components of a run, with the names they were chosen by."""

    encoder: ViewEncoder
    heavy_change: HeavyChangeTest
    reference_test: HeavyChangeTest
    memory: InverseMemory
    filters: list[LoopFilter]
    names: dict[str, list[str]]
    limits: CommandLimits

    def make_learner(self, options: LearnerOptions) -> Learner:
        """A learner of these components."""
        return Learner(
            self.encoder,
            self.heavy_change,
            self.memory,
            self.filters,
            options,
            self.reference_test,
            self.limits,
        )

    def model(
        self,
        learner: Learner,
        config: Config,
        host: PluginHost,
        plugins: dict[str, Any],
        run: dict[str, Any],
        extra: dict[str, Any],
    ) -> Model:
        """The model a run of these components learnt: the learner's and the memory's state,
        the resolved config, the plugins used, what the run records (``run``) and what else
        it stores (``extra``: T's regions). ``learn`` and ``replay`` both save this."""
        return Model(
            learner=learner.state(),
            memory=self.memory.state(),
            config=resolved_config(config, host).data,
            plugins=plugins,
            run=run,
            extra=extra,
        )


def build_components(
    config: Config, host: PluginHost, limits: CommandLimits, truth: GroundTruth | None
) -> Components:
    """Build the encoder, the heavy-change test, the memory and the filters from ``config``.

    Raises:
        ConfigError: a slot has nothing selected, or an option is unknown.
        PluginError: a plugin cannot be found or fails to start.
    """
    seed = config.seed
    names: dict[str, list[str]] = {}

    def one(slot: str) -> Any:
        chosen = config.selected(slot)
        if not chosen:
            raise ConfigError(f"no {slot} is selected: set {slot}.use to an implementation.")
        name = chosen[0]
        names[slot] = [name]
        context = ComponentContext(limits, rng_for(seed, slot, name))
        return host.build(slot, name, config.plugin_table(slot, name), context)

    encoder = one("view_encoder")
    heavy_change = one("heavy_change")
    name = names["heavy_change"][0]
    reference_test = heavy_change
    if config.anchor_table():
        table = config.anchor_options()
        anchor = ComponentContext(limits, rng_for(seed, "heavy_change", name, "anchor"))
        reference_test = host.build("heavy_change", name, table, anchor)
    memory = one("inverse_memory")
    filters = []
    oracle = truth.oracle if truth is not None else None
    for name in config.selected("loop_filters"):
        rng = rng_for(seed, "loop_filters", name)
        table = config.plugin_table("loop_filters", name)
        filters.append(
            host.build("loop_filters", name, table, LoopFilterContext(limits, rng, oracle))
        )
    names["loop_filters"] = config.selected("loop_filters")
    return Components(encoder, heavy_change, reference_test, memory, filters, names, limits)


class LearnRun(Job):
    """One ``viewatlas learn`` run.

    Args:
        config: the resolved configuration (the world is ``config.data["world"]``).
        out_dir: where the outputs go.
        resume: a run folder (its ``model.json`` or, after a kill, its ``checkpoint.json``:
            whichever has driven further) or a model file to continue from, or ``None``.
        progress: show progress bars.
        command: the command line, recorded in ``run.json``.
    """

    def __init__(
        self,
        config: Config,
        out_dir: Path,
        *,
        resume: Path | None = None,
        progress: bool = True,
        command: Sequence[str] = (),
    ) -> None:
        self.model: Model | None = None
        if resume is not None:
            self.model, config = _resumed(resume, config)
        super().__init__(config, out_dir, progress=progress, command=command)
        self.world = load_world(config.data["world"])
        self.session = Session(config, self.host, self.world, connect=False)
        self.truth = GroundTruth(Thresholds.for_world(self.world.size), self.world.size)
        self.session.view_sensed.connect(self.truth.on_view_sensed)
        self.components = build_components(config, self.host, self.session.limits, self.truth)
        options = LearnerOptions(**config.data["learner"])
        self.learner = self.components.make_learner(options)
        self.truth.connect(self.learner)
        self.statistics = LapStatistics()
        self.statistics.connect(self.learner)
        self.session.connect_observers(self.learner, self.truth)
        self.memory_figures: dict[str, Any] = {}
        self.driver: Driver | None = None
        self.learning_seconds = 0.0
        self.learning_steps = 0
        self.learnt_steps = 0  # the learner's steps before the localisation lap
        self.checkpointed_at = time.perf_counter()

    # -- stages -----------------------------------------------------------------------

    def train_memory(self) -> None:
        """Train the inverse memory on random pairs; measure it on held-out ones."""
        table = self.config.data["training"]
        encoder, memory = self.components.encoder, self.components.memory
        seed, session = self.config.seed, self.session
        # The training stage reads views with a sensor of its own: the flow's noise and compass
        # readings are then the same whether the memory was trained in this run or restored.
        sensor = session.make_sensor("training")
        total = table["pairs"] + table["held_out"]
        with tqdm(total=total, unit="pair", desc="training", disable=not self.progress) as bar:
            rng = rng_for(seed, "training")
            pairs = collect_pairs(
                session, encoder, table["pairs"], rng, sensor=sensor, progress=bar.update
            )
            bar.set_postfix_str("fitting the memory")
            memory.train(pairs)
            bar.set_postfix_str("held-out pairs")
            rng = rng_for(seed, "held-out")
            held = collect_pairs(
                session, encoder, table["held_out"], rng, sensor=sensor, progress=bar.update
            )
            bar.set_postfix_str("measuring the memory")
            error = memory_error(memory, held, self.session.limits)
        self.memory_figures = {
            "memory_rmse_turn_deg": error.rmse_turn_deg,
            "memory_rmse_move": error.rmse_move,
            "memory_no_estimate_fraction": error.no_estimate_fraction,
            "memory_training_pairs": len(pairs),
            "memory_held_out_pairs": error.count,
        }

    def _restore(self, driver: Driver) -> None:
        """Continue from the model: restore the learner, fast-forward the simulated world."""
        assert self.model is not None
        self.components.memory.load_state(self.model.memory)
        try:
            self.learner.load_state(self.model.learner)
            self.statistics = LapStatistics.from_dict(self.model.run["statistics"])
            self.truth.load_state(self.model.run["evaluation"])
            steps = int(self.model.run["steps"])
        except (KeyError, TypeError, ValueError) as exc:
            raise ModelError(f"the model to resume is incomplete or corrupt: {exc}.") from None
        if steps < 0:
            raise ModelError(f"the model to resume is corrupt: it records {steps} steps driven.")
        self.statistics.connect(self.learner)
        self.memory_figures = dict(self.model.run["memory"])
        self.truth.adopt(self.learner)
        # The world, the driver and the sensor's noise are replayed to where the model stopped:
        # they never depended on the learner, so this is the state an uninterrupted run has.
        self.session.sense()
        for _ in range(steps):
            command = driver.next_command(self.session.pose)
            if command is None:
                break
            self.session.step(command)

    def prepare(self) -> None:
        """Stage "training": train the memory and start the learner, or restore both from the
        model to resume."""
        self.driver = make_driver(
            self.config, self.world, self.session.simulator, self.session.limits
        )
        if self.model is not None:
            self._restore(self.driver)
        else:
            # A checkpoint here is an interrupted run's that this one replaces; config.toml is
            # what --resume starts again from if this run is killed in training.
            (self.out_dir / CHECKPOINT_FILE).unlink(missing_ok=True)
            self.write_run_info()
            self.train_memory()
            self.learner.start(self.session.sense())
            self.save_checkpoint()

    def learn(self) -> None:
        """Stage "learning": drive and learn until the driver stops."""
        driver = self.driver
        assert driver is not None, "prepare() makes the driver"
        laps_target = self.config.data["driver"]["laps"] if isinstance(driver, LoopDriver) else 0
        steps_target = self.config.data["driver"]["steps"]
        total = steps_target or None
        statistics = self.statistics
        started = time.perf_counter()
        steps = 0
        with tqdm(
            total=total,
            initial=self.learner.step if total else 0,
            unit="cmd",
            desc="learning",
            disable=not self.progress,
        ) as bar:

            def close_laps() -> None:
                # The driver counts a lap as it hands out the first command of the next one,
                # or as it stops after the last.
                lapped = driver.laps_done > statistics.laps
                while driver.laps_done > statistics.laps:
                    statistics.end_lap()
                    bar.set_postfix(
                        lap=f"{statistics.laps}/{laps_target}" if laps_target else statistics.laps,
                        views=len(self.learner.atlas.views),
                        active=len(self.learner.atlas),
                    )
                since = time.perf_counter() - self.checkpointed_at
                if since > CHECKPOINT_SECONDS or (lapped and since >= CHECKPOINT_MIN_SECONDS):
                    self.save_checkpoint()

            while (command := driver.next_command(self.session.pose)) is not None:
                close_laps()
                done, view = self.session.step(command)
                self.learner.process(done.executed, view)
                steps += 1
                bar.update(1)
            close_laps()
        self.learning_seconds += time.perf_counter() - started
        self.learning_steps += steps
        self.statistics.finish()
        self.learnt_steps = self.learner.step

    def localise(self) -> None:
        """Stage "evaluation": one more lap (or LOCALISATION_STEPS steps) with the atlas
        frozen, driven the way round it was learnt (one lap each way for ``both``)."""
        if not self.config.data["evaluation"]["localisation_lap"]:
            return
        limits, simulator = self.session.limits, self.session.simulator
        driver: Driver
        total: int | None
        route = driven_route(self.config, self.world, simulator)
        if route is not None:
            # The way the atlas was learnt: one lap, or one each way round when it holds both.
            direction = str(self.config.data["driver"]["direction"])
            laps = 2 if direction == "both" else 1
            learnt = self.driver
            if isinstance(learnt, LoopDriver) and not learnt.at_lap_start:
                # learning stopped mid-lap (--steps): drive on from there, not back to the start
                driver = learnt.continuing(laps)
            else:
                driver = LoopDriver(
                    route, limits, laps=laps, simulator=simulator, direction=direction
                )
            # known only once driven: the last learnt lap's length is the bar's estimate
            increments = self.statistics.increments
            total = increments[-1].commands * laps if increments else None
        else:
            rng = rng_for(self.config.seed, "driver", "localisation")
            driver = RandomDriver(limits, simulator, rng, steps=LOCALISATION_STEPS)
            total = LOCALISATION_STEPS
        self.statistics.disconnect(self.learner)  # the frozen lap is not a learning lap
        self.truth.measuring_localisation = True
        bar = tqdm(total=total, unit="cmd", desc="localising", disable=not self.progress)
        try:
            with self.learner.frozen_atlas(), bar:
                for command in iter(lambda: driver.next_command(simulator.pose), None):
                    done, view = self.session.step(command)
                    self.learner.process(done.executed, view)
                    bar.update(1)
        finally:
            self.truth.measuring_localisation = False

    # -- outputs ----------------------------------------------------------------------

    def ran_on(self) -> dict[str, Any]:
        """The world, for ``run.json``."""
        return world_record(self.world)

    def plugins(self) -> dict[str, Any]:
        """Every plugin used, per slot, with its distribution and version."""
        return {
            **self.session.describe_plugins(),
            **describe_plugins(self.host, self.components.names),
        }

    def save_checkpoint(self, *, last: bool = False) -> Path:
        """Write the state learnt so far to ``checkpoint.json`` atomically.

        Args:
            last: the learning is over: T's regions are grouped (``Geography.automatic``)
                for the model this checkpoint becomes. Earlier checkpoints carry the regions
                of the model resumed, so that the final grouping is the same either way.
        """
        run = {
            "steps": self.learner.step,
            "statistics": self.statistics.to_dict(),
            "evaluation": self.truth.state(),
            "memory": self.memory_figures,
        }
        if last:
            extra = {GEOGRAPHY_KEY: self.geography().to_dict()}
        else:
            extra = dict(self.model.extra) if self.model is not None else {}
        model = self.components.model(
            self.learner, self.config, self.host, self.plugins(), run, extra
        )
        self.checkpointed_at = time.perf_counter()
        return save_model(self.out_dir / CHECKPOINT_FILE, model)

    def geography(self) -> Geography:
        """T's regions for the model: the districts grouped anew, and the regions named in
        the model this run resumed (those whose neighbourhoods still exist)."""
        atlas, seed = self.learner.atlas, self.config.seed
        grouped = Geography.automatic(atlas, seed)
        saved = self.model.extra.get(GEOGRAPHY_KEY) if self.model is not None else None
        if saved is None:
            return grouped
        try:
            named = Geography.from_dict(saved).named
        except (KeyError, TypeError, ValueError) as exc:
            raise ModelError(f"the model to resume has corrupt regions: {exc}.") from None
        return Geography(grouped.districts, named).fitted(atlas, seed)

    def report(self) -> dict[str, Any]:
        """The ground-truth report (``report.json``)."""
        atlas = self.learner.atlas
        rows = self.statistics.rows
        calls = sum(getattr(f, "calls", 0) for f in self.components.filters)
        report: dict[str, Any] = {
            "world": self.world.name,
            "seed": self.config.seed,
            "driver": self.config.data["driver"]["use"],
            "steps": self.learnt_steps,
            "laps": sum(1 for r in rows if not r.partial),
            "views": len(atlas.views),
            "neighbourhoods_introduced": rows[-1].introduced if rows else len(atlas),
            "neighbourhoods_merged": rows[-1].merged if rows else 0,
            "neighbourhoods_active": len(atlas),
            "stabilized_at_lap": self.statistics.stabilized_at_lap(),
            "supervisor_calls": calls,
            "steps_per_second": (
                self.learning_steps / self.learning_seconds if self.learning_seconds else None
            ),
            "bytes_per_view": atlas.views.nbytes() / max(1, len(atlas.views)),
        }
        report.update(self.truth.report(self.learner))
        report.update(self.memory_figures)
        report["plugins"] = {slot: ",".join(n) for slot, n in self.components.names.items()}
        report["plugins"]["sensor"] = self.config.selected("sensor")[0]
        return report

    def stages(self) -> list[Stage]:
        """Training (or restoring), learning, writing the model (the state before the
        localisation lap), evaluation, images."""
        return [
            ("training", self.prepare),
            ("learning", self.learn),
            ("writing", self.write_learnt),
            ("evaluation", self.localise),
            ("images", self.draw),
        ]

    def write_learnt(self) -> list[Path]:
        """Stage "writing": the last checkpoint (the model, the state before the localisation
        lap; it becomes ``model.json`` in :meth:`finish`) and ``stats.csv``."""
        self.save_checkpoint(last=True)
        return [self.statistics.write_csv(self.out_dir / "stats.csv")]

    def finish(self) -> list[Path]:
        """Everything else is written: the last checkpoint becomes ``model.json`` (one
        rename, so a reader sees the old model or the new one)."""
        return [promote_checkpoint(self.out_dir)]

    def draw(self) -> list[Path]:
        """Stage "images": ``stats.png`` and the observers' files (a progress bar when it
        takes more than a second)."""
        total = 1 + len(self.session.observers)
        with tqdm(
            total=total, unit="figure", desc="images", delay=1.0, disable=not self.progress
        ) as bar:
            figure = save_figure(statistics_figure(self.statistics), self.out_dir / "stats.png")
            bar.update(1)
            return [figure, *self.session.close(self.out_dir, progress=bar.update)]


def _resumed(resume: Path, config: Config) -> tuple[Model | None, Config]:
    """The model to continue and the configuration to learn with, for ``--resume``.

    A run folder killed before training ended holds no model yet, only the ``config.toml``
    the run wrote as it started: the run then starts again with that configuration.

    Raises:
        ModelError: nothing to resume, or a model or ``config.toml`` that cannot be read.
    """
    started = resume / CONFIG_FILE
    models = (resume / MODEL_FILE, resume / CHECKPOINT_FILE)
    if resume.is_dir() and started.is_file() and not any(f.is_file() for f in models):
        text = read_text(started, "configuration", ModelError)
        try:
            data = tomllib.loads(text)
        except tomllib.TOMLDecodeError as exc:
            raise ModelError(f"{started} is not valid TOML: {exc}.") from None
        return None, _resumed_config(config, data)
    model = latest_model(resume)[0]
    return model, _resumed_config(config, model.config)


def _resumed_config(config: Config, recorded: dict[str, Any]) -> Config:
    """The configuration a model (or a run that stopped in training) recorded, with the
    driver's laps and steps taken from ``config``.

    Resuming must learn with the plugins and options the model was learnt with; only how far
    to drive may change.
    """
    data = dict(recorded)
    try:
        driver = dict(data["driver"])
    except (KeyError, TypeError):
        raise ModelError("the model to resume records no configuration.") from None
    driver["laps"] = config.data["driver"]["laps"]
    driver["steps"] = config.data["driver"]["steps"]
    data["driver"] = driver
    resumed = recorded_config(data)
    resumed.sources.update({"driver.laps": "--laps", "driver.steps": "--steps"})
    return resumed
