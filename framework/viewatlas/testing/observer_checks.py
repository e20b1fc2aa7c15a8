"""Conformance checks of the ``observers`` slot (:class:`viewatlas.world.protocols.Observer`).

An observer follows a run and writes files when it ends. Its factory gets
``(options, session)``; the session calls ``connect(session)`` once, before the first step,
and ``close(out_dir)`` when the run is over, which returns the paths it wrote. An observer
only observes: the run's flow of poses and views must be the same with it as without it.

The checks drive a real :class:`~viewatlas.runs.session.Session` on a world (the paper world
unless the kit is given another) with the default sensor (noisy, seeded), for a short fixed
drive, and take
``(impl_or_factory)``: a registered implementation or a bare factory. An observer that
declares the capability ``"images"`` must write images any image reader decodes.
"""

from __future__ import annotations

import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from viewatlas.core.config import load_config
from viewatlas.core.contracts import Command
from viewatlas.core.registry import Implementation
from viewatlas.host import PluginHost
from viewatlas.runs.session import Session
from viewatlas.testing.building import build, source
from viewatlas.testing.checks import ConformanceError, SlotCheck
from viewatlas.testing.sensor_checks import paper_world
from viewatlas.world.protocols import Observer
from viewatlas.world.world import World

ObserverLike = Implementation | Callable[..., Any]
"""A registered observer implementation, or a bare factory ``factory(options, session)``."""

IMAGES = "images"
"""The capability of an observer whose files are images."""

DRIVE_STEPS = 24
"""How many commands the kit's drive executes."""

KIT_NOISE = 0.01
"""The relative range noise of the kit session's sensor."""


def kit_session(world: World | None = None) -> Session:
    """A session on ``world`` (the paper world when ``None``) with the default sensor, 1 %
    range noise (so that an observer drawing from the sensor changes the later views) and no
    observer of its own, so that the kit adds the one it checks."""
    config = load_config(overrides=["observers.use=[]", f"sensor.noise_rel={KIT_NOISE}"])
    return Session(config, PluginHost(), paper_world() if world is None else world)


