"""Batched LiDAR and contact geometry on occupancy grids: N envs at once, no PyBullet.

It reproduces what the PyBullet env sees. ``build_walls`` gives every merged rectangle
(``merge_cells``) of a map's boundary cells (non-free cells touching free space) its own box
sides, so a wall face lies on a cell edge wherever the two cells belong to different boxes and
one of them to a box. A ray starting inside a box hits that box's far side; one starting behind a
thin wall never sees it; interior unknown space is invisible, as in PyBullet. The human, a capsule
whose cross-section at the LiDAR's height is a circle, is hit only ahead of the ray's start, as
Bullet's convex ray cast does: from inside it, a ray heading towards the centre hits at its start,
one heading away misses.

Envs may live on different maps: ``GridWorlds`` pads the maps to one shape and every query takes a
map index per env. Contacts follow ``GuideEnv._check_contacts``: a disc touches the walls when its
distance to a wall box is <= its radius (PyBullet's contact distance <= 0); the robot is its two
body circles (``RobotConfig``, the footprint of ``guide_env/geometry.py``); robot and human touch
at a gap below the sum of radii; the rope is blocked where ``segment_is_free`` says so.

The body circles stand in for the Laikago's chassis mesh, whose planar hull spans x -0.301 to
0.276 m and y +-0.194 m: they reach up to 0.10 m beyond it along the body axis (0.38 m against
0.28 m ahead, 0.30 m behind) and fall short of its front corners by up to 15 mm, so PyBullet
finds a wall contact there that the circles miss by at most 15 mm, and the circles find contacts
that the mesh clears by up to 0.1 m (tests/env/test_grid_sensing.py measures it).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numba import njit
from scipy import ndimage

from guide_env.config import RobotConfig
from guide_env.geometry import body_circles_batch
from guide_env.maps import OccupancyGrid
from guide_env.sensors import LIDAR_MIN_RANGE
from guide_env.walls import merge_cells

# Free space is skipped by jumps of the distance bound only where it exceeds this many cells:
# nearer walls, stepping cell by cell costs less than restarting the traversal.
_JUMP_CELLS = 2.0
# A jump stops this many cells short of the bound, so it never lands on a box's edge.
_JUMP_GUARD = 1e-6


@dataclass(frozen=True, eq=False)
class GridWorlds:
    """Maps padded to one (H, W), indexed by map; cells beyond a map's own size are never read."""

    box: np.ndarray  # (M, H, W) int32: the wall box (merged rectangle) a cell belongs to, -1 none
    free: np.ndarray  # (M, H, W) bool: OccupancyGrid.free
    bound: np.ndarray  # (M, H, W) float32: a lower bound (m) on any point's distance to a box
    origin: np.ndarray  # (M, 2) m
    resolution: np.ndarray  # (M,) m per cell
    size: np.ndarray  # (M, 2) int64: each map's own (H, W)

    @classmethod
    def from_grids(cls, grids: Sequence[OccupancyGrid]) -> GridWorlds:
        """Stack maps in the order of ``grids``: map index k is ``grids[k]``."""
        if not len(grids) or not all(isinstance(g, OccupancyGrid) for g in grids):
            raise ValueError("grids must be a non-empty sequence of OccupancyGrid")
        h = max(g.shape[0] for g in grids)
        w = max(g.shape[1] for g in grids)
        box = np.full((len(grids), h, w), -1, np.int32)
        free = np.zeros((len(grids), h, w), bool)
        bound = np.zeros((len(grids), h, w), np.float32)
        for k, g in enumerate(grids):
            gh, gw = g.shape
            for i, (x0, y0, x1, y1) in enumerate(merge_cells(g.boundary_mask)):
                box[k, y0:y1, x0:x1] = i
            free[k, :gh, :gw] = g.free
            bound[k, :gh, :gw] = _distance_bound(g)
        return cls(box, free, bound, np.array([g.origin for g in grids], float),
                   np.array([g.resolution for g in grids], float), np.array([g.shape for g in grids], np.int64))

    def __len__(self) -> int:
        return len(self.box)


def _distance_bound(grid: OccupancyGrid) -> np.ndarray:
    """Per cell: a lower bound (m) on the distance from any of its points to any boundary cell.

    Two points of cells whose centres are D cells apart are at least D - sqrt(2) cells apart; a
    micrometre off keeps the bound a bound once rounded to float32.
    """
    if not grid.boundary_mask.any():
        return np.full(grid.shape, np.inf)
    centres = ndimage.distance_transform_edt(~grid.boundary_mask)
    return np.maximum((centres - math.sqrt(2.0)) * grid.resolution - 1e-6, 0.0)


