"""Conformance checks of the ``observers`` slot (:class:`viewatlas.world.protocols.Observer`).

An observer follows a run and writes files when it ends. Its factory gets
``(options, session)``; the session calls ``connect(session)`` once, before the first step,
and ``close(out_dir)`` when the run is over, which returns the paths it wrote. An observer
only observes: the run's flow of poses and views must be the same with it as without it.
An observer that declares the capability ``"images"`` must write images any image reader
decodes.

Every check is ``check_observer_*(impl, kit)`` with an :class:`ObserverKit`: it builds the
observer on a fresh :class:`~viewatlas.runs.session.Session` (the kit's world, the default
sensor with seeded noise), drives that session through a short fixed drive, and raises
:class:`ConformanceError` with a message that says what to fix.
"""

from __future__ import annotations

import functools
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import ClassVar

import cv2
import numpy as np

from viewatlas.core.config import load_config
from viewatlas.core.contracts import Command
from viewatlas.host import PluginHost
from viewatlas.runs.session import Session
from viewatlas.testing.building import build, source
from viewatlas.testing.checks import ConformanceError, SlotCheck
from viewatlas.testing.kit import UNSET, Checked, Kit
from viewatlas.world.protocols import Observer

IMAGES = "images"
"""The capability of an observer whose files are images."""

Flow = tuple[tuple[tuple[float, float, float], bytes], ...]
"""A drive's flow: each pose ``(x, y, heading)`` and the bytes of each view's ranges."""


