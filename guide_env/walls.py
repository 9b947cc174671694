"""Collision geometry of a map: boundary cells merged into boxes, grouped into a few mesh bodies.

Hundreds of separate bodies make PyBullet's broadphase tens of times slower, so the boxes' sides
go into at most ``max_bodies`` static triangle-mesh bodies, each a spatial tile of the map.
"""

from __future__ import annotations

import numpy as np
import pybullet as pb

from guide_env.maps import OccupancyGrid


def merge_cells(mask: np.ndarray) -> list[tuple[int, int, int, int]]:
    """Cover the True cells of ``mask`` with rectangles (ix0, iy0, ix1, iy1), end-exclusive.

    Row runs are merged with identical runs in the rows above; the cover is exact.
    """
    rects: list[tuple[int, int, int, int]] = []
    open_runs: dict[tuple[int, int], int] = {}  # (ix0, ix1) -> iy0 of a rectangle still growing
    for iy in range(mask.shape[0] + 1):
        runs: set[tuple[int, int]] = set()
        if iy < mask.shape[0]:
            row = np.concatenate([[False], mask[iy], [False]])
            edges = np.flatnonzero(row[1:] != row[:-1])
            runs = set(zip(edges[::2].tolist(), edges[1::2].tolist()))
        for run in list(open_runs):
            if run not in runs:
                rects.append((run[0], open_runs.pop(run), run[1], iy))
        for run in runs:
            open_runs.setdefault(run, iy)
    return rects


def build_walls(client: int, grid: OccupancyGrid, height: float = 2.0, max_bodies: int = 9) -> list[int]:
    """Create static triangle-mesh bodies for every non-free cell that borders free space.

    Boxes become the side faces of a concave mesh: PyBullet caps a compound shape at 16
    children, while one BVH mesh per tile holds thousands of boxes at the cost of one body.
    """
    rects = np.array(merge_cells(grid.boundary_mask), dtype=float) * grid.resolution
    rects[:, [0, 2]] += grid.origin[0]
    rects[:, [1, 3]] += grid.origin[1]
    tiles = max(1, int(np.floor(np.sqrt(max_bodies))))
    xmin, xmax, ymin, ymax = grid.extent
    cx, cy = (rects[:, 0] + rects[:, 2]) / 2, (rects[:, 1] + rects[:, 3]) / 2
    tx = np.minimum(((cx - xmin) / (xmax - xmin) * tiles).astype(int), tiles - 1)
    ty = np.minimum(((cy - ymin) / (ymax - ymin) * tiles).astype(int), tiles - 1)
    bodies = []
    for tile in np.unique(tx * tiles + ty):
        vertices, indices = _box_sides(rects[tx * tiles + ty == tile], height)
        shape = pb.createCollisionShape(pb.GEOM_MESH, vertices=vertices, indices=indices, physicsClientId=client)
        visual = pb.createVisualShape(
            pb.GEOM_MESH, vertices=vertices, indices=indices, rgbaColor=[0.55, 0.55, 0.6, 1.0], physicsClientId=client
        )
        bodies.append(pb.createMultiBody(0.0, shape, visual, physicsClientId=client))
    return bodies


def _box_sides(rects: np.ndarray, height: float) -> tuple[list[list[float]], list[int]]:
    """Vertices and triangle indices of the four sides and top of each rectangle, extruded."""
    x0, y0, x1, y1 = rects.T
    corners = np.stack([np.stack([x0, y0], 1), np.stack([x1, y0], 1), np.stack([x1, y1], 1), np.stack([x0, y1], 1)], 1)
    n = len(rects)
    low = np.concatenate([corners, np.zeros((n, 4, 1))], axis=2)
    high = np.concatenate([corners, np.full((n, 4, 1), height)], axis=2)
    verts = np.concatenate([low, high], axis=1).reshape(-1, 3)  # per box: 4 low then 4 high
    tri = []
    for k in range(4):
        a, b = k, (k + 1) % 4
        tri += [(a, b, b + 4), (a, b + 4, a + 4)]
    tri += [(4, 5, 6), (4, 6, 7)]
    idx = (np.arange(n)[:, None, None] * 8 + np.array(tri)[None]).reshape(-1)
    return verts.tolist(), idx.tolist()
