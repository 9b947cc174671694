"""The paper's two-stage MPC behind the guide_env controller protocol.

Per episode: an optional identification manoeuvre (the FCD ramps the tension slowly while the
robot follows the reference path at the prior's speed; alpha and beta fitted from walked
distance against force impulse), then guidance: stage 1
(HumanMotionPlanner) at 5 Hz, warm-started, planning forces and robot poses along the
reference path; stage 2 (RobotMPC) at every control step (20 Hz) tracking the plan's robot
poses. The FCD is commanded the planned force magnitude of the next control step.

Uses only what a real robot has: the map and reference path from ScenarioInfo, the robot's
documented configuration (rope, reel, limits), and the observation (localization, UKF human
estimate, load cell). With a fixed string (``elastic``, ``inelastic``) the same planning runs
with the rope's length tied to the force (F = K (l - s - L0): l bounded to
[s + L0 + F_min/K, s + L0 + F_max/K] and a large w_l makes K dl = dF); F_cmd is still sent
and the env ignores it.

Failures never raise: a failed plan keeps the previous one (it is time-indexed, so it shifts
by itself); after ``max_planner_failures`` in a row, or when the kept plan runs out, the robot
stops, the commanded force eases down below F_th (the person stands) and the robot moves,
obstacle-aware, to a straight-pull pose (else the path a rope length ahead of the person) until
a plan succeeds again. A failed robot MPC solve reuses the previous solution's next input, then
starts the safe stop.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from scipy.spatial import cKDTree

from guide_env.controller import ActionScale, ScenarioInfo
from guide_env.estimation import wrap_angle
from guide_env.planning import PlannerParams, PlanningError, plan_reference_path

from .human_planner import HumanMotionPlanner, HumanPlan, next_state
from .identification import fit_displacement, force_reference
from .params import HumanPlannerParams, MPCConfig, load_mpc_config
from .reposition import robot_route
from .robot_mpc import RobotMPC, body_circles, point_segment_distance

DEFAULT_CONFIG = Path(__file__).resolve().parents[1] / "configs" / "mpc.yaml"


@dataclass(frozen=True)
class ControllerParams:
    """Closed-loop settings of the MPC controller (SI units)."""

    plan_every: int = 4  # control steps per stage-1 plan (20 Hz / 4 = 5 Hz)
    ref_force: float = 22.0  # N: the reference path's speed is alpha*ref_force + beta ...
    ref_speed: tuple[float, float] = (0.25, 0.7)  # ... clipped to this range (m/s)
    goal_extension: float = 0.3  # reference continued past the path's end (m), straight
    replan_deviation: float = 0.5  # human this far from the path: replan it (m)
    replan_interval: float = 2.0  # at most one replan per this many seconds
    max_planner_failures: int = 3  # failed plans in a row before the safe stop
    max_robot_failures: int = 3  # failed robot solves in a row before the safe stop
    # N/s the force drops at in the safe stop (over delta_F = 15 N/s: a walking person stops at
    # once by the jerk rule; slower, they walk on until F < F_th, into the obstacle ahead) ...
    stop_force_rate: float = 30.0
    stop_force: float = 4.0  # N ... to this, below F_th: the person stands, the rope stays taut
    reposition_speed: float = 0.3  # m/s and rad/s of the safe stop's repositioning
    reposition_yaw_rate: float = 0.6
    plan_obstacle_radius: float = 5.0  # map points within this of the human or robot go to stage 1
    robot_obstacle_radius: float = 1.5  # ... of the robot go to stage 2
    force_continuity: float = 3.0  # N: plans start from the commanded force while the load cell is this close
    human_clearance: float = 0.05  # m beyond r_h + r_d kept between the robot and the estimated human
    reel_margin: float = 0.03  # m kept from the reel's travel limits by the planned rope lengths
    fixed_rope_w_l: float = 1.0  # 1/N^2: w_l with a fixed string, ties K dl to dF
    # safe stop: the robot repositions for a straight pull towards the farthest path point the
    # person can walk to in a line (their disk clear by r_h + half d_s), at most this far ahead
    sight_lead: float = 2.0
    sight_room: float = 0.1  # m of clearance beyond r_d + d_s that takes the first pose in preference order
    reposition_tolerance: float = 0.12  # m (and rad / 2) from that pose before plans resume ...
    reposition_timeout: float = 4.0  # s ... or after this long repositioning (plus a route's time)
    # m the person may move (their stop takes a reaction time and a step) before that pose is
    # chosen anew: one chosen while they still walk can lean the robot against the way on
    retarget_distance: float = 0.2
    # shield: a walking person whose estimated track over this horizon (reaction delay plus the
    # 0.2 s decision step) comes within shield_margin of a wall is stopped at once by a force
    # drop (the transition rule's jerk); then the safe stop repositions
    shield_horizon: float = 0.5
    shield_margin: float = 0.03
    # s of a plan that must keep clear of the whole map for it to be taken; its tail beyond the
    # first unclear step is cut off (replanning at 5 Hz rarely reaches it)
    min_valid_plan: float = 1.2
    # arrival: a standing person this near the goal, with plans failing (the chain has no room
    # beyond a goal by a wall), is pulled at arrival_force straight along the rope while
    # walking that line reaches the goal before the rope is shorter than arrival_rope
    arrival_radius: float = 1.0
    arrival_force: float = 10.0  # N, over F_th: they walk at alpha F + beta
    arrival_rope: float = 0.8  # m from the person to the fixed point (robot contact at ~0.67 m)
    # plans and reposition poses keep the robot's centre this near the reference path while
    # more than route_free_near_goal of it is left: else the door across a corridor lures the
    # robot in (free space a rope length from a person leaving a room) and the person then
    # stands in the corridor between it and the way on
    route_width: float = 1.0
    route_free_near_goal: float = 3.0
    def __post_init__(self) -> None:
        for name in ("plan_every", "max_planner_failures", "max_robot_failures"):
            if getattr(self, name) < 1:
                raise ValueError(f"ControllerParams.{name} must be >= 1, got {getattr(self, name)}")
        for name in ("ref_force", "replan_deviation", "stop_force_rate", "reposition_speed", "reposition_yaw_rate",
                     "plan_obstacle_radius", "robot_obstacle_radius"):
            if not getattr(self, name) > 0:
                raise ValueError(f"ControllerParams.{name} must be > 0, got {getattr(self, name)}")


_SOLVERS: dict[tuple[type, object], Any] = {}


def _solver(cls: type, params: object) -> Any:
    """One solver per class, parameter set and process (building an NLP costs ~1 s; episodes reuse it)."""
    key = (cls, params)
    if key not in _SOLVERS:
        _SOLVERS[key] = cls(params)
    solver = _SOLVERS[key]
    solver.reset()
    return solver


class MPCController:
    """Two-stage MPC guide controller. The run loops read ``human_params`` ((alpha, beta) once
    identified, for the UKF's walking model; None before) and ``stats``."""

    name = "mpc"

    def __init__(self, config: MPCConfig | str | Path | None = None, params: ControllerParams | None = None) -> None:
        if config is None or isinstance(config, (str, Path)):
            config = load_mpc_config(config or DEFAULT_CONFIG)
        self.config = config
        self.params = params or ControllerParams()
        self.human_params: tuple[float, float] | None = None
        self.stats: dict[str, Any] = {}

    # ------------------------------------------------------------------ reset
    def reset(self, info: ScenarioInfo) -> None:
        cfg = info.config
        self.info, self.dt = info, float(info.dt)
        self.scale = ActionScale.from_config(cfg)
        self.d_cf = cfg.robot.d_cf
        self.planner = _solver(HumanMotionPlanner, self._planner_params(cfg))
        self.robot = _solver(RobotMPC, dataclasses.replace(self.config.robot, accel_max=tuple(cfg.robot.accel_max)))
        self.v_cmd = np.zeros(3)  # body velocity command after the robot's rate limits
        self.hp, self.rp = self.planner.params, self.robot.params
        self.grid, self.goal = info.grid, np.asarray(info.goal, dtype=float)
        self.goal_tolerance = cfg.episode.goal_tolerance
        self.points = info.grid.boundary_points
        self.tree = cKDTree(self.points) if len(self.points) else None
        self.path = info.reference_path
        self.s_h = 0.0
        ip = self.config.identification
        self.alpha, self.beta = ip.alpha, ip.beta
        self.human_params = None
        self.step = 0
        self.plan: HumanPlan | None = None
        self.plan_valid_s = 0.0  # s of the plan that keeps clear of the whole map
        self.t_plan = 0.0
        self.planner_fail_run = 0
        self.rejected: HumanPlan | None = None  # the last plan if the map check rejected it
        self.robot_fail_run = 0
        self.robot_u: np.ndarray | None = None  # last successful stage-2 inputs (M, 3)
        self.robot_u_age = 0
        self.stopping = False
        self.stop_t = 0.0  # s, when the current safe stop began
        self.stop_target: np.ndarray | None = None  # its reposition pose (x, y, yaw) ...
        self.stop_route: np.ndarray | None = None  # ... and the route there round the person
        self.stop_human = np.zeros(2)  # where the person was when that pose was chosen
        self.F_cmd = 0.0
        self.last_replan_t = -np.inf
        self.planned: dict[str, list] = {k: [] for k in ("t", "force", "direction")}
        self.timing: dict[str, list[float]] = {"planner": [], "robot": []}
        self.fcd = cfg.traction == "fcd"
        # only the FCD can ramp the tension gently; by the robot's speed alone a fixed string is
        # a delayed loop of gain K alpha (it oscillates on the elastic rope and overshoots far past
        # F_max on the inelastic leash): there the prior alpha, beta are used
        self.identifying = ip.enabled and self.fcd
        self.s_mid = 0.5 * (cfg.fcd.s_min + cfg.fcd.s_max)
        self.id_log: dict[str, list] = {"t": [], "force": [], "s": []}
        self.id_vx = 0.0
        self.id_integral = 0.0  # m/s, the PI's integral term
        self.id_hold_from: float | None = None
        self.id_ramp_from: float | None = None  # s, when F_ref starts ramping
        self.id_walk_time = 0.0  # s the UKF has said walking, without a break
        self.stats = {
            "solver_failures": 0, "planner_failures": 0, "robot_failures": 0, "plans": 0,
            "plans_rejected": 0, "planned_restarts": 0, "safe_stops": 0, "safe_stop_steps": 0,
            "path_replans": 0, "path_replan_failures": 0, "shield_stops": 0, "routed_stops": 0, "arrival_steps": 0,
            "identification_end_t": 0.0, "identified_alpha": float("nan"), "identified_beta": float("nan"),
            "identification_failed": False, "identification_lag": float("nan"),
        }

    def _planner_params(self, cfg) -> HumanPlannerParams:
        hp = dataclasses.replace(self.config.human, F_max=cfg.human.F_max)  # the env's comfort limit
        if cfg.traction == "fcd":
            # l = s + L0 + F/K with the reel's travel s in [s_min, s_max] for every planned F
            # (a margin keeps the reel off its stops): the yaml's 0.9..1.6 m asks the reel for more
            m, rope, fcd = self.params.reel_margin, cfg.rope, cfg.fcd
            l_min = max(hp.l_min, fcd.s_min + m + rope.L0 + hp.F_max / rope.K)
            l_max = min(hp.l_max, fcd.s_max - m + rope.L0 + hp.F_min / rope.K)
            return dataclasses.replace(hp, K=rope.K, l_min=l_min, l_max=max(l_max, l_min + 0.05))
        K = cfg.rope.inelastic_K if cfg.traction == "inelastic" else cfg.rope.K
        L = cfg.rope.string_length + cfg.rope.L0
        return dataclasses.replace(hp, K=K, l_min=L + hp.F_min / K, l_max=L + hp.F_max / K, w_l=self.params.fixed_rope_w_l)

    # -------------------------------------------------------------------- act
    def act(self, observation: dict[str, np.ndarray]) -> np.ndarray:
        t = self.step * self.dt
        self.step += 1
        pose = np.asarray(observation["robot_pose"], dtype=float)
        human = np.asarray(observation["human_world"], dtype=float)
        force = float(observation["force"][0])
        command = self._identify_step(t, pose, human, force, observation) if self.identifying else None
        if command is None:
            command = self._guide_step(t, pose, human, force, observation)
        self._log_planned(t, pose, human, float(command[3]))
        action = self.scale.to_action(command)
        # the robot's command filter, as the env applies it: stage 2 plans on from its output
        target = self.scale.to_command(action)[:3]
        step = np.asarray(self.rp.accel_max) * self.dt
        self.v_cmd = self.v_cmd + np.clip(target - self.v_cmd, -step, step)
        return action

    # ---------------------------------------------------------- identification
    def _identify_step(self, t: float, pose: np.ndarray, human: np.ndarray, force: float,
                       obs: dict[str, np.ndarray]) -> np.ndarray | None:
        """One step of the manoeuvre; None when it has just ended (guidance takes this step)."""
        ip = self.config.identification
        c, s = math.cos(pose[2]), math.sin(pose[2])
        self.s_h = self.path.project(human, hint_s=self.s_h)
        if self.id_ramp_from is not None:  # steady walking: the samples of the fit
            for key, value in (("t", t), ("force", force), ("s", self.s_h)):
                self.id_log[key].append(value)
        s_robot = self.path.project(pose[:2], hint_s=self.s_h + 1.4)
        walking = float(obs["human_walking"][0]) >= 0.5
        self.id_walk_time = self.id_walk_time + self.dt if walking else 0.0
        if self.id_ramp_from is None and self.id_walk_time >= ip.settle_time and force_reference(t, None, ip) >= ip.F_start:
            self.id_ramp_from = t
        F_ref = float(force_reference(t, self.id_ramp_from, ip))
        if F_ref >= ip.F_end and self.id_hold_from is None:
            self.id_hold_from = t
        done = (
            t >= ip.max_time
            or (self.id_hold_from is not None and t - self.id_hold_from >= ip.hold_time)
            or self._manoeuvre_ends_ahead(s_robot, self.id_vx)
        )
        if done:
            self._finish_identification(t)
            return None
        # the FCD holds F_ref; the robot walks at the prior's speed for F_ref, corrected by a PI
        # on the reel's travel off mid-travel
        err = float(obs["string_length"][0]) - self.s_mid
        self.id_integral -= ip.reel_integral_gain * err * self.dt
        r = self.rp
        self.id_vx = float(np.clip(ip.alpha * F_ref + ip.beta - ip.reel_gain * err + self.id_integral, 0.0, r.vx_max))
        self.F_cmd = F_ref
        # follow the path: heading to a point ahead, lateral offset corrected by vy
        aim = self.path.point_beyond(s_robot + 0.6) - pose[:2]
        heading = math.atan2(aim[1], aim[0])
        near = self.path.point_beyond(s_robot) - pose[:2]
        lateral = -s * near[0] + c * near[1]
        yaw_err = float(wrap_angle(heading - pose[2]))
        vy = float(np.clip(ip.lateral_gain * lateral, -r.vy_max, r.vy_max))
        w = float(np.clip(ip.yaw_gain * yaw_err, -r.omega_max, r.omega_max))
        return np.array([self.id_vx, vy, w, self.F_cmd])

    def _manoeuvre_ends_ahead(self, s_robot: float, speed: float) -> bool:
        """The path turns within the next 2 s of travel plus a metre, or ends there, or the
        person's path up to there passes a narrow place: the manoeuvre has no shield, and a
        person walks the rope's line, not the path, which can meet a door jamb."""
        ip = self.config.identification
        ahead = 2.0 * speed + 1.0
        s = np.linspace(s_robot, s_robot + ahead, 6)
        pts = np.array([self.path.point_beyond(v) for v in s])
        d = np.diff(pts, axis=0)
        h = np.unwrap(np.arctan2(d[:, 1], d[:, 0]))
        walk = np.array([self.path.point_beyond(v) for v in np.arange(self.s_h, s_robot + ahead, 0.1)])
        narrow = len(walk) > 0 and float(self.grid.clearance(walk).min()) < ip.clearance_min
        return bool(np.ptp(h) > ip.turn_limit) or narrow or s_robot + ahead > self.path.length + 1.5

    def _finish_identification(self, t: float) -> None:
        ip = self.config.identification
        self.identifying = False
        self.stats["identification_end_t"] = t
        log = {k: np.asarray(v, dtype=float) for k, v in self.id_log.items()}
        try:
            alpha, beta, _, lag = fit_displacement(log["t"], log["force"], log["s"], ip.lags, ip)
        except ValueError:  # too short: a turn came early, or the person never walked steadily
            self.stats["identification_failed"] = True
            return
        if not (ip.alpha_range[0] <= alpha <= ip.alpha_range[1] and ip.beta_range[0] <= beta <= ip.beta_range[1]):
            self.stats["identification_failed"] = True
            return
        self.alpha, self.beta = alpha, beta
        self.human_params = (alpha, beta)
        self.stats.update(identified_alpha=alpha, identified_beta=beta, identification_lag=lag)

    # ---------------------------------------------------------------- guidance
    def _guide_step(self, t: float, pose: np.ndarray, human: np.ndarray, force: float,
                    obs: dict[str, np.ndarray]) -> np.ndarray:
        p = self.params
        q = int(round(float(obs["human_walking"][0])))
        self.s_h = self.path.project(human, hint_s=self.s_h)
        if np.linalg.norm(self.path.point_at(self.s_h) - human) > p.replan_deviation:
            self._replan_path(t, human, pose)
        if self.plan is None or (self.step - 1) % p.plan_every == 0:
            self._plan(t, pose, human, force, q)
        if q and not self.stopping and self._heading_into_wall(human, pose, obs):
            self.stats["shield_stops"] += 1
            self._enter_stop(t)
            self.F_cmd = min(self.F_cmd, p.stop_force)  # the jerk stops the person at their next step
        if self.plan is not None and not self.stopping:
            t0 = t - self.t_plan
            if t0 > self.plan_valid_s - self.rp.M * self.rp.T:  # the kept plan has run out
                self._enter_stop(t)
            else:
                u = self._track(t0, pose, human, q, t)
                if u is not None:
                    self.F_cmd = self._planned_force(t0 + self.dt)
                    return np.array([*u, self.F_cmd])
        if self.plan is None or self.stopping:
            self._enter_stop(t)
        self.stats["safe_stop_steps"] += 1
        u = self._reposition(t, pose, human)
        if self._arrival_line_clear(pose, human):
            self.stats["arrival_steps"] += 1
            self.F_cmd = p.arrival_force
        else:
            self.F_cmd = max(min(self.F_cmd, p.stop_force), self.F_cmd - p.stop_force_rate * self.dt)
        return np.array([*u, self.F_cmd])

    def _fixed_point(self, pose: np.ndarray) -> tuple[float, float]:
        """The traction device's fixed point, d_cf behind the robot centre (guide_env.robot's
        `fixed_point`, which this controller does not import: that module loads PyBullet)."""
        return pose[0] - self.d_cf * math.cos(pose[2]), pose[1] - self.d_cf * math.sin(pose[2])

    def _arrival_line_clear(self, pose: np.ndarray, human: np.ndarray) -> bool:
        """The arrival pull may go on: the person is near the goal, the robot repositioned, and
        the straight walk towards the fixed point reaches the goal, the person's disk clear of
        the map, before the rope is shorter than arrival_rope."""
        p = self.params
        if np.linalg.norm(human - self.goal) > p.arrival_radius or not self._repositioned(self.step * self.dt, pose):
            return False
        fixed = np.array(self._fixed_point(pose))
        rope = float(np.linalg.norm(fixed - human))
        if rope <= p.arrival_rope:
            return False
        walk = human + np.linspace(0.0, 1.0, 12)[:, None] * ((rope - p.arrival_rope) / rope) * (fixed - human)
        if self.grid.clearance(walk).min() < self.hp.geometry.r_h + 0.5 * self.hp.geometry.d_s:
            return False
        return bool(np.linalg.norm(walk - self.goal, axis=1).min() < 0.8 * self.goal_tolerance)

    def _arrival_pose(self, human: np.ndarray) -> np.ndarray | None:
        """Robot pose (x, y, yaw) for the arrival pull of a person within arrival_radius of the
        goal: the fixed point on their line towards the goal, arrival_rope (and 5 cm) beyond
        the point half the goal tolerance short of it, the rope clear, the robot at the yaw
        that keeps its circles clearest (sideways along the wall by a goal near one: the
        sight poses, facing along the rope, all reached into it); None if the person is
        farther or no pose keeps r_d + d_s / 2."""
        p, g = self.params, self.hp.geometry
        to_goal = self.goal - human
        dist = float(np.linalg.norm(to_goal))
        if dist > p.arrival_radius or dist < 1e-6:
            return None
        e = to_goal / dist
        rope = max(dist - 0.5 * self.goal_tolerance, 0.0) + p.arrival_rope + 0.05
        xf = human + rope * e
        if self._line_clearance(human, xf, rope) < g.rope_clearance:
            return None
        phi = math.atan2(e[1], e[0])
        best, best_clear = None, g.r_d + 0.5 * g.d_s
        for yaw in phi + np.linspace(-math.pi, math.pi, 16, endpoint=False):
            xd = xf + self.d_cf * np.array([math.cos(yaw), math.sin(yaw)])
            clear = float(self.grid.clearance(body_circles(xd, yaw, g)).min())
            if clear >= best_clear:
                best, best_clear = np.array([xd[0], xd[1], float(wrap_angle(yaw))]), clear
        return best

    def _heading_into_wall(self, human: np.ndarray, pose: np.ndarray, obs: dict[str, np.ndarray]) -> bool:
        """The shield's test: the estimated track over shield_horizon enters the margin and the
        person is getting closer to the wall."""
        c, s = math.cos(pose[2]), math.sin(pose[2])
        vb = np.asarray(obs["human_velocity"], dtype=float)
        v = np.array([c * vb[0] - s * vb[1], s * vb[0] + c * vb[1]])
        track = human + np.linspace(0.0, self.params.shield_horizon, 6)[:, None] * v
        clear = self.grid.clearance(track)
        return bool(clear.min() < self.hp.geometry.r_h + self.params.shield_margin and clear[-1] < clear[0])

    def _reposition(self, t: float, pose: np.ndarray, human: np.ndarray) -> np.ndarray:
        """Safe stop: the human is eased to standing while the robot moves, obstacle-aware (stage 2),
        to the straight-pull pose of `_sight_pose` (else to the path a rope length ahead of the
        person), from where planning can start again: at a bend, where the robot stood when the
        plans failed is often a pose no plan starts from, and a pull across a door jamb walks
        the person into it."""
        p = self.params
        if self.stop_target is not None and np.linalg.norm(human - self.stop_human) > p.retarget_distance:
            self.stop_target, self.stop_route, self.stop_t = None, None, t
        if self.stop_target is None:
            self.stop_human = human.copy()
            self.stop_target = self._arrival_pose(human)
        if self.stop_target is None:
            self.stop_target = self._sight_pose(human)
        if self.stop_target is None:
            lead = 0.5 * (self.hp.l_min + self.hp.l_max)
            anchor = self.path.point_beyond(self.s_h + lead)
            tangent = self.path.point_beyond(self.s_h + lead + 0.3) - anchor
            yaw = math.atan2(tangent[1], tangent[0])
            target = np.array([*(anchor + self.d_cf * np.array([math.cos(yaw), math.sin(yaw)])), yaw])
        else:
            target = self.stop_target
        ref = self._reposition_reference(pose, human, target)
        try:
            rp = self.robot.solve(pose, ref, self._robot_obstacles(pose, human), walking=False, u_prev=self.v_cmd)
        except (ValueError, RuntimeError):
            return np.zeros(3)
        self.timing["robot"].append(rp.solve_time_s)
        if not rp.success:
            self._count("robot_failures")
            self.robot.reset()
            return np.zeros(3)
        return rp.u[0]

    def _reposition_reference(self, pose: np.ndarray, human: np.ndarray, target: np.ndarray) -> np.ndarray:
        """Stage 2's reference (M+1, 3) towards the reposition pose at the reposition speeds: a
        straight line, or, where that line passes the person or a wall, `robot_route` (yaw
        along it, turning to the target's over its last half metre)."""
        p, g = self.params, self.rp.geometry
        k = np.arange(self.rp.M + 1) * self.rp.T
        keep = g.r_h + g.r_d + p.human_clearance
        if self.stop_route is None and not self._straight_clear(pose, human, target, keep + 0.1):
            reach = self.hp.l_max + self.d_cf - 0.05
            for rope in (g.rope_clearance, None):  # in the person's sight if it can be
                self.stop_route = robot_route(self.grid, pose[:2], target[:2], human, need=g.r_d + g.d_s,
                                              keep=keep + 0.015, reach=reach, rope_clearance=rope)
                if self.stop_route is not None:
                    break
            if self.stop_route is not None:
                self.stats["routed_stops"] += 1
        if self.stop_route is None:
            if point_segment_distance(human[None], pose[:2], target[:2])[0] < keep:
                # no way round the person: on a line through them stage 2 slides round its ring
                # towards them, its relaxed rows giving way a little each solve, until it backs
                # into them; hold until the stop times out and plans start from here
                return np.tile(pose, (self.rp.M + 1, 1))
            d = target[:2] - pose[:2]
            dyaw = float(wrap_angle(target[2] - pose[2]))
            frac = np.minimum(1.0, k * p.reposition_speed / max(float(np.linalg.norm(d)), 1e-6))
            frac_yaw = np.minimum(1.0, k * p.reposition_yaw_rate / max(abs(dyaw), 1e-6))
            return np.column_stack([pose[0] + frac * d[0], pose[1] + frac * d[1], pose[2] + frac_yaw * dyaw])
        route = self.stop_route
        arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(route, axis=0), axis=1))])
        s0 = float(arc[np.linalg.norm(route - pose[:2], axis=1).argmin()])
        s = np.minimum(s0 + k * p.reposition_speed, arc[-1])
        xy = np.column_stack([np.interp(s, arc, route[:, 0]), np.interp(s, arc, route[:, 1])])
        ahead = np.minimum(s + 0.3, arc[-1])
        dx = np.interp(ahead, arc, route[:, 0]) - np.interp(ahead - 0.3, arc, route[:, 0])
        dy = np.interp(ahead, arc, route[:, 1]) - np.interp(ahead - 0.3, arc, route[:, 1])
        along = np.arctan2(dy, dx)
        blend = np.clip((arc[-1] - s) / 0.5, 0.0, 1.0)  # 1 on the way, 0 at the target
        yaw = target[2] + blend * wrap_angle(along - target[2])
        return np.column_stack([xy, pose[2] + np.unwrap(np.concatenate([[0.0], wrap_angle(yaw - pose[2])]))[1:]])

    def _straight_clear(self, pose: np.ndarray, human: np.ndarray, target: np.ndarray, keep: float) -> bool:
        """The straight line from the robot to its reposition pose passes the person by ``keep``
        and the map by the robot's circle radius."""
        if point_segment_distance(human[None], pose[:2], target[:2])[0] < keep:
            return False
        n = int(np.linalg.norm(target[:2] - pose[:2]) / 0.05) + 2
        line = pose[:2] + np.linspace(0.0, 1.0, n)[:, None] * (target[:2] - pose[:2])
        return bool(self.grid.clearance(line).min() >= self.rp.geometry.r_d)

    def _repositioned(self, t: float, pose: np.ndarray) -> bool:
        """The safe stop may end: the robot reached its reposition pose, or gave up on it."""
        p, target = self.params, self.stop_target
        timeout = p.reposition_timeout
        if self.stop_route is not None:
            timeout += float(np.linalg.norm(np.diff(self.stop_route, axis=0), axis=1).sum()) / p.reposition_speed
        if target is None or t - self.stop_t >= timeout:
            return True
        dyaw = abs(float(wrap_angle(target[2] - pose[2])))
        return float(np.linalg.norm(target[:2] - pose[:2])) <= p.reposition_tolerance and dyaw <= 2 * p.reposition_tolerance

    def _sight_aim(self, human: np.ndarray, s_h: float, need: float) -> tuple[np.ndarray, float] | None:
        """The farthest path point within sight_lead of arc s_h that the person's disk reaches in a
        straight line, clear of the map by ``need``: (point, its arc length), None if none."""
        for s in np.arange(s_h + self.params.sight_lead, s_h + 0.2, -0.1):
            aim = self.path.point_beyond(float(s))
            dist = float(np.linalg.norm(aim - human))
            if dist < 0.2:
                continue
            if self._line_clearance(human, aim, dist) >= need:
                return aim, float(s)
        return None

    def _line_clearance(self, a: np.ndarray, b: np.ndarray, length: float) -> float:
        """Least map clearance along the segment a-b (``length`` long), sampled about every 5 cm."""
        return float(self.grid.clearance(a + np.linspace(0.0, 1.0, int(length / 0.05) + 2)[:, None] * (b - a)).min())

    def _lean(self, phi: float, s: float) -> float:
        """Robot yaw offset from the rope angle phi towards the path's heading beyond arc s."""
        a, b = self.path.point_beyond(s), self.path.point_beyond(s + 0.3)
        along = math.atan2(b[1] - a[1], b[0] - a[0])
        return float(np.clip(wrap_angle(along - phi), -self.hp.phi_theta, self.hp.phi_theta))

    def _sight_pose(self, human: np.ndarray) -> np.ndarray | None:
        """Robot pose (x, y, yaw) for a straight pull: the fixed point on the line from the person
        to `_sight_aim`'s point, at a rope length the planner allows, the robot's circles and
        the rope clear of the map; None if there is none."""
        g, hp, p = self.hp.geometry, self.hp, self.params
        need_h = min(g.r_h + 0.5 * g.d_s, float(self.grid.clearance(human)) - 0.01)
        need_d = g.r_d + 0.5 * g.d_s
        found = self._sight_aim(human, self.s_h, need_h)
        if found is None:
            return None
        aim, s = found
        e = (aim - human) / np.linalg.norm(aim - human)
        phi = math.atan2(e[1], e[0])
        lean = self._lean(phi, s)
        best, best_clear = None, need_d
        for l in (0.5 * (hp.l_min + hp.l_max), hp.l_min, hp.l_max):
            xf = human + l * e
            if self._line_clearance(human, xf, l) < g.rope_clearance:
                continue
            for turn in (lean, 0.0, 0.5 * lean, math.pi / 6, -math.pi / 6, math.pi / 3, -math.pi / 3):
                if turn * lean < 0:
                    continue  # turned from the way on: every plan from a robot facing back fails
                yaw = phi + turn
                xd = xf + self.d_cf * np.array([math.cos(yaw), math.sin(yaw)])
                if not self._on_route(xd[None])[0]:
                    continue
                clear = float(self.grid.clearance(body_circles(xd, yaw, g)).min())
                if clear >= g.r_d + g.d_s + p.sight_room:
                    return np.array([xd[0], xd[1], yaw])
                if clear >= best_clear:  # else the clearest: stage 1 cannot start the walk by a wall
                    best, best_clear = np.array([xd[0], xd[1], yaw]), clear
        return best

    @staticmethod
    def _shifted_guess(plan: HumanPlan) -> np.ndarray:
        """Stage 1's guess (N, 4: F, phi, l, theta for k = 1..N) one planner step after ``plan``:
        a plan the map check rejected starts the next cold solve: stage 1 sees only the points
        near its own guess, so a plan that came near other walls would be rejected call after
        call from the same sight guess."""
        w = np.column_stack([np.linalg.norm(plan.F, axis=1), np.arctan2(plan.e_F[:, 1], plan.e_F[:, 0]), plan.l, plan.theta])
        return np.vstack([w[2:], w[-1:]])

    def _sight_guess(self, human: np.ndarray, pose: np.ndarray, F0: float, q0: int) -> np.ndarray:
        """Stage 1's initial guess (N, 4: F, phi, l, theta for k = 1..N) when there is no previous
        plan to shift (near a bend, holding the current state starts IPOPT in the wall): the
        person pulled step by step towards `_sight_aim`'s point (the direction turning at most
        phi_F per step, and no faster than the robot can carry the rope's end round), the force
        ramping from F0 to ref_force below the jerk limit, the rope easing to its middle length,
        the robot leaning towards the path."""
        hp, p = self.hp, self.params
        N, T, g = hp.N, hp.T, hp.geometry
        need = g.r_h + 0.5 * g.d_s
        fx, fy = self._fixed_point(pose)
        phi, l = math.atan2(fy - human[1], fx - human[0]), math.hypot(fx - human[0], fy - human[1])
        th = phi + float(wrap_angle(pose[2] - phi))
        F = np.empty(N + 1)
        out = np.empty((N + 1, 3))  # phi, l, theta
        xh = np.empty((N + 1, 2))
        q = np.empty(N + 1, dtype=int)
        F[0], out[0], xh[0], q[0] = F0, (phi, l, th), human, q0
        s_h, l_mid = self.s_h, 0.5 * (hp.l_min + hp.l_max)
        for k in range(N):
            xh[k + 1] = xh[k] + q[k] * max(0.0, self.alpha * F[k] + self.beta) * T * np.array([math.cos(phi), math.sin(phi)])
            s_h = self.path.project(xh[k + 1], hint_s=s_h)
            found = self._sight_aim(xh[k + 1], s_h, need)
            if found is not None:
                aim = math.atan2(found[0][1] - xh[k + 1][1], found[0][0] - xh[k + 1][0])
                # the fixed point swings round the person no faster than the robot walks
                turn = min(0.9 * hp.phi_F, 0.8 * self.rp.vx_max * T / l)
                phi += float(np.clip(wrap_angle(aim - phi), -turn, turn))
            l += float(np.clip(l_mid - l, -0.05, 0.05))
            lean = phi + self._lean(phi, s_h + l)
            th += float(np.clip(wrap_angle(lean - th), -self.rp.omega_max * T, self.rp.omega_max * T))
            th = phi + float(np.clip(th - phi, -0.95 * hp.phi_theta, 0.95 * hp.phi_theta))
            F[k + 1] = min(p.ref_force, F[k] + 0.8 * hp.delta_F * T) if F[k] < p.ref_force else max(p.ref_force, F[k] - 0.8 * hp.delta_F * T)
            F[k + 1] = float(np.clip(F[k + 1], hp.F_min, hp.F_max))
            q[k + 1] = next_state(int(q[k]), F[k + 1], F[k], hp.F_th, hp.delta_F * T)
            out[k + 1] = (phi, l, th)
        return np.column_stack([F, out])[1:]

    def _enter_stop(self, t: float) -> None:
        if not self.stopping:
            self.stats["safe_stops"] += 1
            self.stop_t, self.stop_target, self.stop_route = t, None, None
        self.stopping = True
        self.robot_u = None

    def _plan(self, t: float, pose: np.ndarray, human: np.ndarray, force: float, q: int) -> None:
        ref = self._reference(self.s_h)
        try:
            # F_0: the force commanded now, not the load cell's, where the FCD delivers it: the
            # plans then continue one another (restarting from the noisy, lagging measurement
            # makes the planned force swing replan to replan)
            F0 = self.F_cmd if self.fcd and abs(self.F_cmd - force) < self.params.force_continuity else force
            F0 = max(F0, 0.0)
            seed, self.rejected = self.rejected, None
            if self.planner.warm:
                initial = None
            elif seed is None:
                initial = self._sight_guess(human, pose, F0, q)
            else:
                initial = self._shifted_guess(seed)
            plan = self.planner.plan(human, pose[:2], pose[2], F0, q, ref,
                                     self._points_near([human, pose[:2]], self.params.plan_obstacle_radius),
                                     self.alpha, self.beta, target=ref[-1], initial=initial)
            valid_s = self._plan_clear(plan) if plan.success else 0.0
            ok = valid_s >= self.params.min_valid_plan
            if plan.success and not ok:
                self.stats["plans_rejected"] += 1
                self.planner.reset()  # do not warm-start the next plan from this one ...
                # ... but start it there, cold (its points then include the walls it came near);
                # once: a seeded plan rejected again goes back to the sight guess (so no reject
                # feeds on itself)
                self.rejected = plan if seed is None else None
            self.timing["planner"].append(plan.solve_time_s)
        except (ValueError, RuntimeError):  # e.g. the estimate puts the human on the fixed point
            plan, ok = None, False
        if not ok:
            self._count("planner_failures")
            self.planner_fail_run += 1
            if self.planner_fail_run >= self.params.max_planner_failures:
                self._enter_stop(t)
                self.planner.reset()
            return
        self.stats["plans"] += 1
        if np.any(plan.q[1:] == 0) and np.any(plan.q[1:] == 1) and plan.q[1:].argmin() < plan.q[1:].argmax():
            self.stats["planned_restarts"] += 1  # stands, then walks on within the horizon
        self.planner_fail_run = 0
        if self.stopping and not self._repositioned(t, pose):
            return  # the plan is good, but keep repositioning: it started from the pose that failed
        self.stopping = False
        self.plan, self.t_plan, self.plan_valid_s = plan, t, valid_s

    def _plan_clear(self, plan: HumanPlan) -> float:
        """Seconds of the plan, from its start, that keep the human, the robot's circles and the
        rope clear of the whole map.

        Stage 1 sees only n_obstacles points near its warm start; at a bend a plan can swing
        the robot through a wall it did not see, mostly late in the horizon, or into a room
        beside a corridor, the rope across the wall between. Checked on the map's clearance
        field, with half the safety margin as tolerance (the NLP keeps the full one from the
        points it saw), the rope with half its clearance.
        """
        g = self.hp.geometry
        slack = 0.5 * g.d_s
        need_h, need_d = g.r_h + g.d_s - slack, g.r_d + g.d_s - slack
        if plan.q[0] == 0:
            # a person standing inside the margin (the safe stop ends where it can): as the NLP
            # does, no closer than now; else every plan is rejected and they stand for good
            need_h = min(need_h, float(self.grid.clearance(plan.xh[:1])[0]) - 0.01)
            need_d = min(need_d, float(self.grid.clearance(body_circles(plan.xd[0], plan.theta[0], g)).min()) - 0.01)
        ok_h = self.grid.clearance(plan.xh[1:]) >= need_h
        ok_d = self.grid.clearance(body_circles(plan.xd[1:], plan.theta[1:], g)).min(axis=1) >= need_d
        xf = plan.xd[1:] - self.d_cf * np.column_stack([np.cos(plan.theta[1:]), np.sin(plan.theta[1:])])
        frac = np.linspace(0.0, 1.0, 12)[None, :, None]
        rope = plan.xh[1:, None, :] + frac * (xf - plan.xh[1:])[:, None, :]
        ok_r = self.grid.clearance(rope.reshape(-1, 2)).reshape(len(xf), -1).min(axis=1) >= 0.5 * g.rope_clearance
        bad = np.flatnonzero(~(ok_h & ok_d & ok_r & self._on_route(plan.xd[1:])))
        return plan.horizon_s if len(bad) == 0 else float(bad[0]) * self.hp.T

    def _on_route(self, xd: np.ndarray) -> np.ndarray:
        """Per robot position (n, 2): within route_width of the reference path, or the goal near."""
        p = self.params
        if self.path.length - self.s_h < p.route_free_near_goal:
            return np.ones(len(xd), dtype=bool)
        return self.path.distance_to(xd) <= p.route_width

    def _robot_obstacles(self, pose: np.ndarray, human: np.ndarray) -> np.ndarray:
        """Stage 2's points: the map near the robot and a ring round the estimated human, of a
        radius that keeps the robot's circles r_h + r_d + human_clearance from the person's
        centre (stage 2 keeps d_s + r_d + r_obs from each point; 16 points: <= 1 cm sag)."""
        g = self.rp.geometry
        radius = g.r_h + self.params.human_clearance - g.d_s - g.r_obs + 0.01
        a = np.linspace(0.0, 2 * np.pi, 16, endpoint=False)
        ring = human + radius * np.column_stack([np.cos(a), np.sin(a)])
        return np.vstack([self._points_near([pose[:2]], self.params.robot_obstacle_radius), ring])

    def _track(self, t0: float, pose: np.ndarray, human: np.ndarray, q: int, t: float) -> np.ndarray | None:
        """Stage 2; None when it fails too often (the caller stops)."""
        ref = self.plan.robot_reference(t0, self.rp.M, self.rp.T)
        walking = bool(self.plan.q[min(int(t0 / self.hp.T), self.hp.N)]) or bool(q)
        try:
            rp = self.robot.solve(pose, ref, self._robot_obstacles(pose, human), walking, u_prev=self.v_cmd)
            self.timing["robot"].append(rp.solve_time_s)
            ok = rp.success
        except (ValueError, RuntimeError):
            ok = False
        if ok:
            self.robot_fail_run = 0
            self.robot_u, self.robot_u_age = rp.u, 0
            return rp.u[0]
        self._count("robot_failures")
        self.robot_fail_run += 1
        self.robot_u_age += 1
        if self.robot_u is None or self.robot_fail_run >= self.params.max_robot_failures or self.robot_u_age >= len(self.robot_u):
            self.robot_fail_run = 0
            self.robot.reset()
            self._enter_stop(t)
            return None
        return self.robot_u[self.robot_u_age]

    def _count(self, key: str) -> None:
        self.stats[key] += 1
        self.stats["solver_failures"] += 1

    def _planned_force(self, t0: float) -> float:
        plan = self.plan
        t_plan = np.arange(len(plan.F)) * self.hp.T
        return float(np.interp(t0, t_plan, np.linalg.norm(plan.F, axis=1)))

    def _reference(self, s_h: float) -> np.ndarray:
        """x^h*_k, k = 0..N: the path ahead of the human at the reference speed."""
        p, hp = self.params, self.hp
        speed = float(np.clip(self.alpha * p.ref_force + self.beta, *p.ref_speed))
        s = np.minimum(s_h + speed * hp.T * np.arange(hp.N + 1), self.path.length + p.goal_extension)
        return np.array([self.path.point_beyond(v) for v in s])

    def _points_near(self, centres: list[np.ndarray], radius: float) -> np.ndarray:
        if self.tree is None:
            return np.zeros((0, 2))
        idx = set()
        for c in centres:
            idx.update(self.tree.query_ball_point(np.asarray(c, dtype=float), radius))
        return self.points[sorted(idx)]

    def _replan_path(self, t: float, human: np.ndarray, pose: np.ndarray) -> None:
        if t - self.last_replan_t < self.params.replan_interval:
            return
        self.last_replan_t = t
        fx, fy = self._fixed_point(pose)
        heading = math.atan2(fy - human[1], fx - human[0])  # the human faces the pull
        try:
            self.path = plan_reference_path(self.grid, (human[0], human[1], heading), self.goal, self._path_params())
        except PlanningError:
            self.stats["path_replan_failures"] += 1
            return
        self.s_h = 0.0
        self.stats["path_replans"] += 1

    def _path_params(self) -> PlannerParams:
        cfg = self.info.config
        p, r = cfg.planner, cfg.robot
        return PlannerParams(
            step_length=p.step_length, heading_increment=math.radians(p.heading_increment_deg),
            max_dtheta=math.radians(p.max_dtheta_deg), human_radius=cfg.human.radius,
            safety_margin=p.safety_margin, d_cf=r.d_cf, robot_circle_radius=r.body_circle_radius,
            robot_circle_offset=r.body_circle_offset,
        )

    # ----------------------------------------------------------------- outputs
    def _log_planned(self, t: float, pose: np.ndarray, human: np.ndarray, force: float) -> None:
        """Every step's commanded force and its planned direction, identification and safe stops
        included: the `planned` row is the plan as a whole, not only its accepted stretches."""
        if self.identifying:  # the manoeuvre walks the person along the reference path
            e = self.path.point_beyond(self.s_h + 0.1) - self.path.point_beyond(self.s_h)
        elif self.plan is not None and not self.stopping:
            k = min(int(round((t - self.t_plan + self.dt) / self.hp.T)), len(self.plan.e_F) - 1)
            e = self.plan.e_F[k]
        else:  # a safe stop tracks no plan: the pull, if any, is along the rope
            fx, fy = self._fixed_point(pose)
            e = (fx - human[0], fy - human[1])
        self.planned["t"].append(t)
        self.planned["force"].append(force)
        self.planned["direction"].append(math.atan2(e[1], e[0]))

    def planned_series(self) -> dict[str, np.ndarray] | None:
        """At every control step: time (s), the commanded force magnitude (N) and the direction
        (rad, world) the plan pulls in; None before the first step."""
        if not self.planned["t"]:
            return None
        return {k: np.asarray(v, dtype=float) for k, v in self.planned.items()}

    def solve_times(self) -> dict[str, np.ndarray]:
        """Wall times (s) of every stage-1 and stage-2 solve of the episode (bench/mpc_timing.py)."""
        return {k: np.asarray(v) for k, v in self.timing.items()}

