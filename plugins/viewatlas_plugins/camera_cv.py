"""The sensor ``camera-cv``: a rendered colour camera whose images OpenCV turns into range views.

The paper notes that the colour view of Fig. 1b carries almost the same information as the 1D
range image of Fig. 1c, and that the ranges can be extracted from it. This sensor does that:

1. it renders the camera image at the pose (:func:`viewatlas.world.camera.render`: a pinhole
   camera at ``camera_height``, looking along the heading, ``hfov_deg`` wide);
2. it masks the wall: every pixel that is neither floor nor sky (each channel within a
   threshold of the known floor or sky colour, ``cv2.inRange``), cleaned with
   ``cv2.morphologyEx`` (an opening, then a closing, with a vertical 3 x 1 kernel);
3. per image column it finds the top and bottom wall rows (``numpy.argmax`` on the mask) and
   refines both edges to sub-pixel precision from the mixed colours of the edge pixels (the
   fraction of wall in a pixel is its colour's position between the background's colour and
   the column's wall colour, the mean of the three pixels in the middle of its wall);
4. it turns the wall's extent into a depth with the pinhole geometry. With focal length ``f``
   (pixels), wall height ``H`` and camera height ``h``, a wall at depth ``z`` spans the rows
   ``cy - f (H - h) / z`` (top) to ``cy + f h / z`` (bottom), so ``z = f H / (v_b - v_t)``;
   when only one edge is inside the image, that edge alone gives ``z``. The range along the
   beam is ``z / cos(bearing)`` for the column's bearing ``atan((cx - u - 0.5) / f)``.

A column whose wall leaves the image at both the top and the bottom (a wall very near), or that
sees no wall, or whose range reaches ``max_range``, is a no-return beam (``inf``).

Beams are ordered counter-clockwise (column ``u`` grows to the robot's right, so the columns
are reversed). With fewer ``beams`` than columns, the columns are binned: a beam's range is the
median of its columns' ranges and its bearing the median of their bearings.

Example:
    >>> from viewatlas.world.pose import Pose, pose_rows
    >>> from viewatlas.world.world import Robot, World
    >>> from viewatlas.world.scene import WorldScene
    >>> from viewatlas.world.protocols import SensorContext
    >>> world = World("box", 10.0, Robot(Pose(5.0, 5.0, 0.0), 0.5), ())
    >>> context = SensorContext(world, WorldScene(world), np.random.default_rng(0), None, 0)
    >>> sensor = CameraCV(CameraCVOptions(width=160, height=120, beams=5), context)
    >>> view = sensor.sense(Pose(5.0, 5.0, 0.0))
    >>> [round(float(r), 2) for r in view.ranges]  # recovered from the image
    [6.4, 5.39, 5.03, 5.39, 6.4]
    >>> [round(5.0 / math.cos(b), 2) for b in view.bearings]  # the true ranges in the box
    [6.4, 5.39, 5.0, 5.39, 6.4]
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Annotated

import cv2
import numpy as np
from numpy.typing import NDArray

from viewatlas.core.contracts import View, ViewBatch
from viewatlas.core.errors import ConfigError
from viewatlas.core.hookspecs import hookimpl
from viewatlas.core.limits import MAX_IMAGE_PIXELS, MAX_IMAGE_SIDE
from viewatlas.core.registry import Registry
from viewatlas.core.validation import at_most, finite, integer, rule, validate_options
from viewatlas.world.camera import (
    FLOOR_COLOUR,
    SKY_COLOUR,
    WALL_COLOUR,
    RenderSettings,
    focal_lengths,
    render,
)
from viewatlas.world.pose import Pose, pose_rows
from viewatlas.world.protocols import SensorContext, SensorInfo

_WHERE = "sensor 'camera-cv'"
_KERNEL = np.ones((3, 1), dtype=np.uint8)


# The rules of the options (module constants: an annotation is evaluated in its class's
# namespace, where a lambda would not see this module's names).
_HFOV = rule("in (0, 180) degrees", lambda v: finite(v) and 0.0 < v < 180.0)
_VFOV = rule("in (0, 180) degrees, or 0 for square pixels", lambda v: finite(v) and 0 <= v < 180)
_CAMERA_HEIGHT = rule(
    "a finite number >= 0 (0 means 0.4 * wall height)", lambda v: finite(v) and v >= 0
)
_BEAMS = rule(
    "an integer (0 means one beam per column)",
    lambda v: isinstance(v, int) and not isinstance(v, bool),
)
_PIXEL_NOISE = rule("a finite number >= 0 (grey levels)", lambda v: finite(v) and v >= 0)
_COLOUR = rule(
    "a list of three integers in 0-255 (red, green, blue)",
    lambda v: (
        isinstance(v, list | tuple)
        and len(v) == 3
        and all(isinstance(c, int) and not isinstance(c, bool) and 0 <= c <= 255 for c in v)
    ),
)
_MAX_RANGE = rule(
    "a finite number >= 0 (0 means the world's diagonal)", lambda v: finite(v) and v >= 0
)


@dataclass(frozen=True, slots=True)
class CameraCVOptions:
    """The options of ``camera-cv`` (the ``[sensor]`` table of the config).

    Attributes:
        width: the image width in pixels (also the number of columns, one beam each).
        height: the image height in pixels.
        hfov_deg: the horizontal field of view in degrees, in ``(0, 180)``.
        vfov_deg: the vertical field of view in degrees, in ``(0, 180)``; ``0`` means square
            pixels. A wide camera with square pixels sees far walls a few pixels tall.
        camera_height: the camera's height above the floor, world units; ``0`` means 0.4 times
            the world's wall height. It must be below the wall height.
        beams: the number of beams; ``0`` means one per column (``width``); fewer bin columns.
        pixel_noise: the standard deviation of the Gaussian pixel noise, grey levels.
        supersample: render this many times larger, then shrink (anti-aliased edges).
        wall_colour: the RGB colour (0-255) of the outer walls.
        floor_colour: the RGB colour of the floor.
        sky_colour: the RGB colour of the sky.
        max_range: the largest range reported; ``0`` means the world's diagonal.
    """

    width: Annotated[int, at_most(MAX_IMAGE_SIDE), integer(2)] = 320
    height: Annotated[int, at_most(MAX_IMAGE_SIDE), integer(2)] = 240
    hfov_deg: Annotated[float, _HFOV] = 160.0
    vfov_deg: Annotated[float, _VFOV] = 120.0
    camera_height: Annotated[float, _CAMERA_HEIGHT] = 0.0
    beams: Annotated[int, _BEAMS] = 181
    pixel_noise: Annotated[float, _PIXEL_NOISE] = 0.0
    supersample: Annotated[int, at_most(16), integer(1)] = 1
    wall_colour: Annotated[tuple[int, int, int] | list[int], _COLOUR] = WALL_COLOUR
    floor_colour: Annotated[tuple[int, int, int] | list[int], _COLOUR] = FLOOR_COLOUR
    sky_colour: Annotated[tuple[int, int, int] | list[int], _COLOUR] = SKY_COLOUR
    max_range: Annotated[float, _MAX_RANGE] = 0.0


class CameraCV:
    """A colour camera and the OpenCV conversion of its images into range views.

    Args:
        options: the sensor's options.
        context: the world, its ray-casting scene, the sensor's seeded generator (pixel noise)
            and the virtual compass (or ``None``).

    Raises:
        ConfigError: an option is out of range; the message names it.
    """

    def __init__(self, options: CameraCVOptions, context: SensorContext) -> None:
        world = context.world
        wall_height = float(world.wall_height)
        camera_height = options.camera_height if options.camera_height > 0 else 0.4 * wall_height
        max_range = options.max_range if options.max_range > 0 else world.size * math.sqrt(2.0)
        colours = _validate(options, wall_height, camera_height)
        self.options = options
        self.context = context
        self.settings = RenderSettings(
            width=options.width,
            height=options.height,
            hfov_deg=float(options.hfov_deg),
            vfov_deg=float(options.vfov_deg),
            camera_height=float(camera_height),
            supersample=options.supersample,
            pixel_noise=float(options.pixel_noise),
            wall_colour=colours[0],
            floor_colour=colours[1],
            sky_colour=colours[2],
        )
        self.wall_height = wall_height
        self.camera_height = float(camera_height)
        self.max_range = float(max_range)
        self.f, self.fy = focal_lengths(self.settings)
        self.cx = 0.5 * options.width
        self.cy = 0.5 * options.height
        u = np.arange(options.width, dtype=np.float64)
        column_bearings = np.arctan((self.cx - u - 0.5) / self.f)
        self._cos = np.cos(column_bearings)
        beams = options.beams if options.beams > 0 else options.width
        # Beams counter-clockwise: from the rightmost column to the leftmost.
        order = np.arange(options.width)[::-1]
        self._bins = np.array_split(order, beams)
        self._even = options.width % beams == 0
        bearings = np.array([np.median(column_bearings[b]) for b in self._bins], dtype=np.float64)
        bearings.flags.writeable = False
        self.bearings = bearings
        self._info = SensorInfo(
            beams=beams,
            fov=math.radians(options.hfov_deg),
            max_range=self.max_range,
            no_return="inf",
            compass=context.compass is not None,
        )
        self._floor = np.asarray(colours[1], dtype=np.float32)
        self._sky = np.asarray(colours[2], dtype=np.float32)
        threshold = max(30.0, 4.0 * options.pixel_noise)
        self._floor_low, self._floor_high = _box(colours[1], threshold)
        self._sky_low, self._sky_high = _box(colours[2], threshold)
        self._rng = context.rng
        self._compass = context.compass
        self.last_image: NDArray[np.uint8] | None = None

    @property
    def info(self) -> SensorInfo:
        """What the sensor declares: beams, fov, max range, ``no_return = "inf"``, compass."""
        return self._info

    def sense(self, pose: Pose) -> View:
        """The view at ``pose``: render the image, then recover the range of every column.

        Args:
            pose: the true pose (not changed).

        Returns:
            The view, with the compass reading when the compass is on.
        """
        ranges = self._ranges(pose)
        heading = float(pose.heading)
        compass = None if self._compass is None else self._compass.read(heading)
        return View(ranges, self.bearings, self.max_range, "inf", compass)

    def sense_batch(self, poses: NDArray[np.float64]) -> ViewBatch:
        """The views at many poses, one image each.

        Args:
            poses: ``(n, 3)`` rows ``[x, y, heading]`` (not changed).

        Returns:
            A batch whose row ``i`` is the view at ``poses[i]``.

        Raises:
            ValueError: ``poses`` is not an ``(n, 3)`` array.
        """
        poses = pose_rows(poses)
        ranges = np.empty((poses.shape[0], self._info.beams), dtype=np.float64)
        for i, (x, y, heading) in enumerate(poses):
            ranges[i] = self._ranges(Pose(float(x), float(y), float(heading)))
        compass = None if self._compass is None else self._compass.read_many(poses[:, 2].copy())
        return ViewBatch(ranges, self.bearings, self.max_range, "inf", compass)

    # -- the conversion ----------------------------------------------------------------------

    def _ranges(self, pose: Pose) -> NDArray[np.float64]:
        image = render(self.context.scene, pose, self.settings, self._rng)
        self.last_image = image
        return self._bin(self.column_ranges(image))

    def wall_mask(self, image: NDArray[np.uint8]) -> NDArray[np.bool_]:
        """The pixels of ``image`` that are neither floor nor sky, cleaned by morphology.

        A pixel is floor (or sky) when each of its channels is within the threshold of the
        floor's (or sky's) colour (``cv2.inRange``).
        """
        background = cv2.bitwise_or(
            cv2.inRange(image, self._floor_low, self._floor_high),
            cv2.inRange(image, self._sky_low, self._sky_high),
        )
        wall = (background == 0).astype(np.uint8)
        wall = cv2.morphologyEx(wall, cv2.MORPH_OPEN, _KERNEL)
        wall = cv2.morphologyEx(wall, cv2.MORPH_CLOSE, _KERNEL)
        mask: NDArray[np.bool_] = wall.astype(bool)
        return mask

    def column_ranges(self, image: NDArray[np.uint8]) -> NDArray[np.float64]:
        """The range seen by every column of ``image`` (image order, left to right; ``inf``
        where the column has no usable wall edge or the range reaches ``max_range``)."""
        rows, width = image.shape[:2]
        mask = self.wall_mask(image)
        pixels = image.astype(np.float32)
        seen = mask.any(axis=0)
        top = np.argmax(mask, axis=0)
        bottom = rows - 1 - np.argmax(mask[::-1], axis=0)
        cols = np.arange(width)
        # The column's wall colour: the mean of the three pixels in the middle of its wall.
        middle = (top + bottom) // 2
        wall = (
            pixels[np.maximum(middle - 1, 0), cols]
            + pixels[middle, cols]
            + pixels[np.minimum(middle + 1, rows - 1), cols]
        ) / 3.0
        e_top = self._edge(pixels, mask, wall, self._sky, top, cols, -1)
        e_bottom = self._edge(pixels, mask, wall, self._floor, bottom, cols, +1)
        top_cut = top <= 0
        bottom_cut = bottom >= rows - 1
        f = self.fy
        with np.errstate(divide="ignore", invalid="ignore"):
            both = f * self.wall_height / (e_bottom - e_top)
            from_bottom = f * self.camera_height / (e_bottom - self.cy)
            from_top = f * (self.wall_height - self.camera_height) / (self.cy - e_top)
        depth = np.where(top_cut, from_bottom, np.where(bottom_cut, from_top, both))
        usable = seen & ~(top_cut & bottom_cut) & np.isfinite(depth) & (depth > 0)
        ranges = np.where(usable, depth / self._cos, np.inf)
        ranges[ranges >= self.max_range] = np.inf
        return ranges

    @staticmethod
    def _edge(
        pixels: NDArray[np.float32],
        mask: NDArray[np.bool_],
        wall: NDArray[np.float32],
        background: NDArray[np.float32],
        edge: NDArray[np.intp],
        cols: NDArray[np.intp],
        side: int,
    ) -> NDArray[np.float64]:
        """The sub-pixel position of a wall edge in every column.

        ``edge`` is the first (``side = -1``, top) or last (``side = +1``, bottom) wall row.
        The fractions of wall in the three rows around it (each pixel's colour between the
        background's and the column's wall colour) are summed: the top edge lies at
        ``edge + 2 - sum``, the bottom edge (the wall's far boundary) at ``edge - 1 + sum``.
        """
        rows = pixels.shape[0]
        span = wall - background
        norm2 = np.einsum("uc,uc->u", span, span)
        total = np.zeros(cols.shape[0], dtype=np.float64)
        for offset in (-1, 0, 1):
            r = edge + offset
            inside = (r >= 0) & (r < rows)
            rc = np.clip(r, 0, rows - 1)
            p = pixels[rc, cols] - background
            with np.errstate(divide="ignore", invalid="ignore"):
                alpha = np.einsum("uc,uc->u", p, span) / norm2
            alpha = np.where(norm2 > 100.0, np.clip(alpha, 0.0, 1.0), mask[rc, cols])
            total += np.where(inside, alpha, 0.0)
        if side < 0:
            return edge + 2.0 - total
        return edge - 1.0 + total

    def _bin(self, columns: NDArray[np.float64]) -> NDArray[np.float64]:
        """The beams' ranges from the columns' ranges (counter-clockwise; medians of bins)."""
        reversed_ = columns[::-1]
        beams = self._info.beams
        if beams == columns.shape[0]:
            return np.ascontiguousarray(reversed_)
        if self._even:
            binned: NDArray[np.float64] = np.median(reversed_.reshape(beams, -1), axis=1)
            return binned
        return np.array([np.median(columns[b]) for b in self._bins], dtype=np.float64)


def _box(colour: tuple[int, int, int], threshold: float) -> tuple[NDArray[np.uint8], ...]:
    """The ``cv2.inRange`` bounds of the colours within ``threshold`` of ``colour``."""
    c = np.asarray(colour, dtype=np.float64)
    low = np.clip(np.ceil(c - threshold), 0, 255).astype(np.uint8)
    high = np.clip(np.floor(c + threshold), 0, 255).astype(np.uint8)
    return low, high


def _validate(
    options: CameraCVOptions, wall_height: float, camera_height: float
) -> tuple[tuple[int, int, int], tuple[int, int, int], tuple[int, int, int]]:
    """Raise :class:`ConfigError` with one sentence for the first option out of range (the
    rules its fields declare, then the relations between options and the world); return the
    wall, floor and sky colours as tuples."""
    validate_options(options, _WHERE)
    rendered = options.width * options.height * options.supersample**2
    if rendered > MAX_IMAGE_PIXELS:
        raise ConfigError(
            f"{_WHERE}: options width x height x supersample^2 ({options.width} x "
            f"{options.height} x {options.supersample}^2 = {rendered}) must be at most "
            f"{MAX_IMAGE_PIXELS} rendered pixels."
        )
    if camera_height >= wall_height:
        raise ConfigError(
            f"{_WHERE}: option 'camera_height' ({camera_height:g}) must be below the wall "
            f"height ({wall_height:g}): a camera at or above the walls sees no wall top edge."
        )
    if options.beams != 0 and not 2 <= options.beams <= options.width:
        raise ConfigError(
            f"{_WHERE}: option 'beams' must be 0 or an integer in [2, width = {options.width}], "
            f"not {options.beams!r}."
        )
    return (
        _rgb(options.wall_colour),
        _rgb(options.floor_colour),
        _rgb(options.sky_colour),
    )


def _rgb(value: tuple[int, int, int] | list[int]) -> tuple[int, int, int]:
    return (int(value[0]), int(value[1]), int(value[2]))


@hookimpl
def viewatlas_register_sensor(registry: Registry) -> None:
    """Register the sensor ``camera-cv``."""
    registry.add(
        "camera-cv",
        CameraCV,
        options=CameraCVOptions,
        summary="colour camera rendered with open3d, ranges recovered from it with OpenCV",
        capabilities=("pose", "batch", "deterministic"),
    )


__all__ = ["CameraCV", "CameraCVOptions"]
