"""Shared fixtures: the shipped paper world, and small worlds built from the World dataclasses."""

from __future__ import annotations

import pytest

from viewatlas.world.pose import Pose
from viewatlas.world.world import Robot, Route, World, load_world


@pytest.fixture(scope="session")
def paper_world() -> World:
    """The paper's world (worlds/paper.toml), like Fig. 1a."""
    return load_world("paper")


@pytest.fixture(scope="session")
def box_world() -> World:
    """An empty walled 10 x 10 box: every range can be computed by hand.

    The robot starts in the middle facing +x; one closed square route.
    """
    return World(
        name="box",
        size=10.0,
        robot=Robot(Pose(5.0, 5.0, 0.0), 0.3),
        obstacles=(),
        routes=(Route("square", ((2.0, 2.0), (8.0, 2.0), (8.0, 8.0), (2.0, 8.0)), closed=True),),
    )
