"""What the real robot measures: 2-D LiDAR, human range/bearing, localization and the load cell.

Every reading is noisy, drawn from the env's generator; the comfort metrics never use them.
"""

from __future__ import annotations

import math

import numpy as np
import pybullet as pb

from guide_env.config import SensorConfig
from guide_env.geometry import wrap_trig
from guide_env.maps import OccupancyGrid

LIDAR_MIN_RANGE = 0.4  # rays start outside the robot's own body


class Lidar:
    """A planar scan by ``rayTestBatch``: one call per scan."""

    def __init__(self, client: int, cfg: SensorConfig) -> None:
        self.c, self.cfg = client, cfg
        self.angles = np.linspace(-math.pi, math.pi, cfg.lidar_beams, endpoint=False)
        self._cos, self._sin = np.cos(self.angles), np.sin(self.angles)
        self._span = cfg.lidar_range - LIDAR_MIN_RANGE

    def scan(self, x: float, y: float, yaw: float, rng: np.random.Generator) -> np.ndarray:
        cfg, c, s = self.cfg, math.cos(yaw), math.sin(yaw)
        dx, dy = c * self._cos - s * self._sin, s * self._cos + c * self._sin
        z = np.full_like(dx, cfg.lidar_height)
        start = np.stack([x + LIDAR_MIN_RANGE * dx, y + LIDAR_MIN_RANGE * dy, z], axis=1)
        end = np.stack([x + cfg.lidar_range * dx, y + cfg.lidar_range * dy, z], axis=1)
        hits = pb.rayTestBatch(start, end, physicsClientId=self.c)
        frac = np.fromiter((h[2] for h in hits), dtype=float, count=len(hits))
        ranges = LIDAR_MIN_RANGE + frac * self._span + rng.normal(0.0, cfg.lidar_sigma, size=frac.shape)
        return np.clip(ranges, LIDAR_MIN_RANGE, cfg.lidar_range)

def detect_human(
    robot_pose: tuple[float, float, float], human_xy: np.ndarray, grid: OccupancyGrid, cfg: SensorConfig, rng: np.random.Generator
) -> tuple[float, float] | None:
    """Range and bearing (robot body frame) of the human from the camera at the robot centre, or None."""
    x, y, yaw = robot_pose
    dx, dy = human_xy[0] - x, human_xy[1] - y
    rng_true = math.hypot(dx, dy)
    lo, hi = cfg.detect_range
    dropout = rng.random() < cfg.detect_dropout
    if dropout or not lo <= rng_true <= hi or not grid.segment_is_free((x, y), human_xy):
        return None
    bearing = math.atan2(dy, dx) - yaw + rng.normal(0.0, cfg.detect_sigma_bearing)
    return rng_true + rng.normal(0.0, cfg.detect_sigma_range), wrap_trig(bearing)


def localize(pose: tuple[float, float, float], cfg: SensorConfig, rng: np.random.Generator) -> tuple[float, float, float]:
    x, y, yaw = pose
    e = rng.normal(0.0, 1.0, size=3)
    yaw_m = yaw + cfg.loc_sigma_yaw * e[2]
    return x + cfg.loc_sigma_pos * e[0], y + cfg.loc_sigma_pos * e[1], wrap_trig(yaw_m)


class LoadCell:
    """The FCD's force sensor: true tension plus Gaussian noise (read at its own rate by the reel loop)."""

    def __init__(self, cfg: SensorConfig, rng: np.random.Generator) -> None:
        self.sigma, self.rng = cfg.load_cell_sigma, rng

    def __call__(self, tension: float) -> float:
        return tension + self.sigma * float(self.rng.standard_normal())


def downsample_scan(ranges: np.ndarray, bins: int) -> np.ndarray:
    """Minimum range in each of ``bins`` equal sectors: the nearest obstacle is what matters."""
    return ranges.reshape(bins, -1).min(axis=1)
