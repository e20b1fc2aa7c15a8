"""A run on the simulator side: the world, the simulator, the sensor, the observers.

A :class:`Session` is built from a :class:`~viewatlas.core.config.Config` and a
:class:`~viewatlas.host.PluginHost`. It owns the true pose (through its simulator) and hands
views, never poses, to whatever learns from them.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any

from psygnal import Signal
from tqdm import tqdm

from viewatlas.core.config import Config
from viewatlas.core.contracts import Command, CommandLimits, View
from viewatlas.core.errors import ConfigError
from viewatlas.core.seeding import rng_for
from viewatlas.host import PluginHost
from viewatlas.runs.runinfo import describe_plugins
from viewatlas.world.compass import Compass
from viewatlas.world.drivers import Driver
from viewatlas.world.events import StepDone, ViewSensed
from viewatlas.world.pose import Pose
from viewatlas.world.protocols import Observer, Sensor, SensorContext
from viewatlas.world.scene import WorldScene
from viewatlas.world.simulator import Simulator
from viewatlas.world.world import World

if TYPE_CHECKING:
    from viewatlas.learning.learner import Learner
    from viewatlas.truth.evaluation import GroundTruth


class Session:
    """One run: a world, its simulator, the configured sensor and observers.

    Signals:
        view_sensed: emitted with a :class:`~viewatlas.world.events.ViewSensed` after each view
            the sensor produces. The simulator's own ``step_done`` is emitted after each
            command.
    """

    view_sensed = Signal(ViewSensed)

    def __init__(
        self, config: Config, host: PluginHost, world: World, *, connect: bool = True
    ) -> None:
        """Build the simulator, the sensor and the observers.

        Args:
            config: the resolved configuration.
            host: the plugin host that builds the sensor and the observers.
            world: the world the robot is in.
            connect: connect the observers now, to a session without a learner. A learning
                run passes ``False`` and calls :meth:`connect_observers` once its learner
                exists, so that every observer connects to a session that has it.
        """
        self.config = config
        self.host = host
        self.world = world
        robot = config.data["robot"]
        self.limits = CommandLimits.for_world(
            world.size, robot["max_turn_deg"], robot["max_move_fraction"]
        )
        self.scene = WorldScene(world)
        self.simulator = Simulator(world, self.limits, scene=self.scene)
        compass_cfg = config.data["compass"]
        self.compass = (
            Compass(compass_cfg["noise_deg"], rng_for(config.seed, "compass"))
            if compass_cfg["enabled"]
            else None
        )
        self.plugins: dict[str, list[str]] = {}
        self.sensor: Sensor = self._build_sensor()
        self.observers: list[Observer] = []
        for name in config.selected("observers"):
            observer = host.build("observers", name, config.plugin_table("observers", name), self)
            self.observers.append(observer)
        self.plugins["observers"] = config.selected("observers")
        self.last_view: View | None = None
        self.learner: Learner | None = None
        self.truth: GroundTruth | None = None
        self._connected = False
        if connect:
            self.connect_observers()

    def connect_observers(
        self, learner: Learner | None = None, truth: GroundTruth | None = None
    ) -> None:
        """Give the session its learner and ground truth (``None`` for a run that learns
        nothing), then connect every observer: they see both from their first signal.

        Raises:
            RuntimeError: the observers are already connected.
        """
        if self._connected:
            raise RuntimeError("the session's observers are already connected")
        self.learner, self.truth = learner, truth
        self._connected = True
        for observer in self.observers:
            observer.connect(self)

    def _build_sensor(self) -> Sensor:
        sensor = self.make_sensor()
        self.plugins["sensor"] = self.config.selected("sensor")
        return sensor

    def make_sensor(self, stream: str = "") -> Sensor:
        """A new instance of the configured sensor, with its own random generators.

        ``stream`` names the instance: the session's own sensor is ``""``; another name (for
        example ``"training"``) gives an instance whose noise and compass readings are drawn
        from generators of their own, so using it changes nothing in the session's flow.

        Raises:
            ConfigError: no sensor is selected, or an option is unknown.
            PluginError: the sensor plugin cannot be found or fails to start.
        """
        names = self.config.selected("sensor")
        if not names:
            raise ConfigError("no sensor is selected: set sensor.use to a sensor's name.")
        name = names[0]
        keys = (stream,) if stream else ()
        compass = self.compass
        if stream and compass is not None:
            noise = self.config.data["compass"]["noise_deg"]
            compass = Compass(noise, rng_for(self.config.seed, "compass", *keys))
        context = SensorContext(
            world=self.world,
            scene=self.scene,
            rng=rng_for(self.config.seed, "sensor", name, *keys),
            compass=compass,
            seed=self.config.seed,
        )
        sensor: Sensor = self.host.build(
            "sensor", name, self.config.plugin_table("sensor", name), context
        )
        return sensor

    @property
    def pose(self) -> Pose:
        """The robot's true pose."""
        return self.simulator.pose

    def sense(self) -> View:
        """Read the sensor at the true pose and emit ``view_sensed``."""
        view = self.sensor.sense(self.simulator.pose)
        self.last_view = view
        self.view_sensed.emit(ViewSensed(self.simulator.steps, self.simulator.pose, view))
        return view

    def step(self, command: Command) -> tuple[StepDone, View]:
        """Execute ``command``, then read the sensor at the new pose."""
        done = self.simulator.apply(command)
        return done, self.sense()

    def drive(self, driver: Driver, *, total: int | None = None, progress: bool = True) -> int:
        """Sense, then execute the driver's commands (sensing after each) until it stops.

        Args:
            driver: where the commands come from.
            total: the expected number of commands, for the progress bar (``None``: unknown).
            progress: show a progress bar on standard error.

        Returns:
            The number of commands executed.
        """
        self.sense()
        executed = 0
        with tqdm(total=total, unit="cmd", disable=not progress, leave=False) as bar:
            while (command := driver.next_command(self.simulator.pose)) is not None:
                self.step(command)
                executed += 1
                bar.update(1)
                if driver.laps_done:
                    bar.set_postfix(laps=driver.laps_done, refresh=False)
        return executed

    def close(self, out_dir: Path, progress: Callable[[int], object] | None = None) -> list[Path]:
        """Let every observer write its files into ``out_dir``; return the paths written.

        ``progress`` is called with 1 after each observer (a progress bar's ``update``).
        """
        written: list[Path] = []
        for observer in self.observers:
            written.extend(observer.close(out_dir))
            if progress is not None:
                progress(1)
        return written

    def describe_plugins(self) -> dict[str, Any]:
        """The plugins of this run per slot: name, plugin, distribution and version."""
        return describe_plugins(self.host, self.plugins)
