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

The check and the rollouts run in one compiled kernel, and ``ActionScale``'s action <-> command
conversions in two more: a step's budget is a tenth of a millisecond. The kernels repeat the
arithmetic of the NumPy implementation they replace (tests/agents/test_shield.py keeps it as
their reference and checks that they decide as it does).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from guide_env.controller import ActionScale, ScenarioInfo
from guide_env.geometry import body_circles
from mpc_baseline.params import default_mpc_config

FRACTIONS = np.array([1.0, 0.75, 0.5, 0.25, 0.0])


@njit(cache=True)
def _to_command(action: np.ndarray, scale: np.ndarray) -> np.ndarray:
    """``ActionScale.to_command`` of one action; ``scale`` = (vx_min, vx_max, vy_max, yaw_rate_max, force_max)."""
    a = np.empty(4)
    for j in range(4):
        a[j] = min(max(action[j], -1.0), 1.0)
    return np.array([a[0] * (scale[1] if a[0] >= 0.0 else -scale[0]), a[1] * scale[2], a[2] * scale[3],
                     0.5 * (a[3] + 1.0) * scale[4]])


@njit(cache=True)
def _to_action(command: np.ndarray, scale: np.ndarray) -> np.ndarray:
    """``ActionScale.to_action`` of one command (float32)."""
    vx, vy, w, f = command[0], command[1], command[2], command[3]
    a = np.array([vx / scale[1] if vx >= 0.0 else vx / -scale[0], vy / scale[2], w / scale[3], 2.0 * f / scale[4] - 1.0])
    out = np.empty(4, np.float32)
    for j in range(4):
        out[j] = min(max(a[j], -1.0), 1.0)
    return out


@njit(cache=True)
def _clearance(field: np.ndarray, x0: float, y0: float, res: float, x: float, y: float) -> float:
    """``OccupancyGrid.clearance`` of one point: its cell's value, 0 outside the map."""
    gx, gy = (x - x0) / res, (y - y0) / res
    if 0.0 <= gx < field.shape[1] and 0.0 <= gy < field.shape[0]:
        return field[int(gy), int(gx)]
    return 0.0


@njit(cache=True)
def _decide(pose: np.ndarray, v0: np.ndarray, command: np.ndarray, fractions: np.ndarray, step_change: np.ndarray,
            steps: int, dt: float, offset: float, needed: float, field: np.ndarray, x0: float, y0: float,
            res: float) -> tuple[int, int, float]:
    """(fraction index, -1, 0) of the command to send; (-1, circle, its clearance) when a body
    circle is already inside ``needed`` (the escape's inputs: the nearer circle, front on a tie)."""
    c, s = math.cos(pose[2]), math.sin(pose[2])
    front = _clearance(field, x0, y0, res, pose[0] + offset * c, pose[1] + offset * s)
    rear = _clearance(field, x0, y0, res, pose[0] - offset * c, pose[1] - offset * s)
    if min(front, rear) < needed:
        return (-1, 0, front) if front <= rear else (-1, 1, rear)
    best, best_least = 0, -math.inf
    v1, v = np.empty(3), np.empty(3)
    for i in range(len(fractions)):
        for j in range(3):
            v1[j] = v0[j] + min(max(fractions[i] * command[j] - v0[j], -step_change[j]), step_change[j])
        least, turned, zx, zy = math.inf, 0.0, 0.0, 0.0
        for k in range(steps):  # step 0 runs at v1, then braking by step_change a step
            for j in range(3):
                m = max(abs(v1[j]) - k * step_change[j], 0.0)
                v[j] = m if v1[j] > 0.0 else (-m if v1[j] < 0.0 else 0.0)
            turned += v[2]
            yaw = pose[2] + turned * dt
            c, s = math.cos(yaw), math.sin(yaw)
            zx += c * v[0] - s * v[1]  # the heading times (vx + i vy)
            zy += c * v[1] + s * v[0]
            x, y = pose[0] + zx * dt, pose[1] + zy * dt
            least = min(least, _clearance(field, x0, y0, res, x + offset * c, y + offset * s),
                        _clearance(field, x0, y0, res, x - offset * c, y - offset * s))
        if least >= needed:
            return i, -1, 0.0
        if least > best_least:  # with none safe, the first of the clearest
            best, best_least = i, least
    return best, -1, 0.0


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
        sc = self.scale
        self._scale = np.array([sc.vx_min, sc.vx_max, sc.vy_max, sc.yaw_rate_max, sc.force_max], dtype=float)
        self.needed, self.escape_gain = radius + margin, escape_gain
        self.step_change = np.asarray(r.accel_max, dtype=float) * info.dt
        # steps to brake from the fastest command on the slowest axis, plus the commanded step
        speeds = np.array([max(r.vx_max, -r.vx_min), r.vy_max, r.yaw_rate_max])
        self.steps = 1 + int(np.ceil((speeds / self.step_change).max()))
        self._map = (np.ascontiguousarray(self.grid.clearance_field, dtype=float), *map(float, self.grid.origin),
                     float(self.grid.resolution))
        self.interventions = 0

    def __call__(self, action: np.ndarray, observation: dict[str, np.ndarray]) -> np.ndarray:
        """The shielded env action (-1..1)^4 of ``action``, from the observation's pose and command state."""
        command = _to_command(np.asarray(action, dtype=float), self._scale)
        # the env rate-limits its command state (the last entry of the history), not the velocity
        command[:3] = self.filter(observation["robot_pose"], observation["action_history"][-1], command)
        return _to_action(command, self._scale)

    def filter(self, pose: np.ndarray, current: np.ndarray, command: np.ndarray) -> np.ndarray:
        """The safe (vx, vy, yaw_rate) nearest ``command``, from ``pose`` (x, y, yaw) and the env's
        current (rate-limited) command ``current``."""
        pose, command = np.asarray(pose, float), np.asarray(command, float)[:3]
        best, circle, clearance = _decide(pose, np.asarray(current, float)[:3], command, FRACTIONS, self.step_change,
                                          self.steps, self.dt, self.offset, self.needed, *self._map)
        if best < 0:
            self.interventions += 1
            return self._escape(pose, command, circle, clearance)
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
