"""Simple non-learned controllers: follow the reference path ahead of the human at a constant force."""

from __future__ import annotations

import math

import numpy as np

from guide_env.controller import ActionScale, ScenarioInfo
from guide_env.geometry import base_from_fixed_point, body_circles, wrap_trig


class PathFollower:
    """Keep the robot's fixed point on the reference path, a rope length ahead of the human.

    With the FCD on, the reel holds ``force`` N; with a fixed string the rope length that gives
    ``force`` at the rope's stiffness sets the lead distance instead.
    """

    name = "baseline"

    def __init__(self, force: float = 18.0, gain: float = 1.5, yaw_gain: float = 2.0, lookahead: float = 0.6) -> None:
        self.force, self.gain, self.yaw_gain, self.lookahead = force, gain, yaw_gain, lookahead

    def reset(self, info: ScenarioInfo) -> None:
        cfg = info.config
        self.path, self.d_cf = info.reference_path, cfg.robot.d_cf
        self.scale = ActionScale.from_config(cfg)
        K = cfg.rope.inelastic_K if cfg.traction == "inelastic" else cfg.rope.K
        fixed_length = cfg.rope.string_length + cfg.rope.L0
        # In fcd mode the reel takes up the slack, so aim the rope for a comfortable mid length.
        self.lead = 1.3 if cfg.traction == "fcd" else fixed_length + self.force / K
        self.s_human = 0.0
        self.grid, self.robot_cfg = info.grid, cfg.robot
        self.clearance = cfg.robot.body_circle_radius + 0.3

    def _target(self, human: np.ndarray) -> tuple[np.ndarray, float]:
        """Robot centre and yaw: pull the human toward a point just ahead on the path, from a rope
        length away, where the robot's body fits; else stand on the path a rope length ahead."""
        aim = self.path.point_beyond(self.s_human + self.lookahead) - human
        if np.linalg.norm(aim) > 1e-3:
            heading = math.atan2(aim[1], aim[0])
            e = np.array([math.cos(heading), math.sin(heading)])
            target = human + (self.lead + self.d_cf) * e
            if (self.grid.clearance(body_circles(*target, heading, self.robot_cfg.body_circle_offset)) >= self.clearance).all():
                return target, heading
        s_anchor = self.s_human + self.lead
        anchor = self.path.point_beyond(s_anchor)
        tangent = self.path.point_beyond(s_anchor + 0.3) - anchor
        heading = math.atan2(tangent[1], tangent[0])
        return np.array(base_from_fixed_point(*anchor, heading, self.d_cf)), heading

    def act(self, observation: dict[str, np.ndarray]) -> np.ndarray:
        x, y, yaw = (float(v) for v in observation["robot_pose"])
        human = observation["human_world"].astype(float)
        self.s_human = self.path.project(human, hint_s=self.s_human)
        target, heading = self._target(human)
        err = target - np.array([x, y])
        c, s = math.cos(yaw), math.sin(yaw)
        ex, ey = c * err[0] + s * err[1], -s * err[0] + c * err[1]
        yaw_err = wrap_trig(heading - yaw)
        # Feed forward the human's velocity so the lead does not shrink while the person walks.
        ff = observation["human_velocity"].astype(float)
        command = np.array([ff[0] + self.gain * ex, ff[1] + self.gain * ey, self.yaw_gain * yaw_err, self.force])
        r = self.scale
        command[:3] = np.clip(command[:3], [r.vx_min, -r.vy_max, -r.yaw_rate_max], [r.vx_max, r.vy_max, r.yaw_rate_max])
        return self.scale.to_action(command)



class StandStill:
    """The zero command: the robot stands and the reel never pulls. It guides no one, so it
    must come out "not comparable", never the most comfortable."""

    name = "stand"

    def reset(self, info: ScenarioInfo) -> None:
        self.action = ActionScale.from_config(info.config).to_action(np.zeros(4))

    def act(self, observation: dict[str, np.ndarray]) -> np.ndarray:
        return self.action.copy()
