"""The observer checks of the kit: a correct observer passes, each broken one fails exactly
the check its defect breaks, with a message that says what to fix."""

from __future__ import annotations

import re
import types
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pytest

from viewatlas.core.contracts import Command
from viewatlas.core.hookspecs import hookimpl
from viewatlas.core.registry import Registry
from viewatlas.runs.session import Session
from viewatlas.testing import ConformanceError, check_plugin
from viewatlas.testing.observer_checks import (
    ObserverKit,
    check_observer_closes_before_any_step,
    check_observer_follows_a_run,
    check_observer_only_observes,
)
from viewatlas.world.events import ViewSensed


@dataclass(frozen=True)
class CounterOptions:
    name: str = "views.txt"


class Counter:
    """A correct observer: counts the views sensed and writes the count when closed."""

    Options = CounterOptions  # what the kit builds a bare factory with

    def __init__(self, options: CounterOptions, session: Session) -> None:
        self.options = options
        self.views = 0
        self.session: Session | None = None

    def connect(self, session: Session) -> None:
        self.session = session
        session.view_sensed.connect(self._on_view)

    def _on_view(self, event: ViewSensed) -> None:
        self.views += 1

    def close(self, out_dir: Path) -> list[Path]:
        path = Path(out_dir) / self.options.name
        path.write_text(f"{self.views}\n")
        return [path]


class RaisesOnConnect(Counter):
    def connect(self, session: Session) -> None:
        raise RuntimeError("no signals here")


class ReturnsText(Counter):
    def close(self, out_dir: Path) -> list[Path]:
        return [str(p) for p in super().close(out_dir)]  # type: ignore[misc]


class LeavesATemporaryFile(Counter):
    def close(self, out_dir: Path) -> list[Path]:
        (Path(out_dir) / ".views.tmp").write_text("half\n")
        return super().close(out_dir)


class NeedsAView(Counter):
    def close(self, out_dir: Path) -> list[Path]:
        assert self.session is not None and self.session.last_view is not None, "no view yet"
        return super().close(out_dir)


class MovesTheRobot(Counter):
    def _on_view(self, event: ViewSensed) -> None:
        super()._on_view(event)
        if self.views == 3 and self.session is not None:
            self.session.simulator.apply(Command(0.0, 0.1 * self.session.limits.max_move))


class DrawsFromTheSensor(Counter):
    def _on_view(self, event: ViewSensed) -> None:
        super()._on_view(event)
        if self.views == 3 and self.session is not None:
            self.session.sensor.sense(self.session.pose)  # uses up the sensor's noise


class ClaimsImages(Counter):
    capabilities = ("images",)


def observer_plugin(factory: type, capabilities: tuple[str, ...] = ()) -> types.ModuleType:
    """A plugin module registering ``factory`` as the observer ``counter``."""
    module = types.ModuleType(f"observer_{factory.__name__.lower()}")

    def viewatlas_register_observers(registry: Registry) -> None:
        registry.add("counter", factory, options=CounterOptions, capabilities=capabilities)

    module.viewatlas_register_observers = hookimpl(viewatlas_register_observers)  # type: ignore[attr-defined]
    return module


OBSERVER_CHECKS = [
    "check_observer_contract",
    "check_observer_follows_a_run",
    "check_observer_closes_before_any_step",
    "check_observer_only_observes",
]

# the broken observer -> {the checks that must fail: a pattern of the message}
BROKEN: dict[type, dict[str, str]] = {
    RaisesOnConnect: {
        "check_observer_contract": r"connect\(session\) raised RuntimeError: no signals here",
    },
    ReturnsText: {
        "check_observer_follows_a_run": r"returned \['.*views.txt'\]; return a list of the "
        r"pathlib.Path",
        "check_observer_closes_before_any_step": r"return a list of the pathlib.Path",
    },
    LeavesATemporaryFile: {
        "check_observer_follows_a_run": r"left files it did not return: \.views\.tmp",
        "check_observer_closes_before_any_step": r"left files it did not return: \.views\.tmp",
    },
    NeedsAView: {
        "check_observer_closes_before_any_step": r"before any step raised AssertionError: "
        r"no view yet",
    },
    MovesTheRobot: {
        "check_observer_only_observes": r"the pose after 2 commands differs",
    },
    DrawsFromTheSensor: {
        "check_observer_only_observes": r"the view after 3 commands differs from the same "
        r"drive without it; an observer must not move the robot or draw from",
    },
}


def test_a_correct_observer_passes_every_check_that_applies() -> None:
    report = check_plugin(observer_plugin(Counter))
    assert report.ok, report.failed
    assert [r.check for r in report if r.subject == "observers:counter"] == [
        *OBSERVER_CHECKS,
        "check_observer_images",
    ]
    assert [r.check for r in report.skipped] == ["check_observer_images"]


@pytest.mark.parametrize("factory", list(BROKEN), ids=lambda f: f.__name__)
def test_each_broken_observer_fails_exactly_its_check(factory: type) -> None:
    report = check_plugin(observer_plugin(factory))
    failed = {r.check: r.message for r in report.failed}
    assert set(failed) == set(BROKEN[factory]), failed
    for check, pattern in BROKEN[factory].items():
        assert re.search(pattern, failed[check]), failed[check]


def test_the_kit_drive_is_repeatable_and_noisy() -> None:
    kit = ObserverKit()
    first, second = kit.drive(kit.session()), kit.drive(kit.session())
    assert first == second == kit.plain_flow
    assert len(first) == kit.steps + 1 == 25
    assert len({pose for pose, _ in first}) == kit.steps + 1  # the robot really moves
    assert first != kit.drive(ObserverKit(seed=1).session())  # the seed drives the noise


def test_the_kit_builds_on_a_fresh_session_and_connects() -> None:
    kit = ObserverKit(steps=3)
    session = kit.session()
    observer = kit.build(Counter, session=session)
    assert session.observers == [observer] and observer.session is session  # type: ignore[attr-defined]
    assert len(kit.drive(session)) == 4 and observer.views == 4  # type: ignore[attr-defined]
    assert kit.build(Counter).session is not session  # type: ignore[attr-defined]


@pytest.mark.parametrize(
    ("check", "factory", "message"),
    [
        (check_observer_follows_a_run, LeavesATemporaryFile, r"after 5 commands left files"),
        (check_observer_closes_before_any_step, NeedsAView, r"before any step raised Assertion"),
        (check_observer_only_observes, DrawsFromTheSensor, r"view after 3 commands differs"),
    ],
    ids=lambda v: getattr(v, "__name__", ""),
)
def test_a_check_called_on_a_bare_factory_raises_with_the_message(
    check: Any, factory: type, message: str
) -> None:
    kit = ObserverKit(steps=5)
    check(Counter, kit)
    with pytest.raises(ConformanceError, match=message):
        check(factory, kit)


def test_an_observer_claiming_images_must_write_images() -> None:
    report = check_plugin(observer_plugin(ClaimsImages, ClaimsImages.capabilities))
    failed = {r.check: r.message for r in report.failed}
    assert set(failed) == {"check_observer_images"}, failed
    assert "views.txt does not decode as an image" in failed["check_observer_images"]


def test_the_images_observer_passes_the_observer_checks() -> None:
    from viewatlas_plugins import images

    report = check_plugin(images)
    assert report.ok, report.failed
    checks: list[Any] = [r.check for r in report if r.subject == "observers:images"]
    assert checks == [*OBSERVER_CHECKS, "check_observer_images"]
