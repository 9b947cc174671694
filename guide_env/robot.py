"""The Laikago in PyBullet and its ``kinematic`` locomotion backend.

The base tracks the commanded body velocity through a force-limited drive, so the rope can
slow it (a 50 N pull at 0.5 m/s costs about 10% of the speed) or, beyond the drive limit, drag
it. Gravity is off and the legs trot as animation only: the gait is not simulated, the planar
dynamics of the base under drive and rope forces are.
"""

from __future__ import annotations

import math

import numpy as np
import pybullet as pb
import pybullet_data

from guide_env.config import RobotConfig

URDF = "laikago/laikago_toes_zup.urdf"
# Joint indices of (hip, upper, lower) per leg in laikago_toes_zup.urdf, and a standing pose.
LEGS = ((0, 1, 2), (4, 5, 6), (8, 9, 10), (12, 13, 14))
LEG_JOINTS = [j for leg in LEGS for j in leg]
STAND = (0.0, 0.67, -1.25)
# Trot: diagonal legs (FR+RL, FL+RR) swing together.
LEG_PHASE = (0.0, math.pi, math.pi, 0.0)


class KinematicLaikago:
    """Laikago base driven by velocity-tracking forces; call ``drive`` every physics step."""

    def __init__(self, client: int, cfg: RobotConfig) -> None:
        self.c, self.cfg = client, cfg
        pb.setAdditionalSearchPath(pybullet_data.getDataPath(), physicsClientId=client)
        self.body = pb.loadURDF(URDF, [0, 0, cfg.base_height], flags=pb.URDF_USE_INERTIA_FROM_FILE, physicsClientId=client)
        n = pb.getNumJoints(self.body, physicsClientId=client)
        for j in range(-1, n):
            pb.changeDynamics(self.body, j, linearDamping=0.0, angularDamping=0.0, physicsClientId=client)
            if j >= 0:
                # Legs are animation: they never collide, so only the chassis meets walls.
                pb.setCollisionFilterGroupMask(self.body, j, 0, 0, physicsClientId=client)
        pb.setJointMotorControlArray(
            self.body, list(range(n)), pb.VELOCITY_CONTROL, forces=[0.0] * n, physicsClientId=client
        )
        self.command = np.zeros(3)
        self.gait_phase = 0.0

    def reset(self, x: float, y: float, yaw: float) -> None:
        pb.resetBasePositionAndOrientation(
            self.body, [x, y, self.cfg.base_height], pb.getQuaternionFromEuler([0, 0, yaw]), physicsClientId=self.c
        )
        pb.resetBaseVelocity(self.body, [0, 0, 0], [0, 0, 0], physicsClientId=self.c)
        self.command = np.zeros(3)
        self.gait_phase = 0.0
        self.animate(0.0)

    def pose(self) -> tuple[float, float, float]:
        pos, orn = pb.getBasePositionAndOrientation(self.body, physicsClientId=self.c)
        return pos[0], pos[1], pb.getEulerFromQuaternion(orn)[2]

    def velocity(self) -> tuple[float, float, float]:
        """World-frame (vx, vy, yaw_rate)."""
        lin, ang = pb.getBaseVelocity(self.body, physicsClientId=self.c)
        return lin[0], lin[1], ang[2]

    def drive(self, pos, orn_yaw: float, lin, ang_z: float, ext_force: tuple[float, float], ext_torque: float) -> None:
        """Apply drive + external (rope) forces for one physics step, planar and at the centre of mass."""
        cfg = self.cfg
        c, s = math.cos(orn_yaw), math.sin(orn_yaw)
        vx, vy, w = self.command
        ex = c * vx - s * vy - lin[0]
        ey = s * vx + c * vy - lin[1]
        fx, fy = cfg.drive_gain * ex, cfg.drive_gain * ey
        norm = math.hypot(fx, fy)
        if norm > cfg.drive_force_max:
            fx, fy = fx * cfg.drive_force_max / norm, fy * cfg.drive_force_max / norm
        tau = min(max(cfg.yaw_gain * (w - ang_z), -cfg.yaw_torque_max), cfg.yaw_torque_max)
        pb.applyExternalForce(
            self.body, -1, [fx + ext_force[0], fy + ext_force[1], 0.0], pos, pb.WORLD_FRAME, physicsClientId=self.c
        )
        pb.applyExternalTorque(self.body, -1, [0.0, 0.0, tau + ext_torque], pb.WORLD_FRAME, physicsClientId=self.c)

    def level(self) -> None:
        """Remove the roll, pitch and height drift that wall contacts can add (once per control step)."""
        pos, orn = pb.getBasePositionAndOrientation(self.body, physicsClientId=self.c)
        lin, ang = pb.getBaseVelocity(self.body, physicsClientId=self.c)
        yaw = pb.getEulerFromQuaternion(orn)[2]
        pb.resetBasePositionAndOrientation(
            self.body, [pos[0], pos[1], self.cfg.base_height], pb.getQuaternionFromEuler([0, 0, yaw]), physicsClientId=self.c
        )
        pb.resetBaseVelocity(self.body, [lin[0], lin[1], 0.0], [0.0, 0.0, ang[2]], physicsClientId=self.c)

    def animate(self, dt: float) -> None:
        """Trot the legs at a rate that grows with speed; standing still keeps the stance."""
        speed = math.hypot(self.command[0], self.command[1]) + 0.3 * abs(self.command[2])
        if speed > 0.02:
            self.gait_phase += 2 * math.pi * self.cfg.gait_hz * dt
        amp = min(1.0, speed / 0.5)
        angles = []
        for offset in LEG_PHASE:
            ph = self.gait_phase + offset
            angles += [[STAND[0]], [STAND[1] + 0.3 * amp * math.sin(ph)], [STAND[2] + 0.4 * amp * max(0.0, math.sin(ph))]]
        pb.resetJointStatesMultiDof(self.body, LEG_JOINTS, angles, physicsClientId=self.c)