# --- ray march ---------------------------------------------------------------------------------


@njit(cache=True)
def _cell(g: float, d: float, n: int) -> int:
    """The cell index along one axis of a point at grid coordinate g on a ray of direction d."""
    i = math.floor(g)
    if d < 0.0 and i == g:  # on a cell edge, heading down: the cell below
        i -= 1
    return min(max(int(i), 0), n - 1)


@njit(cache=True)
def _march(box: np.ndarray, bound: np.ndarray, iq: float, h: int, w: int, gx: float, gy: float,
           dx: float, dy: float, s0: float, s1: float) -> float:
    """Ray (gx, gy) + s (dx, dy) in cells (iq per metre): s of the first box face in [s0, s1], else s1."""
    # Clip to the map's rectangle: no geometry lies outside it.
    lo, hi = s0, s1
    for g, d, n in ((gx, dx, w), (gy, dy, h)):
        if d == 0.0:
            if g < 0.0 or g >= n:
                return s1
        else:
            a, b = -g / d, (n - g) / d
            lo, hi = max(lo, min(a, b)), min(hi, max(a, b))
    if lo >= hi:
        return s1
    s = lo
    ix, iy = _cell(gx + s * dx, dx, w), _cell(gy + s * dy, dy, h)
    cur = box[iy, ix]
    if s > s0 and cur >= 0:  # entering the map straight into a box: its face on the map's edge
        return s
    sx, sy = (1 if dx > 0.0 else -1), (1 if dy > 0.0 else -1)
    ddx = 1.0 / abs(dx) if dx != 0.0 else np.inf
    ddy = 1.0 / abs(dy) if dy != 0.0 else np.inf
    restart = True
    tmx = tmy = 0.0
    while True:
        jump = bound[iy, ix] * iq
        if jump > _JUMP_CELLS:
            # No box lies within `jump` of this point, so no face does either.
            s += jump - _JUMP_GUARD
            if s >= hi:
                return s1
            ix, iy = _cell(gx + s * dx, dx, w), _cell(gy + s * dy, dy, h)
            cur = box[iy, ix]
            restart = True
            continue
        if restart:
            tmx = ((ix + (sx > 0)) - gx) / dx if dx != 0.0 else np.inf
            tmy = ((iy + (sy > 0)) - gy) / dy if dy != 0.0 else np.inf
            restart = False
        if tmx <= tmy:
            s, ix, tmx = tmx, ix + sx, tmx + ddx
        else:
            s, iy, tmy = tmy, iy + sy, tmy + ddy
        if s > s1:
            return s1
        inside = 0 <= ix < w and 0 <= iy < h
        nxt = box[iy, ix] if inside else -1
        if nxt != cur and (nxt >= 0 or cur >= 0):
            return s
        if not inside:
            return s1
        cur = nxt


@njit(cache=True)
def _circle_ray(px: float, py: float, dx: float, dy: float, cx: float, cy: float, r: float, t0: float, t1: float) -> float:
    """t of a ray's hit on a circle in [t0, t1], t1 if none; from inside, only heading inwards."""
    mid = (cx - px) * dx + (cy - py) * dy
    disc = mid * mid - ((cx - px) ** 2 + (cy - py) ** 2 - r * r)
    if disc < 0.0 or mid <= t0:
        return t1
    return min(max(mid - math.sqrt(disc), t0), t1)


@njit(cache=True)
def _scan(box: np.ndarray, bound: np.ndarray, origin: np.ndarray, res: np.ndarray, size: np.ndarray, midx: np.ndarray,
          poses: np.ndarray, cos_b: np.ndarray, sin_b: np.ndarray, t0: float, t1: float, human: np.ndarray,
          radius: float, out: np.ndarray) -> None:
    """out[i, j]: the range of beam j from env i, walls and (radius > 0) the person."""
    for i in range(poses.shape[0]):
        m = midx[i]
        x, y, yaw = poses[i, 0], poses[i, 1], poses[i, 2]
        c, s = math.cos(yaw), math.sin(yaw)
        q, box_m, bound_m, h, w = res[m], box[m], bound[m], size[m, 0], size[m, 1]
        gx, gy, iq = (x - origin[m, 0]) / q, (y - origin[m, 1]) / q, 1.0 / q
        for j in range(cos_b.shape[0]):
            dx, dy = c * cos_b[j] - s * sin_b[j], s * cos_b[j] + c * sin_b[j]
            t = _march(box_m, bound_m, iq, h, w, gx, gy, dx, dy, t0 * iq, t1 * iq) * q
            if radius > 0.0:
                t = min(t, _circle_ray(x, y, dx, dy, human[i, 0], human[i, 1], radius, t0, t1))
            out[i, j] = min(max(t, t0), t1)


