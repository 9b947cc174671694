"""The Laikago in PyBullet: what the single env shows, and where its contacts and rays are.

The base's planar dynamics under drive and rope are guide_env/world.py's, shared with the
batched env: it tracks the commanded body velocity through a force-limited drive, so the rope
can slow it (a 50 N pull at 0.5 m/s costs about 10% of the speed) or, beyond the drive limit,
drag it. The legs trot as animation only: the gait is not simulated.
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
    """The Laikago in PyBullet, posed each control step where the batched world's base is
    (guide_env/world.py integrates it). Its mesh only shows: what touches walls and casts
    rays is ``footprint``, the two body circles of guide_env/geometry.py as cylinders, the
    one chassis footprint that the grid backend's contacts use too."""

    def __init__(self, client: int, cfg: RobotConfig) -> None:
        self.c, self.cfg = client, cfg
        pb.setAdditionalSearchPath(pybullet_data.getDataPath(), physicsClientId=client)
        self.body = pb.loadURDF(URDF, [0, 0, cfg.base_height], flags=pb.URDF_USE_INERTIA_FROM_FILE, physicsClientId=client)
        for j in range(-1, pb.getNumJoints(self.body, physicsClientId=client)):
            pb.setCollisionFilterGroupMask(self.body, j, 0, 0, physicsClientId=client)
        r, h = cfg.body_circle_radius, 0.2
        shapes = [pb.GEOM_CYLINDER] * 2
        # mass > 0: PyBullet finds no contacts between two static bodies, and walls are static
        collision = pb.createCollisionShapeArray(
            shapes, radii=[r, r], lengths=[h, h],
            collisionFramePositions=[[cfg.body_circle_offset, 0, 0], [-cfg.body_circle_offset, 0, 0]],
            physicsClientId=client)
        # a body without a visual shape is drawn as its collision shapes: a speck inside the chassis instead
        speck = pb.createVisualShape(pb.GEOM_SPHERE, radius=1e-3, rgbaColor=[0, 0, 0, 0], physicsClientId=client)
        self.footprint = pb.createMultiBody(1.0, collision, speck, [0, 0, cfg.base_height], physicsClientId=client)
        self.command = np.zeros(3)
        self.gait_phase = 0.0
        self._pose = (0.0, 0.0, 0.0)
        self._velocity = (0.0, 0.0, 0.0)

    def reset(self, x: float, y: float, yaw: float) -> None:
        self.command = np.zeros(3)
        self.gait_phase = 0.0
        self.place(x, y, yaw, (0.0, 0.0, 0.0))
        self.animate(0.0)

    def place(self, x: float, y: float, yaw: float, velocity: tuple[float, float, float]) -> None:
        """Pose the body and its footprint at the world's base (x, y, yaw), moving at
        ``velocity`` (world-frame vx, vy, yaw_rate)."""
        self._pose, self._velocity = (x, y, yaw), tuple(velocity)
        orn = pb.getQuaternionFromEuler([0, 0, yaw])
        for body in (self.body, self.footprint):
            pb.resetBasePositionAndOrientation(body, [x, y, self.cfg.base_height], orn, physicsClientId=self.c)

    def pose(self) -> tuple[float, float, float]:
        return self._pose

    def velocity(self) -> tuple[float, float, float]:
        """World-frame (vx, vy, yaw_rate)."""
        return self._velocity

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
