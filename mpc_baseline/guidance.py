"""Guidance: stage 1 every plan_every control steps, stage 2 tracking its plan in between.

A plan is taken when it keeps clear of the whole map for min_valid_plan (stage 1 sees only a
few points near its guess); it is time-indexed, so a failed plan keeps the previous one, which
shifts by itself. Cold starts begin from a guess: the person pulled towards the path ahead
(`sight_guess`), or, once, a plan the map check rejected (`shifted_guess`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from guide_env.geometry import fixed_point, wrap_angle
from guide_env.maps import OccupancyGrid
from guide_env.reference_path import ReferencePath

from .human_planner import HumanMotionPlanner, HumanPlan, next_state
from .loop_params import GuidanceParams, RouteParams
from .params import RobotGeometry
from .robot_mpc import body_circles
from .route import MapPoints, Route, on_route
from .sight import SightPose
from .solver import PlanFailed, require
from .stages import RobotStage


@dataclass(frozen=True)
class Candidate:
    """A stage-1 plan that passed the map check, made at time ``t``; its first ``valid_s``
    seconds keep clear of the whole map."""

    plan: HumanPlan
    t: float
    valid_s: float


class Guidance:
    """The current plan and what follows it: replanning, the plan check, stage-2 tracking."""

    def __init__(self, planner: HumanMotionPlanner, stage2: RobotStage, params: GuidanceParams, grid: OccupancyGrid,
                 geometry: RobotGeometry, route: Route, points: MapPoints, sight: SightPose, fcd: bool,
                 stats: dict, timing: list[float]) -> None:
        self.planner, self.stage2, self.params, self.grid, self.geometry = planner, stage2, params, grid, geometry
        self.route, self.points, self.sight, self.fcd = route, points, sight, fcd
        self.stats, self.timing = stats, timing
        self.hp, self.rp = planner.params, stage2.params
        self.check = PlanCheck(grid, geometry, route.params, self.hp.T)
        self.plan: HumanPlan | None = None
        self.t_plan = 0.0
        self.valid_s = 0.0  # s of the plan that keeps clear of the whole map
        self.fail_run = 0  # failed plans in a row
        self.rejected: HumanPlan | None = None  # the last plan if the map check rejected it
        self.robot_fail_run = 0
        self.robot_u: np.ndarray | None = None  # last successful stage-2 inputs (M, 3)
        self.robot_u_age = 0

    # ------------------------------------------------------------------ stage 1
    @property
    def failed_out(self) -> bool:
        """max_planner_failures plans in a row have failed."""
        return self.fail_run >= self.params.max_planner_failures

    def replan(self, t: float, pose: np.ndarray, human: np.ndarray, force: float, q: int, F_cmd: float,
               alpha: float, beta: float) -> Candidate | None:
        """Stage 1 from the state now; None if it fails (after max_planner_failures in a row the
        planner forgets its warm start too)."""
        try:
            plan, valid_s = self._solve(pose, human, force, q, F_cmd, alpha, beta)
        except PlanFailed:
            self.stats["planner_failures"] += 1
            self.stats["solver_failures"] += 1
            self.fail_run += 1
            if self.failed_out:
                self.planner.reset()
            return None
        self.stats["plans"] += 1
        if np.any(plan.q[1:] == 0) and np.any(plan.q[1:] == 1) and plan.q[1:].argmin() < plan.q[1:].argmax():
            self.stats["planned_restarts"] += 1  # stands, then walks on within the horizon
        self.fail_run = 0
        return Candidate(plan, t, valid_s)

    def adopt(self, candidate: Candidate) -> None:
        """Follow ``candidate`` from now on."""
        self.plan, self.t_plan, self.valid_s = candidate.plan, candidate.t, candidate.valid_s

    def _solve(self, pose: np.ndarray, human: np.ndarray, force: float, q: int, F_cmd: float,
               alpha: float, beta: float) -> tuple[HumanPlan, float]:
        """A plan that passes the map check, and its clear seconds; PlanFailed otherwise."""
        ref = self.reference(self.route.s_h, alpha, beta)
        # F_0: the force commanded now, not the load cell's, where the FCD delivers it: the
        # plans then continue one another (restarting from the noisy, lagging measurement
        # makes the planned force swing replan to replan)
        F0 = F_cmd if self.fcd and abs(F_cmd - force) < self.params.force_continuity else force
        F0 = max(F0, 0.0)
        seed, self.rejected = self.rejected, None
        if self.planner.warm:
            initial = None
        elif seed is None:
            initial = self.sight_guess(human, pose, F0, q, alpha, beta)
        else:
            initial = shifted_guess(seed)
        plan = self.planner.plan(human, pose[:2], pose[2], F0, q, ref, self.points.for_planner(human, pose),
                                 alpha, beta, target=ref[-1], initial=initial)
        self.timing.append(plan.solve_time_s)
        require(plan)
        valid_s = self.check.clear_seconds(plan, self.route.path, self.route.s_h)
        if valid_s < self.params.min_valid_plan:
            self.stats["plans_rejected"] += 1
            self.planner.reset()  # do not warm-start the next plan from this one ...
            # ... but start it there, cold (its points then include the walls it came near);
            # once: a seeded plan rejected again goes back to the sight guess (so no reject
            # feeds on itself)
            self.rejected = plan if seed is None else None
            raise PlanFailed("rejected by the map check", plan.solve_time_s)
        return plan, valid_s

    @property
    def ref_force(self) -> float:
        """N: the pull the reference speed and the guess assume; on a gentle route one the
        robot may give across the rope (midway between F_th and F_th + gentle_force)."""
        if self.route.path.gentle:
            return self.hp.F_th + 0.5 * self.hp.gentle_force
        return self.params.ref_force

    def reference(self, s_h: float, alpha: float, beta: float) -> np.ndarray:
        """x^h*_k, k = 0..N: the path ahead of the person at arc s_h, at the reference speed."""
        p, hp, path = self.params, self.hp, self.route.path
        speed = float(np.clip(alpha * self.ref_force + beta, *p.ref_speed))
        s = np.minimum(s_h + speed * hp.T * np.arange(hp.N + 1), path.length + p.goal_extension)
        return np.array([path.point_beyond(v) for v in s])

    def sight_guess(self, human: np.ndarray, pose: np.ndarray, F0: float, q0: int, alpha: float,
                    beta: float) -> np.ndarray:
        """Stage 1's initial guess (N, 4: F, phi, l, theta for k = 1..N) when there is no previous
        plan to shift (near a bend, holding the current state starts IPOPT in the wall): the
        person pulled step by step towards `SightPose.aim`'s point (the direction turning at most
        phi_F per step, and no faster than the robot can carry the rope's end round), the force
        ramping from F0 to ref_force below the jerk limit, the rope easing to its middle length,
        the robot leaning towards the path."""
        hp, rp = self.hp, self.rp
        N, T, g = hp.N, hp.T, hp.geometry
        need = g.r_h + 0.5 * g.d_s
        fx, fy = fixed_point(pose[0], pose[1], pose[2], self.geometry.d_cf)
        phi, l = math.atan2(fy - human[1], fx - human[0]), math.hypot(fx - human[0], fy - human[1])
        th = phi + float(wrap_angle(pose[2] - phi))
        ref_force = self.ref_force
        phi_theta = hp.yaw_bound(self.route.path.gentle)
        F = np.empty(N + 1)
        out = np.empty((N + 1, 3))  # phi, l, theta
        xh = np.empty((N + 1, 2))
        q = np.empty(N + 1, dtype=int)
        F[0], out[0], xh[0], q[0] = F0, (phi, l, th), human, q0
        s_h, l_mid = self.route.s_h, 0.5 * (hp.l_min + hp.l_max)
        for k in range(N):
            xh[k + 1] = xh[k] + q[k] * max(0.0, alpha * F[k] + beta) * T * np.array([math.cos(phi), math.sin(phi)])
            s_h = self.route.path.project(xh[k + 1], hint_s=s_h)
            found = self.sight.aim(xh[k + 1], s_h, need)
            if found is not None:
                aim = math.atan2(found[0][1] - xh[k + 1][1], found[0][0] - xh[k + 1][0])
                # the fixed point swings round the person no faster than the robot walks
                turn = min(0.9 * hp.phi_F, 0.8 * rp.vx_max * T / l)
                phi += float(np.clip(wrap_angle(aim - phi), -turn, turn))
            l += float(np.clip(l_mid - l, -0.05, 0.05))
            lean = phi + self.sight.lean(phi, s_h + l)
            th += float(np.clip(wrap_angle(lean - th), -rp.omega_max * T, rp.omega_max * T))
            th = phi + float(np.clip(th - phi, -0.95 * phi_theta, 0.95 * phi_theta))
            F[k + 1] = min(ref_force, F[k] + 0.8 * hp.delta_F * T) if F[k] < ref_force else max(ref_force, F[k] - 0.8 * hp.delta_F * T)
            F[k + 1] = float(np.clip(F[k + 1], hp.F_min, hp.F_max))
            q[k + 1] = next_state(int(q[k]), F[k + 1], F[k], hp.F_th, hp.delta_F * T)
            out[k + 1] = (phi, l, th)
        return np.column_stack([F, out])[1:]

    # ------------------------------------------------------------------ stage 2
    def ran_out(self, t: float) -> bool:
        """The kept plan's clear part ends within stage 2's horizon."""
        return t - self.t_plan > self.valid_s - self.rp.M * self.rp.T

    def track(self, t: float, pose: np.ndarray, human: np.ndarray, q: int, u_prev: np.ndarray) -> np.ndarray | None:
        """Stage 2's body velocity (3,) along the plan; after a failed solve the previous
        solution's next input; None when they run out or fail too often (the caller stops)."""
        t0 = t - self.t_plan
        ref = self.plan.robot_reference(t0, self.rp.M, self.rp.T)
        walking = bool(self.plan.q[min(int(t0 / self.hp.T), self.hp.N)]) or bool(q)
        try:
            u = self.stage2.inputs(pose, ref, human, walking, u_prev)
        except PlanFailed:
            pass
        else:
            self.robot_fail_run = 0
            self.robot_u, self.robot_u_age = u, 0
            return u[0]
        self.stats["robot_failures"] += 1
        self.stats["solver_failures"] += 1
        self.robot_fail_run += 1
        self.robot_u_age += 1
        if self.robot_u is None or self.robot_fail_run >= self.params.max_robot_failures or self.robot_u_age >= len(self.robot_u):
            self.robot_fail_run = 0
            self.stage2.reset()
            return None
        return self.robot_u[self.robot_u_age]

    def drop_tracking(self) -> None:
        """A safe stop began: the stage-2 solution is no fallback any more."""
        self.robot_u = None

    def planned_force(self, t: float) -> float:
        """The plan's force magnitude at time t (s after it was made), interpolated."""
        t_plan = np.arange(len(self.plan.F)) * self.hp.T
        return float(np.interp(t, t_plan, np.linalg.norm(self.plan.F, axis=1)))

    def direction(self, t: float, dt: float) -> np.ndarray:
        """The rope direction (2,) the plan pulls in at the next control step after time t."""
        k = min(int(round((t - self.t_plan + dt) / self.hp.T)), len(self.plan.e_F) - 1)
        return self.plan.e_F[k]


