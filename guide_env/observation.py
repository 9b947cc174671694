"""From measurements to the observation: the UKF runs here, so the sim and the robot share it.

``ObservationBuilder.update`` takes what the robot measured this control step and returns the
documented Dict observation (robot body frame unless the key says otherwise):

| key | shape | meaning |
| --- | --- | --- |
| human_position | 2 | estimated human position relative to the robot (m) |
| human_velocity | 2 | estimated human velocity (m/s) |
| human_walking | 1 | estimated standing (0) / walking (1) |
| human_detected | 1 | 1 if the camera saw the human this step |
| force | 1 | load-cell force (N) |
| string_length | 1 | FCD reel length s (m) |
| robot_velocity | 3 | measured body velocity (vx, vy, yaw_rate) |
| lidar | lidar_bins | nearest range per sector (m), sectors from -pi, counter-clockwise |
| waypoints | (waypoints, 2) | next points of the reference path ahead of the human |
| goal | 2 | the human's goal |
| action_history | (history, 4) | last commands (vx, vy, yaw_rate, F_cmd), physical units |
| force_history | history | last load-cell forces (N) |
| robot_pose | 3 | localization (x, y, yaw), world frame |
| human_world | 2 | estimated human position, world frame |

The flat variant (``obs_mode="flat"``) concatenates ``FLAT_KEYS``: everything but the two
world-frame keys, so an MLP policy does not learn map coordinates.
"""

from __future__ import annotations

import math
from collections import deque

import numpy as np
from gymnasium import spaces

from guide_env.config import EnvConfig
from guide_env.controller import ScenarioInfo
from guide_env.estimation import EstimatorParams, HumanRobotUKF
from guide_env.sensors import downsample_scan

FLAT_KEYS = (
    "human_position", "human_velocity", "human_walking", "human_detected", "force", "string_length",
    "robot_velocity", "lidar", "waypoints", "goal", "action_history", "force_history",
)


def observation_space(cfg: EnvConfig) -> spaces.Dict:
    e, big = cfg.episode, 1e3
    box = lambda *shape, lo=-big, hi=big: spaces.Box(lo, hi, shape, dtype=np.float32)  # noqa: E731
    return spaces.Dict({
        "human_position": box(2),
        "human_velocity": box(2),
        "human_walking": box(1, lo=0.0, hi=1.0),
        "human_detected": box(1, lo=0.0, hi=1.0),
        "force": box(1),
        "string_length": box(1, lo=0.0, hi=10.0),
        "robot_velocity": box(3),
        "lidar": box(cfg.sensors.lidar_bins, lo=0.0, hi=cfg.sensors.lidar_range),
        "waypoints": box(e.waypoints, 2),
        "goal": box(2),
        "action_history": box(e.history, 4),
        "force_history": box(e.history),
        "robot_pose": box(3),
        "human_world": box(2),
    })


def to_body(vec_world: np.ndarray, yaw: float) -> np.ndarray:
    """World-frame vectors (..., 2) in the robot frame of heading ``yaw``."""
    c, s = math.cos(yaw), math.sin(yaw)
    return np.asarray(vec_world, dtype=float) @ np.array([[c, -s], [s, c]])


class ObservationBuilder:
    """Runs the UKF on each step's measurements and assembles the observation."""

    def __init__(self, cfg: EnvConfig, info: ScenarioInfo, privileged: bool = False) -> None:
        self.cfg, self.info, self.privileged = cfg, info, privileged
        h = cfg.human
        self.est_params = EstimatorParams(
            dt=info.dt, d_cf=cfg.robot.d_cf, sigma_l=cfg.sensors.detect_sigma_range,
            sigma_phi=cfg.sensors.detect_sigma_bearing, sigma_pos=cfg.sensors.loc_sigma_pos,
            sigma_yaw=cfg.sensors.loc_sigma_yaw, F_th=h.F_th, delta_F=h.delta_F, step_T=h.step_T,
            # u is measured odometry, which already includes the slowdown D would model.
            discount_walking=(1.0, 1.0, 1.0),
        )
        self.ukf: HumanRobotUKF | None = None
        n = cfg.episode.history
        self.actions: deque[np.ndarray] = deque([np.zeros(4)] * n, maxlen=n)
        self.forces: deque[float] = deque([0.0] * n, maxlen=n)
        self.path_s = 0.0

    def set_human_params(self, alpha: float, beta: float) -> None:
        """Use identified alpha, beta in the UKF's walking model."""
        self.est_params = EstimatorParams(**{**self.est_params.__dict__, "alpha": alpha, "beta": beta})
        if self.ukf is not None:
            self.ukf.set_human_params(alpha, beta)

    def update(
        self,
        pose_measured: tuple[float, float, float],
        velocity_world: tuple[float, float, float],
        detection: tuple[float, float] | None,
        force_measured: float,
        string_length: float,
        lidar: np.ndarray,
        command: np.ndarray,
        truth: dict | None = None,
    ) -> dict[str, np.ndarray]:
        x, y, yaw = pose_measured
        v_body = np.array([*to_body(np.array(velocity_world[:2]), yaw), velocity_world[2]])
        if self.ukf is None:
            human0 = self._first_human_guess(pose_measured, detection)
            self.ukf = HumanRobotUKF(self.est_params, np.array([*human0, x, y, yaw]))
        else:
            self.ukf.predict(v_body, force_measured)
            self.ukf.update(detection, pose_measured)
        if self.privileged and truth is not None:
            human, human_vel, walking = truth["human"], truth["human_velocity"], float(truth["walking"])
        else:
            human, human_vel, walking = self.ukf.human_position, self.ukf.human_velocity, float(self.ukf.walking)
        self.actions.append(np.asarray(command, dtype=float).copy())
        self.forces.append(float(force_measured))
        path = self.info.reference_path
        self.path_s = path.project(human, hint_s=self.path_s)
        e = self.cfg.episode
        ahead = path.waypoints_ahead(self.path_s + e.waypoint_spacing, e.waypoints, e.waypoint_spacing)
        origin = np.array([x, y])
        obs = {
            "human_position": to_body(human - origin, yaw),
            "human_velocity": to_body(human_vel, yaw),
            "human_walking": [walking],
            "human_detected": [float(detection is not None)],
            "force": [force_measured],
            "string_length": [string_length],
            "robot_velocity": v_body,
            "lidar": downsample_scan(np.asarray(lidar), self.cfg.sensors.lidar_bins),
            "waypoints": to_body(ahead - origin, yaw),
            "goal": to_body(np.asarray(self.info.goal) - origin, yaw),
            "action_history": np.array(self.actions),
            "force_history": np.array(self.forces),
            "robot_pose": [x, y, yaw],
            "human_world": human,
        }
        return {k: np.asarray(v, dtype=np.float32) for k, v in obs.items()}

    def _first_human_guess(self, pose: tuple[float, float, float], detection: tuple[float, float] | None) -> np.ndarray:
        """Where the human is at start: seen by the camera, else behind the robot on the rope."""
        x, y, yaw = pose
        if detection is not None:
            r, b = detection
            return np.array([x + r * math.cos(yaw + b), y + r * math.sin(yaw + b)])
        back = self.cfg.robot.d_cf + self.cfg.episode.initial_rope_length
        return np.array([x - back * math.cos(yaw), y - back * math.sin(yaw)])

    def estimate(self) -> tuple[np.ndarray, np.ndarray]:
        """(human position (2,), its 2x2 covariance) for plots of the UKF's 95% ellipses."""
        if self.ukf is None:
            return np.full(2, np.nan), np.full((2, 2), np.nan)
        return self.ukf.human_position, self.ukf.position_cov_human
