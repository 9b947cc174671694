"""The world's dynamics over a batch of N envs, in NumPy with a leading env axis.

One physics substep (``rates.physics_hz``) of every env at once:

    fixed point -> hand distance -> rope tension (string + elastic rope, slack pulls nothing)
    -> reel force loop at ``fcd.loop_hz`` on the load cell -> drive + rope force and torque
    -> semi-implicit Euler of the base's planar state -> the person's body moves at its velocity

The base is a planar rigid body (``robot.mass``, ``robot.yaw_inertia``) driven by the
velocity-tracking drive of :mod:`guide_env.robot`. Contacts and rays are not here: the grid
backend takes them from the map's distance field (:mod:`guide_env.grid_sensing`).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numba import njit

from guide_env.config import EnvConfig


@dataclass
class WorldState:
    """Every env's physical state; each field has the env axis first."""

    base: np.ndarray  # (N, 6) x, y, yaw, vx, vy, yaw_rate (world frame)
    human: np.ndarray  # (N, 2) body position
    human_velocity: np.ndarray  # (N, 2)
    string_length: np.ndarray  # (N,) reel length s
    reel_speed: np.ndarray  # (N,) ds/dt
    integral: np.ndarray  # (N,) the force loop's integral of the error (N s)
    tension: np.ndarray  # (N,) true tension after the last substep
    measured: np.ndarray  # (N,) the load cell's last reading
    distance: np.ndarray  # (N,) fixed point -> hand, after the last substep
    tick: np.ndarray  # (N,) physics substeps since reset, the reel loop's phase

    @staticmethod
    def zeros(n: int) -> WorldState:
        z = lambda *shape: np.zeros((n, *shape))  # noqa: E731
        return WorldState(z(6), z(2), z(2), z(), z(), z(), z(), z(), z(), np.zeros(n, dtype=np.int64))


def fixed_points(base: np.ndarray, d_cf: float) -> np.ndarray:
    """The rope's anchor, ``d_cf`` behind each base centre, (N, 2)."""
    return base[:, :2] - d_cf * np.stack([np.cos(base[:, 2]), np.sin(base[:, 2])], axis=1)


@njit(cache=True)
def rope_tension(distance: float, rate: float, string_length: float, K: float, L0: float, damping: float) -> float:
    """Tension (N, >= 0) of the string + rope chain; a slack rope pulls with zero force."""
    stretch = distance - string_length - L0
    return max(0.0, K * stretch + damping * rate) if stretch > 0.0 else 0.0


