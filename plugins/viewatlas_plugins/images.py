"""The default observer ``images``: PNG dumps of a run, drawn offscreen.

It follows the simulator's ``step_done`` signal (the trajectory of true poses) and the
session's ``view_sensed`` signal (the latest view), and when the run closes writes:

* ``supervisor.png``: the supervisor's top view, like the paper's Fig. 1a: the world, the
  routes (the tour, for the coverage driver), the trajectory, the robot as a dark triangle
  and the beams of the latest view;
* ``range.png``: the latest range image, like Fig. 1c (only when a view was sensed); when the
  sensor is a camera (it keeps its latest image as ``last_image``, as ``camera-cv`` does), the
  recovered ranges are drawn over the true ones, cast at the view's bearings from its pose;
* ``camera.png``: the camera's latest image, like Fig. 1b (only with such a sensor).

Each image is one method returning a :class:`~matplotlib.figure.Figure`, so adding an image is
adding a method and a line in :meth:`Images.close`.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import cv2
import numpy as np
from numpy.typing import NDArray

from viewatlas.core.atomic import atomic_path
from viewatlas.core.hookspecs import hookimpl
from viewatlas.core.limits import MAX_DPI
from viewatlas.core.registry import Registry
from viewatlas.core.validation import FlagOption, at_most, rule, validate_options
from viewatlas.world.events import StepDone, ViewSensed
from viewatlas.world.pose import Pose

if TYPE_CHECKING:
    from matplotlib.figure import Figure

    from viewatlas.runs.session import Session

# The drawings load matplotlib: each image imports them when it is drawn, so that building the
# plugin host (for `viewatlas atlas`, `route`, `check-plugin`) never loads matplotlib.


# (a rule is a module constant: an annotation is evaluated in its class's namespace)
_DPI = rule(
    "a positive integer", lambda v: isinstance(v, int) and not isinstance(v, bool) and v > 0
)


@dataclass(frozen=True, slots=True)
class ImagesOptions:
    """The options of the ``images`` observer (``[observers.images]`` in the config).

    Attributes:
        dpi: the resolution of the PNGs, dots per inch.
        beams: whether the supervisor's view draws the beams of the latest view.
        trajectory: whether the supervisor's view draws the trajectory driven.
    """

    dpi: Annotated[int, at_most(MAX_DPI), _DPI] = 120
    beams: FlagOption = True
    trajectory: FlagOption = True


class Images:
    """Collects the trajectory and the latest view of a run and draws them as PNGs.

    Args:
        options: the observer's options.
        context: what the host builds observers with (the session); the signals are
            connected in :meth:`connect`.

    Raises:
        ConfigError: ``dpi`` is not a positive integer.
    """

    def __init__(self, options: ImagesOptions, context: object) -> None:
        validate_options(options, "observers 'images'")
        self.options = options
        self._session: Session | None = None
        self._trajectory: list[tuple[float, float, float]] = []
        self.latest: ViewSensed | None = None

    def connect(self, session: Session) -> None:
        """Follow ``session``: its simulator's ``step_done`` and its ``view_sensed``."""
        self._session = session
        start = session.simulator.pose
        self._trajectory = [(start.x, start.y, start.heading)]
        session.simulator.step_done.connect(self._on_step_done)
        session.view_sensed.connect(self._on_view_sensed)

    def _on_step_done(self, done: StepDone) -> None:
        pose = done.pose
        self._trajectory.append((pose.x, pose.y, pose.heading))

    def _on_view_sensed(self, event: ViewSensed) -> None:
        self.latest = event

    @property
    def trajectory(self) -> NDArray[np.float64]:
        """The true poses driven so far as an ``(n, 3)`` array ``[x, y, heading]``."""
        return np.array(self._trajectory, dtype=np.float64).reshape(-1, 3)

    def _connected(self) -> Session:
        if self._session is None:
            raise RuntimeError("the images observer is not connected to a session")
        return self._session

    def supervisor(self) -> Figure:
        """The supervisor's top view at the robot's current true pose (Fig. 1a).

        The beams are those of the latest view when it was sensed at the current pose.
        """
        from viewatlas.drawing import supervisor_figure
        from viewatlas.world.drivers import driven_route

        session = self._connected()
        pose: Pose = session.simulator.pose
        latest = self.latest
        view = None
        if self.options.beams and latest is not None and latest.pose == pose:
            view = latest.view
        trajectory = self.trajectory if self.options.trajectory else None
        rvs = groups = links = None
        if session.learner is not None and session.truth is not None:
            rvs, groups = session.truth.rv_poses(session.learner)
            links = np.array(
                [
                    [*rvs[sv, :2], *rvs[tv, :2]]
                    for _, sv, _, tv in sorted(session.learner.atlas.links())
                ]
            ).reshape(-1, 4)
        # The coverage tour is the route driven, and no route of the world: draw it instead.
        coverage = session.config.data["driver"]["use"] == "coverage"
        route = driven_route(session.config, session.world, session.simulator) if coverage else None
        routes = True if route is None else (route,)
        return supervisor_figure(
            session.world,
            pose,
            view,
            trajectory=trajectory,
            routes=routes,
            reference_views=rvs,
            neighbourhoods=groups,
            links=links,
            dpi=self.options.dpi,
        )

    def atlas(self) -> Figure | None:
        """The neighbourhood graph (``atlas.png``), or ``None`` when nothing was learnt.

        Grouped by the districts the model's geography makes of it, and, with a ground
        truth, drawn a second time where the RVs were read, over the trajectory.
        """
        from viewatlas.drawing import atlas_figure
        from viewatlas.learning.geography import Geography

        session = self._connected()
        learner = session.learner
        if learner is None or not learner.started:
            return None
        atlas = learner.atlas
        sizes = {n.id: len(n.views) for n in atlas}
        districts = [
            r.neighbourhoods for r in Geography.automatic(atlas, session.config.seed).districts
        ]
        positions = None
        if session.truth is not None:
            rvs, groups = session.truth.rv_poses(learner)
            positions = {
                n.id: rvs[groups == n.id, :2].mean(axis=0) for n in atlas if (groups == n.id).any()
            }
        title = f"ATLAS: {len(atlas)} neighbourhoods, {len(atlas.views)} reference views"
        return atlas_figure(
            atlas.graph,
            sizes,
            districts=districts,
            positions=positions,
            trajectory=self.trajectory,
            title=title,
            dpi=self.options.dpi,
        )

    def camera_image(self) -> NDArray[np.uint8] | None:
        """The camera's latest RGB image (Fig. 1b), or ``None`` when the sensor keeps none."""
        if self._session is None:
            return None
        image = getattr(self._session.sensor, "last_image", None)
        if image is None:
            return None
        return np.asarray(image, dtype=np.uint8)

    def range_image(self) -> Figure | None:
        """The latest range image (Fig. 1c), or ``None`` when no view was sensed.

        In a run that learns, the singular points the learner's view encoder finds in the
        view are marked with their letters. With a camera sensor, the true ranges at the
        view's bearings (one ray cast from the view's pose) are drawn under the recovered
        ones.
        """
        from viewatlas.drawing import WALL_COLOUR, range_figure

        latest = self.latest
        if latest is None:
            return None
        learner = self._session.learner if self._session is not None else None
        code = None if learner is None else learner.encoder.encode(latest.view)
        camera = self.camera_image() is not None
        title = f"range image after {latest.step} commands"
        fig = range_figure(
            latest.view,
            code=code,
            title=f"{title}, recovered from the camera" if camera else title,
            dpi=self.options.dpi,
        )
        if camera:
            session = self._connected()
            view = latest.view
            angles = latest.pose.heading + np.asarray(view.bearings, dtype=np.float64)
            origins = np.repeat([[latest.pose.x, latest.pose.y]], angles.shape[0], axis=0)
            directions = np.column_stack([np.cos(angles), np.sin(angles)])
            true = session.scene.cast(origins, directions)
            true[true >= view.max_range] = np.nan
            ax = fig.axes[0]
            ax.plot(
                np.degrees(view.bearings),
                true,
                "-",
                color=WALL_COLOUR,
                linewidth=2.5,
                alpha=0.5,
                label="true range",
                zorder=1,
            )
            ax.legend(loc="best", fontsize="small", framealpha=0.8)
        return fig

    def close(self, out_dir: Path) -> list[Path]:
        """Write ``supervisor.png``, ``range.png`` when a view was sensed, ``camera.png`` when
        the sensor keeps an image, and ``atlas.png`` when something was learnt, into ``out_dir``.

        Returns:
            The paths written.
        """
        from viewatlas.drawing import save_figure

        out = Path(out_dir)
        written = [save_figure(self.supervisor(), out / "supervisor.png")]
        range_image = self.range_image()
        if range_image is not None:
            written.append(save_figure(range_image, out / "range.png"))
        camera = self.camera_image()
        if camera is not None:
            target = out / "camera.png"
            with atomic_path(target) as tmp:
                if not cv2.imwrite(str(tmp), np.ascontiguousarray(camera[:, :, ::-1])):
                    raise OSError(f"could not write {target}")
            written.append(target)
        atlas = self.atlas()
        if atlas is not None:
            written.append(save_figure(atlas, out / "atlas.png"))
        return written


@hookimpl
def viewatlas_register_observers(registry: Registry) -> None:
    """Register the default observer ``images``."""
    registry.add(
        "images",
        Images,
        options=ImagesOptions,
        summary="PNG dumps: supervisor.png (Fig. 1a), range.png (Fig. 1c), camera.png (Fig. 1b)",
        capabilities=("images",),
    )


__all__ = ["Images", "ImagesOptions"]
