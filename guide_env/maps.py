"""Occupancy grids in the ROS map_server format, and the queries every module needs.

Cell ``[iy, ix]`` covers ``origin + (ix, iy) * resolution`` to one resolution beyond; row 0 is
the bottom of the map (the PGM's last row), so array rows grow with world y.
"""

from __future__ import annotations

import functools
import math
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import yaml
from PIL import Image
from scipy import ndimage
from scipy.spatial import cKDTree

from guide_env.fileio import atomic_write
from guide_env.loader import ConfigError, build, param, positive, read_yaml


class MapError(ValueError):
    """A map or scenario file that cannot be used; the message says why."""


@dataclass(frozen=True, eq=False)
class OccupancyGrid:
    """A 2-D grid of free / non-free cells; non-free (occupied or unknown) is never walkable."""

    free: np.ndarray
    resolution: float
    origin: tuple[float, float] = (0.0, 0.0)
    occupied: np.ndarray | None = field(default=None, repr=False)

    def __post_init__(self) -> None:
        if self.free.ndim != 2 or self.free.dtype != bool:
            raise MapError(f"free must be a 2-D bool array, got {self.free.dtype} {self.free.shape}")
        if not self.resolution > 0:
            raise MapError(f"resolution must be > 0, got {self.resolution}")
        if not self.free.any():
            raise MapError("the map has no free cell")

    @property
    def shape(self) -> tuple[int, int]:
        return self.free.shape  # type: ignore[return-value]

    @property
    def extent(self) -> tuple[float, float, float, float]:
        """(x_min, x_max, y_min, y_max) in metres."""
        h, w = self.shape
        x0, y0 = self.origin
        return x0, x0 + w * self.resolution, y0, y0 + h * self.resolution

    def world_to_cell(self, xy: np.ndarray) -> np.ndarray:
        """Integer (ix, iy) of world points, shape (..., 2); may lie outside the grid."""
        xy = np.asarray(xy, dtype=float)
        return np.floor((xy - np.asarray(self.origin)) / self.resolution).astype(int)

    def cell_centers(self, ix: np.ndarray, iy: np.ndarray) -> np.ndarray:
        return np.stack([ix, iy], axis=-1) * self.resolution + np.asarray(self.origin) + 0.5 * self.resolution

    def is_free(self, xy: np.ndarray) -> np.ndarray:
        """True where the points fall in free cells (outside the map is not free)."""
        c = self.world_to_cell(xy)
        h, w = self.shape
        inside = (c[..., 0] >= 0) & (c[..., 0] < w) & (c[..., 1] >= 0) & (c[..., 1] < h)
        out = np.zeros(c.shape[:-1], dtype=bool)
        out[inside] = self.free[c[..., 1][inside], c[..., 0][inside]]
        return out

    @functools.cached_property
    def clearance_field(self) -> np.ndarray:
        """Per cell (iy, ix): distance (m) from its centre to the nearest non-free cell's edge."""
        padded = np.pad(self.free, 1, constant_values=False)
        dist = ndimage.distance_transform_edt(padded)[1:-1, 1:-1]
        return np.maximum(dist - 0.5, 0.0) * self.resolution

    def clearance(self, xy: np.ndarray) -> np.ndarray:
        """Distance (m) from points to the nearest non-free cell, by cell; 0 outside free space."""
        c = self.world_to_cell(xy)
        h, w = self.shape
        inside = (c[..., 0] >= 0) & (c[..., 0] < w) & (c[..., 1] >= 0) & (c[..., 1] < h)
        out = np.zeros(c.shape[:-1])
        out[inside] = self.clearance_field[c[..., 1][inside], c[..., 0][inside]]
        return out

    @functools.cached_property
    def boundary_mask(self) -> np.ndarray:
        """Non-free cells that touch free space (8-neighbourhood): the walls that matter."""
        near_free = ndimage.binary_dilation(self.free, structure=np.ones((3, 3), bool))
        return near_free & ~self.free

    @functools.cached_property
    def boundary_points(self) -> np.ndarray:
        """World centres (n, 2) of the boundary cells."""
        iy, ix = np.nonzero(self.boundary_mask)
        return self.cell_centers(ix, iy)

    @functools.cached_property
    def boundary_tree(self) -> cKDTree:
        """A k-d tree of `boundary_points`, built once per map (the shield, the MPC's obstacle
        points and `nearest_obstacles` query it)."""
        return cKDTree(self.boundary_points)

    def wall_distance(self, xy: np.ndarray) -> np.ndarray:
        """Distance (m) from points (n, 2) to the nearest boundary cell's centre less half a cell
        (its edge, within 1 cm off the cell's axes): continuous, where `clearance` steps by a
        cell; inf on a map with no walls."""
        xy = np.asarray(xy, float)
        if not len(self.boundary_points):
            return np.full(len(xy), np.inf)
        d, _ = self.boundary_tree.query(xy)
        return np.maximum(d - 0.5 * self.resolution, 0.0)

    def nearest_obstacles(self, xy: np.ndarray, k: int, pad_distance: float = 100.0) -> np.ndarray:
        """The k boundary points nearest to xy, shape (k, 2), padded far away if fewer exist."""
        n = len(self.boundary_points)
        out = np.tile(np.asarray(xy, float) + pad_distance, (k, 1))
        if n:
            _, idx = self.boundary_tree.query(np.asarray(xy, float), k=min(k, n))
            idx = np.atleast_1d(idx)
            out[: len(idx)] = self.boundary_points[idx]
        return out

    def segment_is_free(self, a: np.ndarray, b: np.ndarray, margin: float = 0.0) -> bool:
        """True if the straight segment a-b stays in free space with the given clearance."""
        a, b = np.asarray(a, float), np.asarray(b, float)
        d = b - a
        n = max(2, int(math.ceil(math.hypot(d[0], d[1]) / (0.5 * self.resolution))) + 1)
        pts = a + (np.arange(n) / (n - 1))[:, None] * d
        if margin <= 0.0:
            return bool(self.is_free(pts).all())
        return bool((self.clearance(pts) >= margin).all())

    def connected(self, a: np.ndarray, b: np.ndarray) -> bool:
        """True if free cells connect the two points (4-neighbourhood)."""
        labels, _ = ndimage.label(self.free)
        ca, cb = self.world_to_cell(a), self.world_to_cell(b)
        if not (self.is_free(a) and self.is_free(b)):
            return False
        return bool(labels[ca[1], ca[0]] == labels[cb[1], cb[0]])


