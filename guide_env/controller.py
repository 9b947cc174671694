"""The one controller protocol, and the map between physical commands and normalised actions.

Every controller (MPC, PPO, baselines) sees only what a real robot has: the scenario (map,
goal, reference path, the robot's documented limits) at reset and the observation at each step.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np

from guide_env.config import EnvConfig
from guide_env.maps import OccupancyGrid


@dataclass(frozen=True, eq=False)
class ScenarioInfo:
    """What a controller is told at reset."""

    name: str
    grid: OccupancyGrid
    goal: np.ndarray
    reference_path: object  # guide_env.planning.ReferencePath
    config: EnvConfig
    dt: float


@runtime_checkable
class Controller(Protocol):
    """``reset`` once per episode, then ``act`` once per control step with the Dict observation."""

    name: str

    def reset(self, info: ScenarioInfo) -> None: ...

    def act(self, observation: dict[str, np.ndarray]) -> np.ndarray: ...


@dataclass(frozen=True)
class ActionScale:
    """Action (-1..1)^4 <-> (vx m/s, vy m/s, yaw_rate rad/s, F_cmd N); 0 means zero velocity."""

    vx_min: float
    vx_max: float
    vy_max: float
    yaw_rate_max: float
    force_max: float

    @staticmethod
    def from_config(cfg: EnvConfig) -> "ActionScale":
        r = cfg.robot
        return ActionScale(r.vx_min, r.vx_max, r.vy_max, r.yaw_rate_max, cfg.fcd.command_max)

    def to_command(self, action: np.ndarray) -> np.ndarray:
        a = np.clip(action, -1.0, 1.0)
        vx = a[0] * (self.vx_max if a[0] >= 0 else -self.vx_min)
        return np.array([vx, a[1] * self.vy_max, a[2] * self.yaw_rate_max, 0.5 * (a[3] + 1.0) * self.force_max])

    def to_action(self, command: np.ndarray) -> np.ndarray:
        vx, vy, w, f = command
        ax = vx / self.vx_max if vx >= 0 else vx / -self.vx_min
        a = np.array([ax, vy / self.vy_max, w / self.yaw_rate_max, 2.0 * f / self.force_max - 1.0])
        return np.clip(a, -1.0, 1.0).astype(np.float32)
