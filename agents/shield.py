"""A braking shield for learned controllers: never command a motion the robot cannot stop from.

The MPC keeps the robot off walls with obstacle constraints; a policy has only what it learned.
Each step the shield takes the policy's velocity command and checks, on the map with the
robot's localization, the trajectory "this command for one control step, then braking at the
env's rate limits to a stop". If the robot's two body circles keep ``margin`` from every wall
along it, the command passes unchanged; otherwise the largest safe fraction of it is sent
(a fraction of 0 is a stop; with none safe, the one keeping most clearance). The rope can
still drag a stopped robot closer, so once a circle is inside the margin the shield escapes:
it drops the part of the command towards the nearest wall point and any yaw rate swinging
that circle towards it, and pushes (and turns) away in proportion to the intrusion. The
force command is never changed: easing the pull is the policy's call.
"""

from __future__ import annotations

import numpy as np

from guide_env.controller import ActionScale, ScenarioInfo
from guide_env.geometry import body_circles, body_circles_batch
from mpc_baseline.params import default_mpc_config

FRACTIONS = np.array([1.0, 0.75, 0.5, 0.25, 0.0])


class BrakingShield:
    """Scales (vx, vy, yaw_rate) commands down until a braking stop stays ``margin`` off walls.

    ``radius`` defaults to the MPC's robot circle on this robot (``RobotGeometry.for_robot``),
    which covers the chassis corners.
    """

    def __init__(self, info: ScenarioInfo, radius: float | None = None, margin: float = 0.05,
                 escape_gain: float = 2.0) -> None:
        r = info.config.robot
        radius = default_mpc_config().geometry.for_robot(r).r_d if radius is None else radius
        self.grid, self.dt, self.offset = info.grid, info.dt, r.body_circle_offset
        self.scale = ActionScale.from_config(info.config)
        self.needed, self.escape_gain = radius + margin, escape_gain
        self.step_change = np.asarray(r.accel_max, dtype=float) * info.dt
        # steps to brake from the fastest command on the slowest axis, plus the commanded step
        speeds = np.array([max(r.vx_max, -r.vx_min), r.vy_max, r.yaw_rate_max])
        steps = 1 + int(np.ceil((speeds / self.step_change).max()))
        self.braked = np.arange(steps)[None, :, None] * self.step_change  # step 0 runs at v1, then braking
        self.interventions = 0

    def __call__(self, action: np.ndarray, observation: dict[str, np.ndarray]) -> np.ndarray:
        """The shielded env action (-1..1)^4 of ``action``, from the observation's pose and command state."""
        command = self.scale.to_command(np.asarray(action, dtype=float))
        # the env rate-limits its command state (the last entry of the history), not the velocity
        command[:3] = self.filter(observation["robot_pose"], observation["action_history"][-1], command)
        return self.scale.to_action(command)

    def filter(self, pose: np.ndarray, current: np.ndarray, command: np.ndarray) -> np.ndarray:
        """The safe (vx, vy, yaw_rate) nearest ``command``, from ``pose`` (x, y, yaw) and the env's
        current (rate-limited) command ``current``."""
        pose, command = np.asarray(pose, float), np.asarray(command, float)[:3]
        circles = self.grid.clearance(body_circles(pose[0], pose[1], pose[2], self.offset))
        if circles.min() < self.needed:
            self.interventions += 1
            return self._escape(pose, command, int(np.argmin(circles)), float(circles.min()))
        clearance = self._clearances(pose, np.asarray(current, float)[:3], FRACTIONS[:, None] * command)
        safe = clearance >= self.needed
        best = int(np.argmax(safe)) if safe.any() else int(np.argmax(clearance))  # else: the least bad
        self.interventions += int(best > 0)
        return FRACTIONS[best] * command

    def _escape(self, pose: np.ndarray, command: np.ndarray, circle: int, clearance: float) -> np.ndarray:
        """``command`` without its approach to the wall nearest ``circle``, plus a push away from it."""
        c, s = np.cos(pose[2]), np.sin(pose[2])
        centre = body_circles(pose[0], pose[1], pose[2], self.offset)[circle]
        away = centre - self.grid.nearest_obstacles(centre, 1)[0]
        norm = float(np.linalg.norm(away))
        if norm < 1e-9:
            return np.zeros(3)
        n = np.array([c * away[0] + s * away[1], -s * away[0] + c * away[1]]) / norm  # robot frame
        intrusion = max(self.needed - clearance, 0.0)
        v = command[:2] - min(0.0, float(n @ command[:2])) * n + self.escape_gain * intrusion * n
        # a yaw rate w moves the circle by (0, k w offset) in the robot frame: keep it only turning away
        k = 1.0 if circle == 0 else -1.0
        w = command[2] if k * command[2] * n[1] > 0.0 else 0.0
        w += k * np.sign(n[1]) * self.escape_gain * intrusion / self.offset
        return np.array([v[0], v[1], w])

    def _clearances(self, pose: np.ndarray, v0: np.ndarray, targets: np.ndarray) -> np.ndarray:
        """Least body-circle clearance along each target's command-then-brake trajectory."""
        v1 = v0 + np.clip(targets - v0, -self.step_change, self.step_change)  # (C, 3)
        v = np.sign(v1)[:, None, :] * np.maximum(np.abs(v1)[:, None, :] - self.braked, 0.0)  # (C, K, 3)
        yaw = pose[2] + np.cumsum(v[..., 2], axis=1) * self.dt
        heading = np.exp(1j * yaw)  # positions and headings as complex numbers: fewer array operations
        z = complex(pose[0], pose[1]) + np.cumsum(heading * (v[..., 0] + 1j * v[..., 1]), axis=1) * self.dt
        return self.grid.clearance(body_circles_batch(np.stack([z.real, z.imag], axis=-1), yaw, self.offset)).min(axis=(1, 2))