def _origin_problem(origin: list[float]) -> str | None:
    if len(origin) not in (2, 3):
        return "must be [x, y, yaw]"
    if len(origin) == 3 and abs(origin[2]) > 1e-9:
        return "must have yaw 0 (a rotated origin is not supported)"
    return None


@dataclass(frozen=True)
class MapFile:
    """The keys of a ROS map_server map YAML (thresholds are occupancy probabilities)."""

    image: str
    resolution: float = positive()  # m per cell
    origin: list[float] = param(check=_origin_problem)  # m, m, rad: the world pose of the bottom-left cell
    negate: int = param(0, choices=(0, 1))
    occupied_thresh: float = param(0.65, ge=0, le=1)
    free_thresh: float = param(0.196, ge=0, le=1)
    mode: str = param("trinary", choices=("trinary", "scale"))

    def __post_init__(self) -> None:
        if not self.free_thresh < self.occupied_thresh:
            raise ConfigError(f"free_thresh: must be < occupied_thresh ({self.occupied_thresh:g}), got {self.free_thresh!r}")


def load_map(yaml_path: str | os.PathLike) -> OccupancyGrid:
    """Load a ROS map_server map (YAML + image), honouring its thresholds and ``negate``."""
    path = Path(yaml_path)
    try:
        data = read_yaml(path, what="map file")
    except ConfigError as e:
        raise MapError(str(e)) from None
    try:
        meta = build(MapFile, data)
    except ConfigError as e:
        raise MapError(f"map file {path}: {e}") from None
    image_path = path.parent / meta.image
    try:
        img = Image.open(image_path)
        img.load()
    except FileNotFoundError:
        raise MapError(f"map image not found: {image_path} (named by {path})") from None
    except OSError as e:
        raise MapError(f"map image {image_path} cannot be read: {e}") from None
    pixels = np.asarray(img.convert("L"), dtype=float)
    # map_server: p = (255 - value) / 255 is the occupancy probability, unless negated.
    p = pixels / 255.0 if meta.negate else (255.0 - pixels) / 255.0
    p = p[::-1]  # image row 0 is the top of the map
    return OccupancyGrid(
        free=p < meta.free_thresh,
        occupied=p > meta.occupied_thresh,
        resolution=meta.resolution,
        origin=(meta.origin[0], meta.origin[1]),
    )


def save_map(grid: OccupancyGrid, yaml_path: str | os.PathLike) -> None:
    """Write a grid as trinary map_server YAML + PGM (free 254, occupied 0, unknown 205), atomically."""
    path = Path(yaml_path)
    pgm = path.with_suffix(".pgm")
    occupied = grid.occupied if grid.occupied is not None else ~grid.free
    img = np.full(grid.shape, 205, dtype=np.uint8)
    img[grid.free] = 254
    img[occupied & ~grid.free] = 0
    meta = {
        "image": pgm.name,
        "resolution": grid.resolution,
        "origin": [grid.origin[0], grid.origin[1], 0.0],
        "negate": 0,
        "occupied_thresh": 0.65,
        "free_thresh": 0.196,
    }
    atomic_write(pgm, lambda f: Image.fromarray(img[::-1]).save(f, format="PPM"))
    atomic_write(path, lambda f: f.write(yaml.safe_dump(meta, sort_keys=False).encode()))