class World:
    """Advances N envs' robot bases, ropes, reels and people by one control step.

    ``mode`` is the traction: ``fcd`` (the reel's force loop; ``hold`` locks it), ``elastic``
    or ``inelastic`` (a fixed string). The load cell's noise comes in per step from the caller,
    one standard normal per reel-loop tick, so that each env keeps its own random stream.
    """

    def __init__(self, cfg: EnvConfig, n: int) -> None:
        self.cfg, self.n = cfg, n
        self.physics_dt = 1.0 / cfg.rates.physics_hz
        self.substeps = cfg.substeps
        self.loop_every = max(1, round(1.0 / (cfg.fcd.loop_hz * self.physics_dt)))
        inelastic = cfg.traction == "inelastic"
        self.K = cfg.rope.inelastic_K if inelastic else cfg.rope.K
        self.damping = cfg.rope.inelastic_damping if inelastic else cfg.rope.damping
        self.reel_active = cfg.traction == "fcd" and not cfg.fcd.hold
        self.state = WorldState.zeros(n)
        self.command = np.zeros((n, 4))  # vx, vy, yaw_rate (body frame), F_cmd
        # An external FCD that owns the reel (deploy's hardware-in-the-loop, a batch of one):
        # called at each reel-loop tick with (true tension N, loop period s), returns the
        # string length; it replaces the PI loop.
        self.external: Callable[[float, float], float] | None = None

    @property
    def loop_reads_per_step(self) -> int:
        """Reel-loop ticks in one control step at most: the load-cell normals a step takes."""
        return -(-self.substeps // self.loop_every)

    def reset(self, idx: np.ndarray, base_pose: np.ndarray, human: np.ndarray) -> None:
        """Put envs ``idx`` at rest: bases at (x, y, yaw) (k, 3), people at (k, 2)."""
        st, k = self.state, len(idx)
        st.base[idx] = np.concatenate([base_pose, np.zeros((k, 3))], axis=1)
        st.human[idx] = human
        st.human_velocity[idx] = 0.0
        s = self.cfg.rope.string_length
        if self.cfg.traction == "fcd":
            s = min(max(s, self.cfg.fcd.s_min), self.cfg.fcd.s_max)
        st.string_length[idx] = s
        for a in (st.reel_speed, st.integral, st.tension, st.measured, st.tick):
            a[idx] = 0
        st.distance[idx] = np.linalg.norm(human - fixed_points(st.base[idx], self.cfg.robot.d_cf), axis=1)
        self.command[idx] = 0.0

    def apply_command(self, target: np.ndarray, dt: float) -> None:
        """Move each env's command toward ``target`` (N, 4) within the rate limits: the same
        limits for every controller, as the robot and the reel cannot jump."""
        limits = np.array([*self.cfg.robot.accel_max, self.cfg.fcd.command_rate_max]) * dt
        self.command = self.command + np.clip(target - self.command, -limits, limits)

    def _arrays(self) -> tuple[np.ndarray, ...]:
        st = self.state
        return (st.base, st.human, st.human_velocity, st.string_length, st.reel_speed, st.integral, st.tension,
                st.measured, st.distance, st.tick, self.command)

    def step(self, load_cell_noise: np.ndarray) -> np.ndarray:
        """One control step of physics substeps; returns the tension after the last (N,).

        ``load_cell_noise`` (N, loop_reads_per_step): standard normals, consumed in order.
        """
        st, r, f, rope = self.state, self.cfg.robot, self.cfg.fcd, self.cfg.rope
        drive = np.array([r.drive_gain, r.drive_force_max, r.yaw_gain, r.yaw_torque_max, r.mass, r.yaw_inertia, r.d_cf])
        chain = np.array([self.K, rope.L0, self.damping, self.cfg.sensors.load_cell_sigma])
        reel = np.array([f.kp, f.ki, f.reel_speed_max, f.s_min, f.s_max, float(self.reel_active)])
        args = (drive, chain, reel, self.physics_dt)
        noise = np.ascontiguousarray(load_cell_noise, dtype=float)
        if self.external is None:
            _substeps(*self._arrays(), noise, *args, self.substeps, self.loop_every)
            return st.tension
        reel[5] = 0.0
        read = 0
        for _ in range(self.substeps):
            tick = int(st.tick[0])
            _substeps(*self._arrays(), noise[:, read:read + 1], *args, 1, self.loop_every)
            if tick % self.loop_every == 0:
                st.string_length[0] = self.external(float(st.tension[0]), self.loop_every * self.physics_dt)
                read += 1
        return st.tension


@njit(cache=True)
def _substeps(base, human, human_velocity, string_length, reel_speed, integral, tension, measured, distance, tick,
              command, load_cell_noise, drive, chain, reel, dt, substeps, loop_every):  # pragma: no cover - compiled
    """The substep loop of every env, fused: the order of operations is the module docstring's."""
    gain, force_max, yaw_gain, torque_max, mass, inertia, d_cf = drive
    K, L0, damping, sigma = chain
    kp, ki, speed_max, s_min, s_max, reel_active = reel
    loop_dt = loop_every * dt
    for i in range(base.shape[0]):
        read = 0
        vx_cmd, vy_cmd, w_cmd, f_cmd = command[i, 0], command[i, 1], command[i, 2], command[i, 3]
        for _ in range(substeps):
            x, y, yaw = base[i, 0], base[i, 1], base[i, 2]
            c, s = math.cos(yaw), math.sin(yaw)
            ax, ay = x - d_cf * c, y - d_cf * s
            rx, ry = human[i, 0] - ax, human[i, 1] - ay
            dist = math.sqrt(rx * rx + ry * ry)
            t = rope_tension(dist, (dist - distance[i]) / dt, string_length[i], K, L0, damping)
            tension[i] = t
            distance[i] = dist
            if tick[i] % loop_every == 0:
                measured[i] = t + sigma * load_cell_noise[i, min(read, load_cell_noise.shape[1] - 1)]
                read += 1
                if reel_active:
                    # the reel's PI force loop: reeling in (s decreasing) raises the force
                    error = f_cmd - measured[i]
                    speed = -(kp * error + ki * (integral[i] + error * loop_dt))
                    at_limit = (speed < 0 and string_length[i] <= s_min) or (speed > 0 and string_length[i] >= s_max)
                    if abs(speed) <= speed_max and not at_limit:
                        integral[i] += error * loop_dt  # anti-windup: integrate only while unsaturated
                    reel_speed[i] = min(max(speed, -speed_max), speed_max)
            tick[i] += 1
            if reel_active:
                string_length[i] = min(max(string_length[i] + reel_speed[i] * dt, s_min), s_max)
            px, py = (t * rx / dist, t * ry / dist) if dist > 1e-9 else (0.0, 0.0)
            torque = (ax - x) * py - (ay - y) * px
            # the velocity-tracking drive (guide_env/robot.py), capped in force and torque
            fx = gain * (c * vx_cmd - s * vy_cmd - base[i, 3])
            fy = gain * (s * vx_cmd + c * vy_cmd - base[i, 4])
            norm = math.sqrt(fx * fx + fy * fy)
            if norm > force_max:
                fx, fy = fx * force_max / norm, fy * force_max / norm
            tau = min(max(yaw_gain * (w_cmd - base[i, 5]), -torque_max), torque_max)
            base[i, 3] += dt * (fx + px) / mass
            base[i, 4] += dt * (fy + py) / mass
            base[i, 5] += dt * (tau + torque) / inertia
            base[i, 0] += dt * base[i, 3]
            base[i, 1] += dt * base[i, 4]
            base[i, 2] += dt * base[i, 5]
            human[i, 0] += dt * human_velocity[i, 0]
            human[i, 1] += dt * human_velocity[i, 1]


class TractionView:
    """The rope and reel of env 0 of a World, as a single env's users read them (N = 1)."""

    def __init__(self, world: World) -> None:
        self.world = world
        self.mode, self.K, self.damping = world.cfg.traction, world.K, world.damping

    @property
    def tension(self) -> float:
        return float(self.world.state.tension[0])

    @property
    def measured(self) -> float:
        """The load cell's last reading (N)."""
        return float(self.world.state.measured[0])

    @property
    def string_length(self) -> float:
        return float(self.world.state.string_length[0])

    @string_length.setter
    def string_length(self, value: float) -> None:
        self.world.state.string_length[0] = value

    @property
    def external(self) -> Callable[[float, float], float] | None:
        return self.world.external

    @external.setter
    def external(self, fcd: Callable[[float, float], float] | None) -> None:
        self.world.external = fcd
