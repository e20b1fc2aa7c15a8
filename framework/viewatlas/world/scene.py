"""The world extruded into 3D for open3d's ray casting.

Every wall and obstacle edge becomes a vertical quad from ``z = 0`` to the world's wall height.
The 2D sensors cast their rays in the plane ``z = wall_height / 2``; since the quads have no
caps, the 3D distance from a point of that plane to the scene is the 2D distance to the
nearest edge, which the simulator uses for collisions.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from viewatlas.world.world import World


class WorldScene:
    """An open3d ``RaycastingScene`` holding the extruded walls and obstacles of a world."""

    def __init__(self, world: World) -> None:
        import open3d as o3d  # here, not at import: building a plugin host casts no ray

        self._tensor = o3d.core.Tensor.from_numpy
        self.world = world
        self.z = 0.5 * world.wall_height
        seg = world.segments()
        n = seg.shape[0]
        h = world.wall_height
        vertices = np.empty((4 * n, 3), dtype=np.float32)
        vertices[0::4] = np.column_stack([seg[:, 0], seg[:, 1], np.zeros(n)])
        vertices[1::4] = np.column_stack([seg[:, 2], seg[:, 3], np.zeros(n)])
        vertices[2::4] = np.column_stack([seg[:, 2], seg[:, 3], np.full(n, h)])
        vertices[3::4] = np.column_stack([seg[:, 0], seg[:, 1], np.full(n, h)])
        base = 4 * np.arange(n, dtype=np.uint32)[:, None]
        corners = np.array([[0, 1, 2], [0, 2, 3]], dtype=np.uint32)
        triangles = np.vstack([base + corners[0], base + corners[1]])
        self.segment_of_triangle = np.concatenate([np.arange(n), np.arange(n)])
        self.scene = o3d.t.geometry.RaycastingScene()
        self.scene.add_triangles(
            o3d.core.Tensor.from_numpy(vertices),
            o3d.core.Tensor.from_numpy(np.ascontiguousarray(triangles)),
        )

    def cast(
        self, origins: NDArray[np.float64], directions: NDArray[np.float64]
    ) -> NDArray[np.float64]:
        """Distances along 2D rays to the first wall (``inf`` when none), in one call.

        Args:
            origins: ``(n, 2)`` ray origins.
            directions: ``(n, 2)`` unit directions.
        """
        n = origins.shape[0]
        rays = np.empty((n, 6), dtype=np.float32)
        rays[:, 0:2] = origins
        rays[:, 2] = self.z
        rays[:, 3:5] = directions
        rays[:, 5] = 0.0
        hits = self.scene.cast_rays(self._tensor(rays))
        return np.asarray(hits["t_hit"].numpy(), dtype=np.float64)

    def clearance(self, points: NDArray[np.float64]) -> NDArray[np.float64]:
        """The distance from each ``(n, 2)`` point to the nearest wall or obstacle edge."""
        n = points.shape[0]
        q = np.empty((n, 3), dtype=np.float32)
        q[:, 0:2] = points
        q[:, 2] = self.z
        distance = self.scene.compute_distance(self._tensor(q))
        return np.asarray(distance.numpy(), dtype=np.float64)
