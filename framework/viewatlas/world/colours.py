"""The colours of the world's obstacles, shared by the camera (which sees them) and the
images (which draw them), so that a camera view and the supervisor's view agree."""

from __future__ import annotations


def obstacle_colours(n: int) -> list[tuple[float, float, float, float]]:
    """``n`` fill colours for obstacles: tab10 without its grey, then tab20's, cycled.

    >>> len(set(obstacle_colours(9)))
    9
    """
    import matplotlib as mpl

    tab10 = mpl.colormaps["tab10"]
    tab20 = mpl.colormaps["tab20"]
    palette = [tab10(i) for i in range(10) if i != 7]
    palette += [tab20(i) for i in range(1, 20, 2) if i not in (14, 15)]
    return [palette[i % len(palette)] for i in range(n)]