def kit_drive(session: Session) -> list[tuple[tuple[float, float, float], bytes]]:
    """Sense, then execute :data:`DRIVE_STEPS` fixed commands inside the session's limits
    (ahead and turning; a move into a wall is shortened by the simulator); return the flow:
    each pose and the bytes of each view's ranges."""
    limits = session.limits
    flow = []
    view = session.sense()
    for k in range(DRIVE_STEPS + 1):
        pose = session.pose
        flow.append(((pose.x, pose.y, pose.heading), view.ranges.tobytes()))
        if k == DRIVE_STEPS:
            break
        turn = 0.5 * limits.max_turn * (1.0 if (k // 6) % 2 else -1.0)
        _, view = session.step(Command(turn, 0.5 * limits.max_move))
    return flow


def make_observer(
    impl_or_factory: ObserverLike, session: Session, options: object = None
) -> Observer:
    """Build an observer for ``session`` the way a run does, connect it and add it to the
    session's observers.

    Raises:
        ConformanceError: the factory or ``connect`` raised, or the result is not an observer.
    """
    needs = "An observer needs connect(session) and close(out_dir)."
    built = build(impl_or_factory, "observers", session, options, needs=needs)
    src = source(impl_or_factory, "observers")
    try:
        built.connect(session)
    except Exception as exc:
        raise ConformanceError(
            f"{src.where}: connect(session) raised {type(exc).__name__}: {exc}; connect to the "
            f"session's signals and return."
        ) from None
    observer: Observer = built
    session.observers.append(observer)  # the session holds it, as in a run
    return observer


def _close(observer: Observer, where: str, out_dir: Path, when: str) -> list[Path]:
    try:
        written = observer.close(out_dir)
    except Exception as exc:
        raise ConformanceError(
            f"{where}: close(out_dir) {when} raised {type(exc).__name__}: {exc}; write the "
            f"files it can and return their paths."
        ) from None
    if not isinstance(written, list) or not all(isinstance(p, Path) for p in written):
        raise ConformanceError(
            f"{where}: close(out_dir) {when} returned {written!r}; return a list of the "
            f"pathlib.Path of each file written."
        )
    for path in written:
        if path.resolve().parent != out_dir.resolve() or not path.is_file():
            raise ConformanceError(
                f"{where}: close(out_dir) {when} returned {path}, which is not a file it wrote "
                f"in out_dir ({out_dir}); write into out_dir and return what was written."
            )
        if path.stat().st_size == 0:
            raise ConformanceError(f"{where}: close(out_dir) {when} wrote {path} empty.")
    leftovers = sorted(p.name for p in out_dir.iterdir() if p not in set(written))
    if leftovers:
        raise ConformanceError(
            f"{where}: close(out_dir) {when} left files it did not return: "
            f"{', '.join(leftovers)}; return every file written and leave no temporary one."
        )
    return written


# -- the checks --------------------------------------------------------------------------------


def check_observer_contract(impl_or_factory: ObserverLike, world: World | None = None) -> None:
    """Check that the observer builds from its default options and a session, has the
    members of :class:`~viewatlas.world.protocols.Observer`, and connects.

    Raises:
        ConformanceError: it does not build, lacks a member, or ``connect`` raised.
    """
    make_observer(impl_or_factory, kit_session(world))


def check_observer_follows_a_run(impl_or_factory: ObserverLike, world: World | None = None) -> None:
    """Check that the observer follows a short drive and that ``close(out_dir)`` returns the
    files it wrote there, each non-empty, with nothing else left behind.

    Raises:
        ConformanceError: a signal handler or ``close`` raised, or ``close`` returned
            something other than the files it wrote into ``out_dir``.
    """
    session = kit_session(world)
    observer = make_observer(impl_or_factory, session)
    where = source(impl_or_factory, "observers").where
    try:
        kit_drive(session)
    except ConformanceError:
        raise
    except Exception as exc:
        raise ConformanceError(
            f"{where} raised {type(exc).__name__}: {exc} while following a drive of "
            f"{DRIVE_STEPS} commands; a signal handler must not fail the run."
        ) from None
    with tempfile.TemporaryDirectory(prefix="viewatlas-observer-kit-") as directory:
        _close(observer, where, Path(directory), f"after {DRIVE_STEPS} commands")


def check_observer_closes_before_any_step(
    impl_or_factory: ObserverLike, world: World | None = None
) -> None:
    """Check that an observer closed before the run sensed anything (a run that failed at
    its start) does not raise, and returns only files it wrote.

    Raises:
        ConformanceError: ``close`` raised or returned something other than its files.
    """
    session = kit_session(world)
    observer = make_observer(impl_or_factory, session)
    where = source(impl_or_factory, "observers").where
    with tempfile.TemporaryDirectory(prefix="viewatlas-observer-kit-") as directory:
        _close(observer, where, Path(directory), "before any step")


def check_observer_only_observes(impl_or_factory: ObserverLike, world: World | None = None) -> None:
    """Check that a run's poses and views are the same with the observer as without it: an
    observer draws from no generator of the run and never moves the robot.

    Raises:
        ConformanceError: a pose or a view of the drive differs.
    """
    plain = kit_drive(kit_session(world))
    session = kit_session(world)
    make_observer(impl_or_factory, session)
    observed = kit_drive(session)
    for k, (a, b) in enumerate(zip(plain, observed, strict=True)):
        if a != b:
            what = "pose" if a[0] != b[0] else "view"
            raise ConformanceError(
                f"{source(impl_or_factory, 'observers').where} changed the run: the {what} "
                f"after {k} commands differs from the same drive without it; an observer "
                f"must not move the robot or draw from the session's generators."
            )


def check_observer_images(impl_or_factory: ObserverLike, world: World | None = None) -> None:
    """Check that an observer declaring ``"images"`` writes only files an image reader
    (OpenCV) decodes into a non-empty image.

    Raises:
        ConformanceError: a file it wrote does not decode as an image.
    """
    session = kit_session(world)
    observer = make_observer(impl_or_factory, session)
    where = source(impl_or_factory, "observers").where
    kit_drive(session)
    with tempfile.TemporaryDirectory(prefix="viewatlas-observer-kit-") as directory:
        written = _close(observer, where, Path(directory), f"after {DRIVE_STEPS} commands")
        if not written:
            raise ConformanceError(f"{where} declares {IMAGES!r} but wrote no file.")
        for path in written:
            image = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
            if image is None or not np.asarray(image).size:
                raise ConformanceError(
                    f"{where} declares {IMAGES!r} but {path.name} does not decode as an image."
                )


# -- the catalogue -----------------------------------------------------------------------------


def _check(
    check: Callable[[ObserverLike, World | None], None],
    *,
    requires: tuple[str, ...] = (),
    gate: bool = False,
) -> SlotCheck:
    return SlotCheck("observers", check.__name__, check, requires=frozenset(requires), gate=gate)


CHECKS: tuple[SlotCheck, ...] = (
    _check(check_observer_contract, gate=True),
    _check(check_observer_follows_a_run),
    _check(check_observer_closes_before_any_step),
    _check(check_observer_only_observes),
    _check(check_observer_images, requires=(IMAGES,)),
)
"""The checks of the ``observers`` slot, in the order they run."""


__all__ = [
    "CHECKS",
    "DRIVE_STEPS",
    "IMAGES",
    "ObserverLike",
    "check_observer_closes_before_any_step",
    "check_observer_contract",
    "check_observer_follows_a_run",
    "check_observer_images",
    "check_observer_only_observes",
    "kit_drive",
    "kit_session",
    "make_observer",
]
