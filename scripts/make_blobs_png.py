"""Draw worlds/blobs.png, the PNG world's image: black blobs on white, with a black frame.

The image is 400 x 400 pixels for the 100 x 100 workspace of worlds/blobs.toml (4 pixels a
unit). Shapes are given in world units (y up) and drawn with OpenCV without anti-aliasing, so
the image is pure black and white and the same on every run:

    .venv/bin/python scripts/make_blobs_png.py [--out worlds/blobs.png]

The 4-pixel black frame stands for the workspace walls (the loader drops it); the half disc on
the east side touches the frame and is kept as an obstacle against the wall.
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

import cv2
import numpy as np

PIXELS = 400
SIZE = 100.0
SCALE = PIXELS / SIZE  # pixels per world unit
FRAME = 4  # pixels
BLACK = 0


def to_pixel(x: float, y: float) -> tuple[int, int]:
    """The pixel (column, row) whose centre is nearest the world point (x, y)."""
    return round(x * SCALE - 0.5), round((SIZE - y) * SCALE - 0.5)


def disc(image: np.ndarray, x: float, y: float, r: float) -> None:
    """A filled disc of radius r world units centred at (x, y)."""
    cv2.circle(image, to_pixel(x, y), round(r * SCALE), BLACK, thickness=-1, lineType=cv2.LINE_8)


def ellipse(image: np.ndarray, x: float, y: float, a: float, b: float, angle_deg: float) -> None:
    """A filled ellipse with half axes a, b, its a axis turned angle_deg counter-clockwise."""
    axes = (round(a * SCALE), round(b * SCALE))
    # Image rows point down, so a counter-clockwise world angle is clockwise in the image.
    cv2.ellipse(image, to_pixel(x, y), axes, -angle_deg, 0, 360, BLACK, -1, cv2.LINE_8)


def star_blob(image: np.ndarray, x: float, y: float, r: float) -> None:
    """An irregular blob: radius r (1 + 0.22 sin 3t + 0.1 cos 5t) around (x, y)."""
    t = np.linspace(0.0, 2.0 * math.pi, 180, endpoint=False)
    rho = r * (1.0 + 0.22 * np.sin(3.0 * t) + 0.1 * np.cos(5.0 * t))
    cols = np.round((x + rho * np.cos(t)) * SCALE - 0.5)
    rows = np.round((SIZE - (y + rho * np.sin(t))) * SCALE - 0.5)
    points = np.column_stack([cols, rows]).astype(np.int32)
    cv2.fillPoly(image, [points], BLACK, lineType=cv2.LINE_8)


def draw() -> np.ndarray:
    """The blobs world's image."""
    image = np.full((PIXELS, PIXELS), 255, dtype=np.uint8)
    cv2.rectangle(image, (0, 0), (PIXELS - 1, PIXELS - 1), BLACK, thickness=2 * FRAME)
    disc(image, 33.0, 34.0, 7.0)  # a round blob, lower left
    ellipse(image, 66.0, 32.0, 10.0, 5.5, 30.0)  # an ellipse, lower right
    star_blob(image, 50.0, 56.0, 9.0)  # an irregular blob in the middle
    disc(image, 29.0, 68.0, 6.0)  # a peanut of two discs, upper left
    disc(image, 37.0, 73.0, 5.0)
    disc(image, 67.0, 68.0, 5.5)  # a small round blob, upper right
    disc(image, 100.0, 52.0, 7.0)  # a half disc against the east wall
    disc(image, 7.0, 93.0, 3.5)  # a small blob in the north-west corner, outside the route
    return image


def main() -> None:
    """Write the image (atomically: a reader never sees half a PNG)."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    default = Path(__file__).resolve().parent.parent / "worlds" / "blobs.png"
    parser.add_argument("--out", type=Path, default=default)
    args = parser.parse_args()
    from viewatlas.core.atomic import atomic_path

    with atomic_path(args.out) as tmp:
        if not cv2.imwrite(str(tmp), draw()):
            raise SystemExit(f"could not write {args.out}")
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
