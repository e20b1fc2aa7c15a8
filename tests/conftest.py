"""Shared fixtures: the shipped paper world, small worlds built from the World dataclasses, and
one learnt model of the paper world for the whole test run."""

from __future__ import annotations

from pathlib import Path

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


PAPER_RUN = ["--laps", "3", "--set", "training.pairs=1500", "--set", "training.held_out=100"]
"""How the shared paper run learns: three laps, a memory trained on 1500 pairs."""


@pytest.fixture(scope="session")
def paper_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """One ``viewatlas learn`` run of three laps of the paper world, learnt once for the whole
    test run: its folder holds every output of the job. Keep it pristine; a test that
    changes a file copies it first."""
    from viewatlas.cli import main

    out = tmp_path_factory.mktemp("paper-run") / "paper"
    assert main(["learn", "--out", str(out), "--quiet", *PAPER_RUN]) == 0
    return out
