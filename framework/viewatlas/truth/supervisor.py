"""What the supervisor knows of a learnt model: where each of its RVs was read.

A model file holds no pose (the learner never saw one). The simulator can still tell where
each RV was taken, because the drive that taught the model never depended on the learner:
replaying the model's configuration (world, driver, seed) through the simulator gives the true
pose of every step, and each RV records the step at which it was read. The supervisor uses
this to name places (``viewatlas region name --at``), to place the robot and judge it in
``viewatlas navigate``, and to draw routes over the world.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from viewatlas.core.config import Config, config_over_defaults
from viewatlas.core.contracts import CommandLimits
from viewatlas.core.errors import ConfigError, UserError
from viewatlas.learning.atlas import Atlas
from viewatlas.learning.model import Model, ModelError
from viewatlas.world.drivers import make_driver
from viewatlas.world.scene import WorldScene
from viewatlas.world.simulator import Simulator
from viewatlas.world.world import World, load_world


def model_config(model: Model) -> Config:
    """The configuration a model was learnt with (tables added to viewatlas since then get
    their defaults).

    Raises:
        ModelError: the model's configuration is not one this viewatlas reads.
    """
    try:
        return config_over_defaults(model.config, "the model's config")
    except ConfigError as exc:
        raise ModelError(f"the model's configuration cannot be read: {exc}") from None


def require_simulated(model: Model, what: str) -> None:
    """Refuse a model learnt from a recorded log where the simulator is needed.

    Raises:
        UserError: the model was written by ``viewatlas replay``.
    """
    log = model.run.get("log")
    if log is not None:
        raise UserError(
            f"this model was learnt from the recorded log {log}, not in a simulated world: "
            f"{what} needs the simulator."
        )


def model_world(model: Model) -> World:
    """The world a model was learnt in.

    Raises:
        WorldError: the world (an embedded name or a file) cannot be loaded any more.
    """
    return load_world(model_config(model).data["world"])


def replay_poses(config: Config, world: World, steps: int) -> NDArray[np.float64]:
    """The true pose (rows x, y, heading) after each of the first ``steps`` commands of the
    drive ``config`` describes; row 0 is the start.

    Raises:
        UserError: the drive ends before ``steps`` commands (the model does not come from it).
    """
    robot = config.data["robot"]
    limits = CommandLimits.for_world(world.size, robot["max_turn_deg"], robot["max_move_fraction"])
    simulator = Simulator(world, limits, scene=WorldScene(world))
    driver = make_driver(config, world, simulator, limits)
    poses = np.empty((steps + 1, 3))
    poses[0] = simulator.pose.as_array()
    for i in range(1, steps + 1):
        command = driver.next_command(simulator.pose)
        if command is None:
            raise UserError(
                f"the model's drive ends after {i - 1} commands, but the model learnt {steps}: "
                "its world or driver file has changed since."
            )
        simulator.apply(command)
        poses[i] = simulator.pose.as_array()
    return poses


def rv_poses(model: Model, atlas: Atlas, world: World | None = None) -> NDArray[np.float64]:
    """The true pose (rows x, y, heading) at which each RV of ``atlas`` was read."""
    require_simulated(model, "finding where its RVs were read (region name --at)")
    world = world or model_world(model)
    steps = atlas.views.steps
    last = int(steps.max()) if len(steps) else 0
    driven = model.run.get("steps")
    if not isinstance(driven, int) or isinstance(driven, bool) or not 0 <= last <= driven:
        raise ModelError(
            f"the model's RVs were read up to step {last}, but its run drove {driven!r} "
            "steps: the model is corrupt."
        )
    poses = replay_poses(model_config(model), world, last)
    return poses[steps]


def neighbourhoods_at(
    atlas: Atlas, poses: NDArray[np.float64], x: float, y: float, radius: float
) -> list[int]:
    """The neighbourhoods holding an RV read within ``radius`` of ``(x, y)``."""
    near = np.hypot(poses[:, 0] - x, poses[:, 1] - y) <= radius
    return sorted({int(n) for n in atlas.views.owner[near]})