@dataclass(frozen=True, eq=False)
class ObserverKit(Kit):
    """Builds observers on fresh sessions, and drives them.

    Attributes:
        steps: how many commands :meth:`drive` executes.
        noise: the relative range noise of the sessions' sensor, so that an observer drawing
            from the sensor changes the later views.
    """

    slot: ClassVar[str] = "observers"
    needs: ClassVar[str] = "An observer needs connect(session) and close(out_dir)."

    steps: int = 24
    noise: float = 0.01

    def context(self, seed: int) -> Session:
        """A fresh session on the kit's world with the default sensor (:attr:`noise`), the
        run seed ``seed`` and no observer of its own, so that the kit adds the one it checks."""
        overrides = ["observers.use=[]", f"sensor.noise_rel={self.noise}", f"seed={seed}"]
        return Session(load_config(overrides=overrides), PluginHost(), self.scene_world)

    def session(self) -> Session:
        """A fresh session (:meth:`context`) with the kit's seed: one per use, as a run has."""
        return self.context(self.seed)

    def build(
        self,
        impl: Checked,
        *,
        seed: int | None = None,
        options: object = UNSET,
        session: Session | None = None,
    ) -> Observer:
        """Build an observer for ``session`` (a fresh one when ``None``) the way a run does,
        connect it and add it to the session's observers; a :class:`ConformanceError` when
        the factory or ``connect`` raised, or the result is not an observer."""
        if session is None:
            session = self.context(self.seed if seed is None else seed)
        opts = self.options if options is UNSET else options
        built = build(impl, self.slot, session, opts, needs=self.needs)
        try:
            built.connect(session)
        except Exception as exc:
            raise ConformanceError(
                f"{source(impl, self.slot).where}: connect(session) raised "
                f"{type(exc).__name__}: {exc}; connect to the session's signals and return."
            ) from None
        observer: Observer = built
        session.observers.append(observer)  # the session holds it, as in a run
        return observer

    def drive(self, session: Session) -> Flow:
        """Sense, then execute :attr:`steps` fixed commands inside the session's limits
        (ahead and turning; a move into a wall is shortened by the simulator); give the flow."""
        limits = session.limits
        flow = []
        view = session.sense()
        for k in range(self.steps + 1):
            pose = session.pose
            flow.append(((pose.x, pose.y, pose.heading), view.ranges.tobytes()))
            if k < self.steps:
                turn = 0.5 * limits.max_turn * (1.0 if (k // 6) % 2 else -1.0)
                _, view = session.step(Command(turn, 0.5 * limits.max_move))
        return tuple(flow)

    @functools.cached_property
    def plain_flow(self) -> Flow:
        """The flow of :meth:`drive` on a session with no observer."""
        return self.drive(self.session())


def _driven(impl: Checked, kit: ObserverKit, *, steps: bool = True) -> tuple[Observer, str]:
    """An observer on a fresh session, which followed the kit's drive when ``steps``."""
    session = kit.session()
    observer = kit.build(impl, session=session)
    where = source(impl, kit.slot).where
    if steps:
        try:
            kit.drive(session)
        except ConformanceError:
            raise
        except Exception as exc:
            raise ConformanceError(
                f"{where} raised {type(exc).__name__}: {exc} while following a drive of "
                f"{kit.steps} commands; a signal handler must not fail the run."
            ) from None
    return observer, where


@contextmanager
def _closed(observer: Observer, where: str, when: str) -> Iterator[list[Path]]:
    """Close ``observer`` into a temporary directory; give the files it wrote, checked,
    before the directory is removed."""
    with tempfile.TemporaryDirectory(prefix="viewatlas-observer-kit-") as directory:
        out_dir = Path(directory)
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
                    f"{where}: close(out_dir) {when} returned {path}, which is not a file it "
                    f"wrote in out_dir ({out_dir}); write into out_dir and return what was "
                    f"written."
                )
            if path.stat().st_size == 0:
                raise ConformanceError(f"{where}: close(out_dir) {when} wrote {path} empty.")
        leftovers = sorted(p.name for p in out_dir.iterdir() if p not in set(written))
        if leftovers:
            raise ConformanceError(
                f"{where}: close(out_dir) {when} left files it did not return: "
                f"{', '.join(leftovers)}; return every file written and leave no temporary one."
            )
        yield written


# -- the checks --------------------------------------------------------------------------------


def check_observer_contract(impl: Checked, kit: ObserverKit) -> None:
    """Check that the observer builds from its default options and a session, has the
    members of :class:`~viewatlas.world.protocols.Observer`, and connects."""
    kit.build(impl)


def check_observer_follows_a_run(impl: Checked, kit: ObserverKit) -> None:
    """Check that the observer follows the kit's drive and that ``close(out_dir)`` returns
    the files it wrote there, each non-empty, with nothing else left behind."""
    with _closed(*_driven(impl, kit), f"after {kit.steps} commands"):
        pass


def check_observer_closes_before_any_step(impl: Checked, kit: ObserverKit) -> None:
    """Check that an observer closed before the run sensed anything (a run that failed at
    its start) does not raise, and returns only files it wrote."""
    with _closed(*_driven(impl, kit, steps=False), "before any step"):
        pass


def check_observer_only_observes(impl: Checked, kit: ObserverKit) -> None:
    """Check that a run's poses and views are the same with the observer as without it: an
    observer draws from no generator of the run and never moves the robot."""
    session = kit.session()
    kit.build(impl, session=session)
    observed = kit.drive(session)
    for k, (a, b) in enumerate(zip(kit.plain_flow, observed, strict=True)):
        if a != b:
            what = "pose" if a[0] != b[0] else "view"
            raise ConformanceError(
                f"{source(impl, kit.slot).where} changed the run: the {what} after {k} "
                f"commands differs from the same drive without it; an observer must not move "
                f"the robot or draw from the session's generators."
            )


def check_observer_images(impl: Checked, kit: ObserverKit) -> None:
    """Check that an observer declaring ``"images"`` writes only files an image reader
    (OpenCV) decodes into a non-empty image."""
    observer, where = _driven(impl, kit)
    with _closed(observer, where, f"after {kit.steps} commands") as written:
        if not written:
            raise ConformanceError(f"{where} declares {IMAGES!r} but wrote no file.")
        for path in written:
            image = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
            if image is None or not np.asarray(image).size:
                raise ConformanceError(
                    f"{where} declares {IMAGES!r} but {path.name} does not decode as an image."
                )


# -- the catalogue -----------------------------------------------------------------------------

KIT = ObserverKit
"""The kit the ``observers`` checks take."""

CHECKS: tuple[SlotCheck, ...] = tuple(
    SlotCheck.of("observers", check, **how)
    for check, how in (
        (check_observer_contract, {"gate": True}),
        (check_observer_follows_a_run, {}),
        (check_observer_closes_before_any_step, {}),
        (check_observer_only_observes, {}),
        (check_observer_images, {"requires": (IMAGES,)}),
    )
)
"""The checks of the ``observers`` slot, in the order they run."""


__all__ = [
    "CHECKS",
    "IMAGES",
    "KIT",
    "ObserverKit",
    "check_observer_closes_before_any_step",
    "check_observer_contract",
    "check_observer_follows_a_run",
    "check_observer_images",
    "check_observer_only_observes",
]
