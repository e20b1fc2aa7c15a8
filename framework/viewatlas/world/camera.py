"""A rendered colour camera: the world's walls and obstacles seen by a pinhole camera.

The paper's Fig. 1b is the robot's colour view of the same scene whose 1D range image is
Fig. 1c. Here that view is ray cast with open3d's ``RaycastingScene`` (not its
``OffscreenRenderer``, which needs Vulkan): the world extruded into 3D
(:class:`viewatlas.world.scene.WorldScene`, vertical quads from ``z = 0`` to the wall height) is
seen from the robot's pose at ``camera_height``, looking along the heading, with one ray per
pixel from ``RaycastingScene.create_rays_pinhole`` and one ``cast_rays`` call.

* each obstacle has its own colour (:func:`viewatlas.world.colours.obstacle_colours`, the colours
  of the supervisor's view), the four outer walls one colour;
* a ray that hits nothing is floor when it points down (the plane ``z = 0``, hit analytically,
  so the floor shows up to the walls) and sky otherwise;
* walls are shaded by Lambert's law against a fixed light: ``ambient + (1 - ambient) |n . l|``
  with ``n`` the surface normal of the hit triangle (floor and sky stay flat);
* optional seeded Gaussian pixel noise (``pixel_noise`` grey levels) and supersampling (render
  ``supersample`` times larger, then ``cv2.resize`` with ``INTER_AREA``: anti-aliased edges).

The image convention is the usual one: row 0 is the top, column 0 the left of the image (the
robot's left). Pixel ``(v, u)`` looks along the bearing ``atan((cx - u - 0.5) / f)`` (positive
to the left) at the elevation ``atan((cy - v - 0.5) / f)``, with
``f = (width / 2) / tan(hfov / 2)``, ``cx = width / 2`` and ``cy = height / 2``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import cv2
import numpy as np
from numpy.typing import NDArray

from viewatlas.world.colours import obstacle_colours
from viewatlas.world.pose import Pose
from viewatlas.world.scene import WorldScene

if TYPE_CHECKING:
    import open3d as o3d

RGB = tuple[int, int, int]
"""A colour as 0-255 red, green, blue."""

WALL_COLOUR: RGB = (190, 190, 190)
FLOOR_COLOUR: RGB = (40, 40, 40)
SKY_COLOUR: RGB = (255, 255, 255)
LIGHT = (0.35, 0.8, 0.5)
"""The direction towards the light (normalised when used); mostly horizontal, since the walls
are vertical and only the horizontal part of the light shades them."""
AMBIENT = 0.6
"""The shading of a wall seen edge-on to the light, as a fraction of its colour."""


@dataclass(frozen=True, slots=True)
class RenderSettings:
    """How a camera image is rendered (all in world units, degrees and pixels).

    Attributes:
        width: the image width in pixels.
        height: the image height in pixels.
        hfov_deg: the horizontal field of view in degrees, in ``(0, 180)``.
        vfov_deg: the vertical field of view in degrees, in ``(0, 180)``; ``0`` means square
            pixels (the vertical focal length equals the horizontal one).
        camera_height: the height of the camera's centre above the floor.
        supersample: render this many times larger in each direction, then shrink.
        pixel_noise: the standard deviation of the Gaussian pixel noise, grey levels.
        wall_colour: the colour of the four outer walls.
        floor_colour: the colour of the floor (rays that go down and hit nothing).
        sky_colour: the colour of the sky (rays that go up and hit nothing).
    """

    width: int = 320
    height: int = 240
    hfov_deg: float = 90.0
    vfov_deg: float = 0.0
    camera_height: float = 4.0
    supersample: int = 1
    pixel_noise: float = 0.0
    wall_colour: RGB = WALL_COLOUR
    floor_colour: RGB = FLOOR_COLOUR
    sky_colour: RGB = SKY_COLOUR
    light: tuple[float, float, float] = field(default=LIGHT)


def focal_length(width: int, hfov_deg: float) -> float:
    """The focal length in pixels of a ``width``-pixel image with ``hfov_deg`` of view.

    >>> focal_length(320, 90.0)
    160.00000000000003
    """
    return 0.5 * width / math.tan(0.5 * math.radians(hfov_deg))


def focal_lengths(settings: RenderSettings) -> tuple[float, float]:
    """The horizontal and vertical focal lengths in pixels (equal for square pixels).

    >>> focal_lengths(RenderSettings(width=320, height=240, hfov_deg=90.0, vfov_deg=90.0))
    (160.0, 120.0)
    """
    fx = focal_length(settings.width, settings.hfov_deg)
    if settings.vfov_deg <= 0.0:
        return fx, fx
    return fx, focal_length(settings.height, settings.vfov_deg)


def segment_colours(scene: WorldScene, wall: RGB) -> NDArray[np.float32]:
    """The colour (0-255 RGB, float32) of every row of ``scene.world.segments()``.

    The four outer walls get ``wall``, each obstacle's edges the obstacle's own colour.
    """
    world = scene.world
    palette = obstacle_colours(len(world.obstacles))
    rows = [np.asarray(wall, dtype=np.float32)[None, :].repeat(4, axis=0)]
    for polygon, rgba in zip(world.obstacles, palette, strict=True):
        colour = np.array(rgba[:3], dtype=np.float32) * 255.0
        rows.append(colour[None, :].repeat(polygon.shape[0], axis=0))
    return np.vstack(rows)


def _tensor(x: float, y: float, z: float) -> o3d.core.Tensor:
    """A float32 open3d vector."""
    import open3d as o3d

    return o3d.core.Tensor.from_numpy(np.array([x, y, z], dtype=np.float32))


def render(
    scene: WorldScene,
    pose: Pose,
    options: RenderSettings,
    rng: np.random.Generator | None = None,
) -> NDArray[np.uint8]:
    """The camera image at ``pose``: an ``(height, width, 3)`` RGB uint8 array.

    Args:
        scene: the world extruded for ray casting.
        pose: the robot's true pose (the camera is at its centre, ``camera_height`` up).
        options: the image size, field of view, camera height, colours, noise, supersampling.
        rng: the generator of the pixel noise; required when ``options.pixel_noise > 0``.

    Returns:
        The image, row 0 at the top.

    Raises:
        ValueError: pixel noise is asked for without a generator.
    """
    import open3d as o3d

    k = int(options.supersample)
    width = options.width * k
    height = options.height * k
    h = float(options.camera_height)
    fx, fy = focal_lengths(options)
    c = math.cos(pose.heading)
    s = math.sin(pose.heading)
    # A pinhole camera with its own horizontal and vertical focal lengths (non-square pixels
    # let a wide camera keep tall walls): open3d's intrinsic/extrinsic form. Its camera frame
    # has x to the right, y down and z ahead; row 0 of the result is the top of the image.
    intrinsic = np.array([[fx * k, 0.0, 0.5 * width], [0.0, fy * k, 0.5 * height], [0.0, 0.0, 1.0]])
    rotation = np.array([[s, -c, 0.0], [0.0, 0.0, -1.0], [c, s, 0.0]])  # right, down, ahead
    extrinsic = np.eye(4)
    extrinsic[:3, :3] = rotation
    extrinsic[:3, 3] = -rotation @ np.array([pose.x, pose.y, h])
    rays = o3d.t.geometry.RaycastingScene.create_rays_pinhole(
        intrinsic_matrix=o3d.core.Tensor.from_numpy(intrinsic),
        extrinsic_matrix=o3d.core.Tensor.from_numpy(extrinsic),
        width_px=width,
        height_px=height,
    )
    hits = scene.scene.cast_rays(rays)
    t_hit = hits["t_hit"].numpy()
    ids = hits["primitive_ids"].numpy()
    normals = hits["primitive_normals"].numpy()
    dz = rays.numpy()[..., 5]
    hit = np.isfinite(t_hit)
    with np.errstate(divide="ignore"):
        t_floor = np.where(dz < 0.0, -h / np.where(dz < 0.0, dz, -1.0), np.inf)
    floor = (dz < 0.0) & (t_floor < t_hit)
    wall = hit & ~floor
    image = np.empty((height, width, 3), dtype=np.float32)
    image[...] = np.asarray(options.sky_colour, dtype=np.float32)
    image[floor] = np.asarray(options.floor_colour, dtype=np.float32)
    colours = segment_colours(scene, options.wall_colour)
    light = np.asarray(options.light, dtype=np.float32)
    light /= np.linalg.norm(light)
    seg = scene.segment_of_triangle[ids[wall]]
    lambert = np.abs(normals[wall] @ light)
    image[wall] = colours[seg] * (AMBIENT + (1.0 - AMBIENT) * lambert)[:, None]
    if k > 1:
        shrunk = cv2.resize(image, (options.width, options.height), interpolation=cv2.INTER_AREA)
        image = np.asarray(shrunk, dtype=np.float32)
    if options.pixel_noise > 0:
        if rng is None:
            raise ValueError("pixel noise needs a random generator")
        image += rng.normal(0.0, options.pixel_noise, image.shape).astype(np.float32)
    result: NDArray[np.uint8] = np.clip(np.rint(image), 0, 255).astype(np.uint8)
    return result


__all__ = [
    "AMBIENT",
    "FLOOR_COLOUR",
    "LIGHT",
    "RGB",
    "SKY_COLOUR",
    "WALL_COLOUR",
    "RenderSettings",
    "focal_length",
    "focal_lengths",
    "render",
    "segment_colours",
]