def lidar_ranges(
    worlds: GridWorlds,
    map_index: np.ndarray | int,
    poses: np.ndarray,
    angles: np.ndarray,
    max_range: float,
    min_range: float = LIDAR_MIN_RANGE,
    human_xy: np.ndarray | None = None,
    human_radius: float = 0.0,
) -> np.ndarray:
    """Noise-free ranges (N, B) in [min_range, max_range] of beams at ``angles`` (B,), body frame,
    from poses (N, 3) = (x, y, yaw): ``Lidar.scan`` before its noise, which the caller adds and
    clips to the same interval. ``human_xy`` (N, 2) with ``human_radius`` (the capsule's radius
    at the LiDAR's height) adds the person."""
    poses = _array("poses", poses, 3)
    n = len(poses)
    idx = _map_index(worlds, map_index, n)
    angles = np.asarray(angles, float)
    if angles.ndim != 1 or not len(angles):
        raise ValueError(f"angles must have shape (B,) with B >= 1, got {angles.shape}")
    if not 0.0 <= min_range < max_range:
        raise ValueError(f"max_range must exceed min_range >= 0, got {min_range!r} and {max_range!r}")
    if human_xy is None:
        human, radius = np.zeros((n, 2)), 0.0
    else:
        human, radius = _array("human_xy", human_xy, 2, n), float(human_radius)
        if not radius > 0.0:
            raise ValueError(f"human_radius must be > 0 with human_xy, got {human_radius!r}")
    out = np.empty((n, len(angles)))
    _scan(worlds.box, worlds.bound, worlds.origin, worlds.resolution, worlds.size, idx, poses,
          np.cos(angles), np.sin(angles), float(min_range), float(max_range), human, radius, out)
    return out


# --- contacts ----------------------------------------------------------------------------------


@njit(cache=True)
def _disc_hits(box: np.ndarray, bound: np.ndarray, origin: np.ndarray, res: np.ndarray, size: np.ndarray,
               midx: np.ndarray, centres: np.ndarray, r: float, out: np.ndarray) -> None:
    """out[i, k]: the disc of radius r at centres[i, k] reaches a wall box (distance <= r)."""
    for i in range(centres.shape[0]):
        m = midx[i]
        h, w, q = size[m, 0], size[m, 1], res[m]
        rc = r / q
        for k in range(centres.shape[1]):
            gx, gy = (centres[i, k, 0] - origin[m, 0]) / q, (centres[i, k, 1] - origin[m, 1]) / q
            out[i, k] = False
            ix, iy = math.floor(gx), math.floor(gy)
            if 0 <= ix < w and 0 <= iy < h and bound[m, iy, ix] > r:
                continue
            for jy in range(max(0, math.floor(gy - rc)), min(h - 1, math.floor(gy + rc)) + 1):
                ey = max(jy - gy, gy - jy - 1.0, 0.0)
                for jx in range(max(0, math.floor(gx - rc)), min(w - 1, math.floor(gx + rc)) + 1):
                    ex = max(jx - gx, gx - jx - 1.0, 0.0)
                    if box[m, jy, jx] >= 0 and ex * ex + ey * ey <= rc * rc:
                        out[i, k] = True
                        break
                if out[i, k]:
                    break


@njit(cache=True)
def _segments_blocked(free: np.ndarray, origin: np.ndarray, res: np.ndarray, size: np.ndarray, midx: np.ndarray,
                      a: np.ndarray, b: np.ndarray, out: np.ndarray) -> None:
    """out[i]: ``not OccupancyGrid.segment_is_free(a[i], b[i])``, by its own samples."""
    for i in range(a.shape[0]):
        m = midx[i]
        h, w, q = size[m, 0], size[m, 1], res[m]
        dx, dy = b[i, 0] - a[i, 0], b[i, 1] - a[i, 1]
        n = max(2, math.ceil(math.hypot(dx, dy) / (0.5 * q)) + 1)
        out[i] = False
        for k in range(n):
            f = k / (n - 1)
            ix = math.floor((a[i, 0] + f * dx - origin[m, 0]) / q)
            iy = math.floor((a[i, 1] + f * dy - origin[m, 1]) / q)
            if not (0 <= ix < w and 0 <= iy < h and free[m, iy, ix]):
                out[i] = True
                break