def shifted_guess(plan: HumanPlan) -> np.ndarray:
    """Stage 1's guess (N, 4: F, phi, l, theta for k = 1..N) one planner step after ``plan``:
    a plan the map check rejected starts the next cold solve: stage 1 sees only the points
    near its own guess, so a plan that came near other walls would be rejected call after
    call from the same sight guess."""
    w = np.column_stack([np.linalg.norm(plan.F, axis=1), np.arctan2(plan.e_F[:, 1], plan.e_F[:, 0]), plan.l, plan.theta])
    return np.vstack([w[2:], w[-1:]])


class PlanCheck:
    """Stage 1's plans checked on the whole map (``grid``), for a robot of ``geometry`` (its
    d_cf the robot's own), the route of ``route``; ``T`` stage 1's step."""

    def __init__(self, grid: OccupancyGrid, geometry: RobotGeometry, route: RouteParams, T: float) -> None:
        self.grid, self.geometry, self.route, self.T = grid, geometry, route, T

    def clear_seconds(self, plan: HumanPlan, path: ReferencePath, s_h: float) -> float:
        """Seconds of the plan, from its start, that keep the human, the robot's circles and the
        rope clear of the whole map, and the robot on the route along ``path`` of a person
        at arc s_h.

        Stage 1 sees only n_obstacles points near its warm start; at a bend a plan can swing
        the robot through a wall it did not see, mostly late in the horizon, or into a room
        beside a corridor, the rope across the wall between. Checked on the map's clearance
        field, with half the safety margin as tolerance (the NLP keeps the full one from the
        points it saw), the rope with half its clearance; the robot with half its own margin on
        a gentle route (d_s_gentle).
        """
        g = self.geometry
        d_s_robot = g.robot_margin(path.gentle)
        need_h, need_d = g.r_h + g.d_s - 0.5 * g.d_s, g.r_d + d_s_robot - 0.5 * d_s_robot
        if plan.q[0] == 0:
            # a person standing inside the margin (the safe stop ends where it can): as the NLP
            # does, no closer than now; else every plan is rejected and they stand for good
            need_h = min(need_h, float(self.grid.clearance(plan.xh[:1])[0]) - 0.01)
            need_d = min(need_d, float(self.grid.clearance(body_circles(plan.xd[0], plan.theta[0], g)).min()) - 0.01)
        ok_h = self.grid.clearance(plan.xh[1:]) >= need_h
        ok_d = self.grid.clearance(body_circles(plan.xd[1:], plan.theta[1:], g)).min(axis=1) >= need_d
        xf = plan.xd[1:] - g.d_cf * np.column_stack([np.cos(plan.theta[1:]), np.sin(plan.theta[1:])])
        frac = np.linspace(0.0, 1.0, 12)[None, :, None]
        rope = plan.xh[1:, None, :] + frac * (xf - plan.xh[1:])[:, None, :]
        ok_r = self.grid.clearance(rope.reshape(-1, 2)).reshape(len(xf), -1).min(axis=1) >= 0.5 * g.rope_clearance
        bad = np.flatnonzero(~(ok_h & ok_d & ok_r & on_route(path, plan.xd[1:], s_h, self.route)))
        return plan.horizon_s if len(bad) == 0 else float(bad[0]) * self.T
