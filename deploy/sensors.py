"""Sensor adapter: the robot's, the FCD's and the perception's readings as guide_env measures them.

Each control tick ``SensorAdapter.read()`` gathers what ``guide_env.sensors`` gives the env
(localization pose, human range/bearing or None, load-cell force, string length, LiDAR ranges,
robot velocity) and ``observe()`` feeds them to ``guide_env.observation.ObservationBuilder``,
so the same UKF and the same controller run on the simulator and on hardware.

| measurement | ``--robot sim`` | hardware |
| --- | --- | --- |
| pose, velocity | SimRobot (env localization noise) | robot odometry, placed at the scenario's start pose |
| human range/bearing | the env's camera model | a ``Perception`` (out of scope here: provide one) |
| LiDAR ranges | the env's ray-cast LiDAR | a ``Perception`` (optional: None reads as a clear scan) |
| force, string length | FCD telemetry: load cell and reel position (or the sim's reel) | FCD telemetry |
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

from deploy.robots.base import Clock, Robot, RobotState
from guide_env.config import EnvConfig
from guide_env.geometry import wrap_float
from guide_env.observation import ObservationBuilder


@dataclass(frozen=True)
class FcdReading:
    """The FCD's latest report. ``age_s`` on the run loop's clock; state as the firmware names it."""

    force: float  # load cell, N
    string_length: float  # reel position: string paid out, m
    setpoint: float  # N
    state: str  # IDLE, ARMED, ACTIVE, FAULT
    faults: str  # "" or e.g. "WATCHDOG|OVERFORCE"
    age_s: float
    t_device_s: float


class Perception(Protocol):
    """What a real robot must add to its odometry and the FCD: camera and LiDAR.

    ``human_detection``: (range m, bearing rad) of the human in the robot body frame (x forward,
    y left) from the camera at the robot centre, or None when not seen this tick.
    ``lidar_scan``: ``sensors.lidar_beams`` ranges (m), beam i at bearing -pi + 2 pi i / beams
    (counter-clockwise, body frame), or None without a LiDAR.
    """

    def human_detection(self) -> tuple[float, float] | None: ...

    def lidar_scan(self) -> np.ndarray | None: ...


class SimPerception:
    """The simulator's camera and LiDAR, read once per tick by ``SimRobot``."""

    def __init__(self, robot: Any) -> None:
        self.robot = robot

    def human_detection(self) -> tuple[float, float] | None:
        return self.robot.detection

    def lidar_scan(self) -> np.ndarray | None:
        return self.robot.lidar


class MissingPerception:
    """Placeholder for hardware: says what must be provided, before anything moves."""

    def __init__(self, robot_name: str) -> None:
        raise NotImplementedError(
            f"--robot {robot_name} needs a human detector and (optionally) a LiDAR, which this "
            "repository does not ship: implement deploy.sensors.Perception (human_detection() -> "
            "(range m, bearing rad) in the robot body frame or None; lidar_scan() -> ranges or None) "
            "and pass it as deploy.run.run(config, perception=YourPerception(...))"
        )


@dataclass(frozen=True)
class Measurements:
    """One tick's readings. ``pose`` and ``velocity_world`` in the map frame."""

    pose: tuple[float, float, float]
    velocity_world: tuple[float, float, float]  # vx, vy (m/s, map frame), yaw_rate (rad/s)
    detection: tuple[float, float] | None
    force: float
    string_length: float
    lidar: np.ndarray
    loc_age_s: float
    fcd: FcdReading | None

    @property
    def fcd_age_s(self) -> float | None:
        return None if self.fcd is None else self.fcd.age_s

    def to_log(self) -> dict[str, Any]:
        return {
            "pose": list(self.pose), "velocity": list(self.velocity_world),
            "detection": None if self.detection is None else list(self.detection),
            "force": self.force, "string_length": self.string_length,
            "lidar_min": float(np.min(self.lidar)), "loc_age_s": self.loc_age_s, "fcd_age_s": self.fcd_age_s,
        }


class FcdSource(Protocol):
    def reading(self) -> FcdReading | None: ...


class SensorAdapter:
    """Robot odometry + FCD telemetry + perception -> ``Measurements`` -> observation.

    ``odometry_origin`` is the map-frame pose of the robot's odometry origin (its first state):
    the scenario's start pose on hardware, (0, 0, 0) for the sim.
    """

    def __init__(
        self, robot: Robot, fcd: FcdSource, perception: Perception, cfg: EnvConfig,
        odometry_origin: tuple[float, float, float], clock: Clock,
    ) -> None:
        self.robot, self.fcd, self.perception, self.cfg, self.clock = robot, fcd, perception, cfg, clock
        self.origin = odometry_origin
        self._clear_scan = np.full(cfg.sensors.lidar_beams, cfg.sensors.lidar_range)

    def read(self) -> Measurements:
        state = self.robot.read_state()
        pose = self._to_map(state)
        c, s = math.cos(pose[2]), math.sin(pose[2])
        velocity = (c * state.vx - s * state.vy, s * state.vx + c * state.vy, state.yaw_rate)
        fcd = self.fcd.reading()
        scan = self.perception.lidar_scan()
        if scan is not None and len(scan) != self.cfg.sensors.lidar_beams:
            raise ValueError(f"lidar_scan() gave {len(scan)} ranges; sensors.lidar_beams is {self.cfg.sensors.lidar_beams}")
        return Measurements(
            pose=pose, velocity_world=velocity, detection=self.perception.human_detection(),
            # Without telemetry the supervisor stops the robot; 0 N keeps the UKF finite meanwhile.
            force=0.0 if fcd is None else fcd.force,
            string_length=self.cfg.rope.string_length if fcd is None else fcd.string_length,
            lidar=self._clear_scan if scan is None else np.asarray(scan, dtype=float),
            loc_age_s=self.clock() - state.stamp, fcd=fcd,
        )

    def observe(self, builder: ObservationBuilder, m: Measurements, command: np.ndarray) -> dict[str, np.ndarray]:
        """The Dict observation; ``command`` is the physical command applied last tick."""
        return builder.update(
            pose_measured=m.pose, velocity_world=m.velocity_world, detection=m.detection,
            force_measured=m.force, string_length=m.string_length, lidar=m.lidar, command=command,
        )

    def _to_map(self, state: RobotState) -> tuple[float, float, float]:
        x0, y0, yaw0 = self.origin
        c, s = math.cos(yaw0), math.sin(yaw0)
        yaw = wrap_float(yaw0 + state.yaw)
        return x0 + c * state.x - s * state.y, y0 + s * state.x + c * state.y, yaw