def disc_wall_contact(worlds: GridWorlds, map_index: np.ndarray | int, centres: np.ndarray, radius: float) -> np.ndarray:
    """(N, K) bool: the discs of ``radius`` at ``centres`` (N, K, 2) touch a wall (distance <= radius)."""
    c = np.asarray(centres, float)
    if c.ndim != 3 or c.shape[2] != 2:
        raise ValueError(f"centres must have shape (N, K, 2), got {c.shape}")
    if not radius >= 0.0:
        raise ValueError(f"radius must be >= 0, got {radius!r}")
    idx = _map_index(worlds, map_index, len(c))
    out = np.empty(c.shape[:2], bool)
    _disc_hits(worlds.box, worlds.bound, worlds.origin, worlds.resolution, worlds.size, idx,
               np.ascontiguousarray(c), float(radius), out)
    return out


def robot_wall_contact(worlds: GridWorlds, map_index: np.ndarray | int, poses: np.ndarray, robot: RobotConfig) -> np.ndarray:
    """(N,) bool: a body circle of the robot at poses (N, 3) touches a wall."""
    poses = _array("poses", poses, 3)
    circles = body_circles_batch(poses[:, :2], poses[:, 2], robot.body_circle_offset)
    return disc_wall_contact(worlds, map_index, circles, robot.body_circle_radius).any(axis=1)


def human_wall_contact(worlds: GridWorlds, map_index: np.ndarray | int, human_xy: np.ndarray, radius: float) -> np.ndarray:
    """(N,) bool: the person's disc (their capsule's radius) at ``human_xy`` (N, 2) touches a wall."""
    return disc_wall_contact(worlds, map_index, _array("human_xy", human_xy, 2)[:, None], radius)[:, 0]


def robot_human_contact(poses: np.ndarray, human_xy: np.ndarray, robot: RobotConfig, human_radius: float) -> np.ndarray:
    """(N,) bool: a body circle is nearer the person than the sum of the radii."""
    poses = _array("poses", poses, 3)
    human = _array("human_xy", human_xy, 2, len(poses))
    circles = body_circles_batch(poses[:, :2], poses[:, 2], robot.body_circle_offset)
    gap = np.linalg.norm(circles - human[:, None], axis=2).min(axis=1)
    return gap < human_radius + robot.body_circle_radius


def segments_blocked(worlds: GridWorlds, map_index: np.ndarray | int, start: np.ndarray, end: np.ndarray) -> np.ndarray:
    """(N,) bool: the segment start-end (N, 2 each) leaves free space (``segment_is_free``'s rule):
    a rope touching a wall, or a wall between the camera and the person."""
    a = _array("start", start, 2)
    b = _array("end", end, 2, len(a))
    idx = _map_index(worlds, map_index, len(a))
    out = np.empty(len(a), bool)
    _segments_blocked(worlds.free, worlds.origin, worlds.resolution, worlds.size, idx, a, b, out)
    return out


# --- argument checks ---------------------------------------------------------------------------


def _array(name: str, value: np.ndarray, cols: int, rows: int | None = None) -> np.ndarray:
    a = np.ascontiguousarray(value, dtype=float)
    if a.ndim != 2 or a.shape[1] != cols or (rows is not None and len(a) != rows):
        want = f"({rows if rows is not None else 'N'}, {cols})"
        raise ValueError(f"{name} must have shape {want}, got {a.shape}")
    return a


def _map_index(worlds: GridWorlds, map_index: np.ndarray | int, n: int) -> np.ndarray:
    idx = np.asarray(map_index)
    if idx.ndim == 0:
        idx = np.full(n, idx)
    if idx.shape != (n,) or not np.issubdtype(idx.dtype, np.integer):
        raise ValueError(f"map_index must be an int or an integer array of shape ({n},), got {idx.dtype} {idx.shape}")
    if n and not (0 <= idx.min() and idx.max() < len(worlds)):
        raise ValueError(f"map_index must lie in [0, {len(worlds)}), got {idx.min()}..{idx.max()}")
    return idx.astype(np.int64)
