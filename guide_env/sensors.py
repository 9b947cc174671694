"""What the simulated robot measures: 2-D LiDAR, human range/bearing, localization, odometry.

Every reading is noisy; the noise comes in as standard normals and uniforms from the env's
sensor stream (guide_env/noise.py); the load cell is read in the physics loop (guide_env/world.py).
The comfort metrics never use these readings.
"""

from __future__ import annotations

import math

import numpy as np
import pybullet as pb

from guide_env.config import SensorConfig

LIDAR_MIN_RANGE = 0.4  # rays start outside the robot's own body


class Lidar:
    """A planar scan by ``rayTestBatch``: one call per scan."""

    def __init__(self, client: int, cfg: SensorConfig) -> None:
        self.c, self.cfg = client, cfg
        self.angles = np.linspace(-math.pi, math.pi, cfg.lidar_beams, endpoint=False)
        self._cos, self._sin = np.cos(self.angles), np.sin(self.angles)
        self._span = cfg.lidar_range - LIDAR_MIN_RANGE

    def scan(self, x: float, y: float, yaw: float) -> np.ndarray:
        """Noise-free ranges (beams,) from the pose (``measure`` adds the noise)."""
        cfg, c, s = self.cfg, math.cos(yaw), math.sin(yaw)
        dx, dy = c * self._cos - s * self._sin, s * self._cos + c * self._sin
        z = np.full_like(dx, cfg.lidar_height)
        start = np.stack([x + LIDAR_MIN_RANGE * dx, y + LIDAR_MIN_RANGE * dy, z], axis=1)
        end = np.stack([x + cfg.lidar_range * dx, y + cfg.lidar_range * dy, z], axis=1)
        hits = pb.rayTestBatch(start, end, physicsClientId=self.c)
        frac = np.fromiter((h[2] for h in hits), dtype=float, count=len(hits))
        return LIDAR_MIN_RANGE + frac * self._span

def measure(cfg: SensorConfig, pose: np.ndarray, velocity: np.ndarray, human: np.ndarray, in_sight: np.ndarray,
            ranges: np.ndarray, noise: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """What k robots measure (both sim backends): from true poses (k, 3), world velocities
    (k, 3), people (k, 2), whether a wall hides each person (``in_sight`` (k,)) and noise-free
    LiDAR ranges (k, beams), with this step's ``noise`` (guide_env/noise.py's layout).

    Returns ``pose`` (localization), ``velocity_world`` (odometry, exact), ``detection`` (range,
    bearing) and ``detected`` (the camera saw the person: in range, in sight, no dropout), ``lidar``.
    """
    rel = human - pose[:, :2]
    dist = np.hypot(rel[:, 0], rel[:, 1])
    lo, hi = cfg.detect_range
    detected = (noise["dropout"][:, 0] >= cfg.detect_dropout) & (lo <= dist) & (dist <= hi) & in_sight
    d, e = noise["detect"], noise["localize"]
    bearing = _wrap_trig(np.arctan2(rel[:, 1], rel[:, 0]) - pose[:, 2] + cfg.detect_sigma_bearing * d[:, 0])
    return {
        "pose": np.stack([pose[:, 0] + cfg.loc_sigma_pos * e[:, 0], pose[:, 1] + cfg.loc_sigma_pos * e[:, 1],
                          _wrap_trig(pose[:, 2] + cfg.loc_sigma_yaw * e[:, 2])], axis=1),
        "velocity_world": np.asarray(velocity, float),
        "detection": np.stack([dist + cfg.detect_sigma_range * d[:, 1], bearing], axis=1),
        "detected": detected,
        "lidar": np.clip(ranges + cfg.lidar_sigma * noise["lidar"], LIDAR_MIN_RANGE, cfg.lidar_range),
    }


def _wrap_trig(a: np.ndarray) -> np.ndarray:
    """geometry.wrap_trig over arrays: numpy's sin, cos and atan2 round as math's do."""
    return np.arctan2(np.sin(a), np.cos(a))
