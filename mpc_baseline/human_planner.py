"""Stage 1: the force-based human motion planner (paper, Motion Planning 1).

Indexing: index k is time t + kT, k = 0..N, in every array. F_0, l_0, theta_0
are the current (measured) values and fixed; the decision variables are
F_k = F_k e(phi_k), l_k, theta_k for k = 1..N. The robot is where the rope
puts it, x^d_k = x^h_k + l_k e_Fk + d_cf e_theta_k, and the human walks
x^h_{k+1} = x^h_k + q_k max(0, alpha F_k + beta) e_Fk T. With N+1 values the
paper's cost sums (differences k -> k+1, k = 0..N-1) use every variable. (The
paper writes x^d_{k+1} = f_d(x^h_{k+1}, F_k, l_k, theta_k); we pair each robot
position with the rope state of the same instant, so x^d_0 is the measured one.)

Force as magnitude and angle, not a 2-D vector: the magnitude bounds become box
bounds (no non-convex |F| >= F_min, no direction singularity at F = 0), the
direction constraints become linear, |phi_{k+1} - phi_k| <= phi_F and
|phi_k - theta_k| <= phi_theta (equivalent to the paper's inner-product
constraints on a continuous angle branch), and the switching thresholds of the
standing/walking rule act on the magnitude directly.

Standing/walking state, handled exactly: each NLP is solved for a fixed mode
schedule q_1..q_N, and "guard" bounds on F_k and F_{k+1} - F_k make the paper's
transition rule reproduce that schedule (with a margin guard_margin from every
threshold), so the returned plan is consistent with the hybrid model by
construction (checked again by an exact roll-out). Where the rule offers two
ways to switch we use one: walking -> standing by F_k < F_th (a jerk
F_{k+1} - F_k < -delta_F T only for k = 0, where F_0 is fixed), standing ->
walking by F_k >= F_th (the jerk branch only for k = 0). The schedule itself is
chosen from a small family, lowest cost among the feasible:
  - the incumbent: the previous plan's schedule shifted by one step;
  - "walk as soon as possible";
  - when both are infeasible, "stop" schedules: stand from the earliest step
    the rule allows, restart after 3 or 6 steps or not within the horizon.
Stops are planned only where walking cannot be made feasible (each standing /
walking change costs comfort). While a stop is planned, "walk as soon as
possible" is re-tried every call and taken when feasible and cheaper, so the
human restarts as early as the geometry allows.
A planned stop-and-restart (human stands, robot repositions, then walks on) is
therefore one schedule of the family. At most max_schedule_tries NLPs per call (2: the
incumbent and walk-asap, or one of them and the next stop schedule in turn; this bounds the
5 Hz call's time, the previous plan is followed meanwhile).

Robot reach (beyond the paper): a planned robot step beyond stage 2's velocity limits in the
robot's frame (``robot_limits``) costs ``w_reach`` per squared excess, so the planned rope
direction is one the robot can give; a rope length outside [l_min, l_max] now is approached
at half the robot's top speed.

Obstacles: a fixed number of map points per body (parameters; padded far away; each
body's nearest to its predicted motion), kept d_s + r_h + r_obs from the human, d_s + r_d + r_obs from both robot circles
and rope_clearance + r_obs from the rope segment x^f-x^h (exact point-segment
distance). Per circle and step the clearances enter as one smooth-min
constraint over the points (see robot_mpc.softmin: conservative, 3x faster
than one row per point). A point the current configuration violates is relaxed to
its current distance (no closer, no instant recovery demanded); so is the
human's committed step to k = 1, unless it truly collides (within r_h + r_obs),
which fails the plan. The obstacle rows are soft, by at most slack_max (half the safety
margin d_s, never the body itself) at an exact L1 penalty w_slack, so a margin the horizon's
tail cannot keep does not make the whole plan infeasible (IPOPT declares such problems
locally infeasible over a few mm); the controller checks every plan on the whole map.
"""


from __future__ import annotations

import time

import numpy as np

from guide_env.geometry import nearest_branch, point_segment_distance

from .human_nlp import HUMAN, NG, NOBS, NV, PARAMETERS, ROBOT, ROPE, Row, StageOneNLP, Var, build_nlp
from .human_plan import Attempts, HumanPlan, ScheduleSolution, Start, WarmStart, shift_rows
from .params import HumanPlannerParams, default_mpc_config
from .robot_mpc import body_circles, finite_array, inflate, select_obstacles
from .schedules import ScheduleBounds, exact_states, guard_bounds, next_state, schedule, walk_asap
from .solver import PlanFailed

__all__ = ["HumanMotionPlanner", "HumanPlan", "next_state", "walking_speed"]


def walking_speed(F: np.ndarray, alpha: float, beta: float) -> np.ndarray:
    """Speed along the rope, v = max(0, alpha F + beta)."""
    return np.maximum(0.0, alpha * np.asarray(F) + beta)


class HumanMotionPlanner:
    """Build the NLP once; plan() every planner step (5 Hz)."""

    def __init__(self, params: HumanPlannerParams | None = None) -> None:
        self.params = p = params or default_mpc_config().human
        g = p.geometry
        self._r_h = inflate(g.d_s + g.r_h + g.r_obs, p.obstacle_spacing)
        self._r_d_by_route = {gentle: inflate(g.robot_margin(gentle) + g.r_d + g.r_obs, p.obstacle_spacing)
                              for gentle in (False, True)}
        self._r_rope = inflate(g.rope_clearance + g.r_obs, p.obstacle_spacing)
        self._nlps = {False: build_nlp(p)}
        self.gentle = False  # plan for a gentle route (the NLP with the wider yaw bound, built on first use)
        self._prev: WarmStart | None = None
        self._stop_next = 0  # the stop schedule the next call tries first

    @property
    def _r_d(self) -> float:
        return self._r_d_by_route[self.gentle]

    @property
    def _nlp(self) -> StageOneNLP:
        if self.gentle not in self._nlps:
            self._nlps[self.gentle] = build_nlp(self.params, gentle=self.gentle)
        return self._nlps[self.gentle]

    @property
    def warm(self) -> bool:
        """A previous plan will warm-start the next call."""
        return self._prev is not None

    def reset(self) -> None:
        """Forget the previous plan (new episode)."""
        self._prev = None
        self._stop_next = 0

    def plan(
        self,
        xh0: np.ndarray,
        xd0: np.ndarray,
        theta0: float,
        F0: float,
        q0: int,
        ref_path: np.ndarray,
        obstacles: np.ndarray,
        alpha: float,
        beta: float,
        target: np.ndarray | None = None,
        initial: np.ndarray | None = None,
    ) -> HumanPlan:
        """Plan forces and robot poses from the current state.

        xh0, xd0: human and robot centre positions (2,); theta0 robot yaw; F0 the
        measured rope tension (N, >= 0; its direction is the rope's); q0 the
        estimated state (0 standing, 1 walking); ref_path (N+1, 2) the human's
        reference x^h*_k; obstacles (n, 2) non-free map points, any n (the
        n_obstacles nearest the predicted motion are used); target (2,) the
        terminal point, ref_path[-1] by default; initial (N, 4) the guess of F, phi, l,
        theta for k = 1..N when there is no previous plan to shift. Never raises on solver failure:
        success=False, and the controller keeps its shifted previous plan. Raises PlanFailed for
        the degenerate input of a human on the robot's fixed point, ValueError for malformed ones.
        """
        t_start = time.perf_counter()
        p = self.params
        N = p.N
        ref = finite_array(ref_path, (N + 1, 2), "ref_path")
        start = self._start(xh0, xd0, theta0, F0, q0, alpha, beta)
        target = ref[-1] if target is None else finite_array(target, (2,), "target")
        xh0, F0, q0, g = start.xh0, start.F0, start.q0, p.geometry

        guess = self._guess(start, initial)
        # the step to k=1 is committed (F_0, q_0 fixed): fail only on a true collision,
        # a cut into the safety margin is relaxed like the current state's
        e_phi0 = np.array([np.cos(start.phi0), np.sin(start.phi0)])
        xh1 = xh0 + q0 * walking_speed(F0, start.alpha, start.beta) * e_phi0 * p.T
        obs, r_req, mask = self._obstacles(obstacles, start, xh1, guess, ref)
        if np.any(mask[HUMAN] & (np.linalg.norm(obs[HUMAN] - xh1, axis=1) < g.r_h + g.r_obs)):
            return self._fail(start, guess, "committed first step collides", Attempts(t_start, 0, 0))
        base = {"xh0": xh0, "s0": start.s0, "ab": np.array([start.alpha, start.beta]), "ref": ref[:N],
                "target": target, "obs": obs.reshape(-1, 2), "r_req": r_req}

        asap = walk_asap(q0, F0, p)
        tried: list[tuple[int, ...]] = []
        results: list[ScheduleSolution] = []
        iterations = 0

        def attempt(q: np.ndarray) -> None:
            nonlocal iterations
            key = tuple(int(v) for v in q)
            if key in tried or len(tried) >= p.max_schedule_tries:
                return
            tried.append(key)
            bnd = guard_bounds(q, F0, p)
            if bnd is None:
                return
            res = self._solve(bnd, base, guess, warm=self._prev if key == self._incumbent_key(q0) else None,
                              probe=len(tried) > 1)
            iterations += res.iterations
            if res.success:
                results.append(res)

        incumbent = self._incumbent(q0, F0)
        attempt(incumbent if incumbent is not None else asap)
        attempt(asap)
        if not results:  # walking (and the incumbent) infeasible: plan a stop
            # the tries left go to the stop schedules in turn, resuming where the last call
            # stopped, so that a bounded call still reaches every one within a few calls
            first = 1 if q0 == 1 else 0
            restarts = (first + 3, first + 6, N + 1)
            for i in range(len(restarts)):
                if len(tried) >= p.max_schedule_tries:
                    break
                k = (self._stop_next + i) % len(restarts)
                attempt(schedule(q0, first, min(restarts[k], N + 1), N))
                self._stop_next = (k + 1) % len(restarts)

        if not results:
            return self._fail(start, guess, "no feasible schedule", Attempts(t_start, iterations, len(tried)))
        best = min(results, key=lambda r: r.cost)
        plan = self._finish(best, start, Attempts(t_start, iterations, len(tried)))
        plan.obstacles, plan.clearance = obs, r_req
        return plan

    def _start(self, xh0, xd0, theta0, F0, q0, alpha, beta) -> Start:
        """The inputs checked, and the rope's state now from the poses."""
        xh0 = finite_array(xh0, (2,), "xh0")
        xd0 = finite_array(xd0, (2,), "xd0")
        theta0 = float(finite_array(theta0, (), "theta0"))
        F0 = float(finite_array(F0, (), "F0"))
        alpha, beta = float(finite_array(alpha, (), "alpha")), float(finite_array(beta, (), "beta"))
        if F0 < 0:
            raise ValueError(f"F0: tension must be >= 0, got {F0}")
        if q0 not in (0, 1):
            raise ValueError(f"q0: expected 0 (standing) or 1 (walking), got {q0!r}")
        if alpha <= 0:
            raise ValueError(f"alpha: must be > 0 (speed grows with force), got {alpha}")
        e_th0 = np.array([np.cos(theta0), np.sin(theta0)])
        rope0 = xd0 - self.params.geometry.d_cf * e_th0 - xh0
        l0 = float(np.hypot(*rope0))
        if l0 < 1e-3:  # an estimate on the fixed point: no rope direction to plan from
            raise PlanFailed("xh0, xd0: the human is at the robot's fixed point (rope length 0)")
        phi0 = float(np.arctan2(rope0[1], rope0[0]))
        th0 = nearest_branch(theta0, phi0)
        return Start(xh0, theta0, th0, F0, phi0, l0, q0, alpha, beta)

    def _incumbent_key(self, q0: int) -> tuple[int, ...] | None:
        if self._prev is None:
            return None
        q = np.concatenate([self._prev.q[1:], self._prev.q[-1:]])
        q[0] = q0
        return tuple(int(v) for v in q)

    def _incumbent(self, q0: int, F0: float) -> np.ndarray | None:
        key = self._incumbent_key(q0)
        if key is None or guard_bounds(np.array(key), F0, self.params) is None:
            return None
        return np.array(key)

    def _guess(self, start: Start, initial: np.ndarray | None = None) -> np.ndarray:
        """Initial primal values (N, 4; columns Var.GUESS): shifted previous plan, else
        ``initial``, else hold the current state."""
        p = self.params
        if self._prev is None and initial is None:
            F = np.clip(max(start.F0, p.F_th + 2.0), p.F_min, p.F_max)
            l = np.clip(start.l0, p.l_min, p.l_max)
            return np.tile([F, start.phi0, l, start.th0], (p.N, 1))
        if self._prev is not None:
            w = self._prev.w[:, Var.GUESS]
            w = np.vstack([w[1:], w[-1:]])
        else:
            w = finite_array(initial, (p.N, 4), "initial").copy()
            w[:, Var.F] = np.clip(w[:, Var.F], p.F_min, p.F_max)
            w[:, Var.L] = np.clip(w[:, Var.L], p.l_min, p.l_max)
        # the angles may sit on another 2*pi branch than the current rope angle
        shift = 2 * np.pi * np.round((w[0, Var.PHI] - start.phi0) / (2 * np.pi))
        w[:, Var.PHI] -= shift
        w[:, Var.THETA] -= shift
        return w

    def _rollout(self, xh0: np.ndarray, q: np.ndarray, Fm: np.ndarray, phi: np.ndarray, alpha: float, beta: float) -> np.ndarray:
        p = self.params
        xh = np.empty((p.N + 1, 2))
        xh[0] = xh0
        step = q[:-1] * walking_speed(Fm[:-1], alpha, beta) * p.T
        xh[1:] = xh0 + np.cumsum(step[:, None] * np.stack([np.cos(phi[:-1]), np.sin(phi[:-1])], 1), axis=0)
        return xh

    def _robot(self, xh: np.ndarray, phi: np.ndarray, l: np.ndarray, th: np.ndarray) -> np.ndarray:
        e = np.stack([np.cos(phi), np.sin(phi)], 1)
        return xh + l[:, None] * e + self.params.geometry.d_cf * np.stack([np.cos(th), np.sin(th)], 1)

    def _states(self, start: Start, w: np.ndarray, th0: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """phi, l, theta for k = 0..N: the start's (theta0 as ``th0``), then the columns of w."""
        return (np.concatenate([[start.phi0], w[:, Var.PHI]]), np.concatenate([[start.l0], w[:, Var.L]]),
                np.concatenate([[th0], w[:, Var.THETA]]))

    def _obstacles(self, points: np.ndarray, start: Start, xh1: np.ndarray, guess: np.ndarray, ref: np.ndarray):
        """The n_obstacles map points nearest each body's predicted motion (human, robot
        circles, rope: one set each, so that a wall by the robot does not use up the points a
        door jamb by the person needs), (3, n, 2); their relaxed clearances (3, n); real-point
        masks (3, n)."""
        p, g, xh0 = self.params, self.params.geometry, start.xh0
        phi, l, th = self._states(start, guess, start.th0)
        xh = np.vstack([xh0, ref[1:]])
        xd = self._robot(xh, phi, l, th)
        xf = xd - g.d_cf * np.stack([np.cos(th), np.sin(th)], 1)
        rope = (xh[:, None] + np.linspace(0.0, 1.0, 4)[None, :, None] * (xf - xh)[:, None]).reshape(-1, 2)
        chosen = [select_obstacles(points, anchors, p.n_obstacles, p.obstacle_spacing)
                  for anchors in (xh, body_circles(xd, th, g).reshape(-1, 2), rope)]  # HUMAN, ROBOT, ROPE
        obs = np.stack([c[0] for c in chosen])
        mask = np.stack([c[1] for c in chosen])
        circles0 = body_circles(xd[0], th[0], g)
        d_h = np.minimum(np.linalg.norm(obs[HUMAN] - xh0, axis=1), np.linalg.norm(obs[HUMAN] - xh1, axis=1))
        d_d = np.linalg.norm(obs[ROBOT][:, None, :] - circles0[None], axis=2).min(1)
        d_r = point_segment_distance(obs[ROPE], xh0, xf[0])
        req = np.stack([np.minimum(self._r_h, d_h), np.minimum(self._r_d, d_d), np.minimum(self._r_rope, d_r)])
        return obs, np.where(mask, np.maximum(req, 0.0), 0.0), mask

    def _rope_bounds(self, l0: float) -> tuple[np.ndarray, np.ndarray]:
        """Bounds on l_1..l_N: [l_min, l_max], from a rope length outside them reached at half
        the robot's top speed (the person walked on into a short rope during a stop; the
        robot cannot open it to l_min in one step)."""
        p = self.params
        reach = 0.5 * p.robot_limits[1] * p.T * np.arange(1, p.N + 1)
        return np.minimum(p.l_min, l0 + reach), np.maximum(p.l_max, l0 - reach)

    def _solve(self, bnd: ScheduleBounds, base: dict, guess: np.ndarray, warm: WarmStart | None,
               probe: bool = False) -> ScheduleSolution:
        p = self.params
        N = p.N
        values = {**base, "q": bnd.q[:N].astype(float)}
        # casadi vec() is column-major: (k, 2) arrays flatten row-wise, r_req (3, n) column-wise
        values["r_req"] = np.asarray(values["r_req"]).ravel(order="F")
        par = np.concatenate([np.ravel(np.asarray(values[name], dtype=float)) for name in PARAMETERS])
        # guess forces inside the schedule's bounds, positions from the exact roll-out
        w = guess.copy()
        w[:, Var.F] = np.clip(w[:, Var.F], bnd.lbF, bnd.ubF)
        s0 = base["s0"]
        Fm = np.concatenate([[s0[0]], w[:, Var.F]])
        phi = np.concatenate([[s0[1]], w[:, Var.PHI]])
        xh = self._rollout(base["xh0"], bnd.q, Fm, phi, *base["ab"])
        x0 = np.hstack([w, xh[1:], np.zeros((N, NOBS))])  # the columns of Var, in order
        # slacks start at the guess's violations: IPOPT starts feasible in the obstacle rows
        rows = np.asarray(self._nlp.g(x0.ravel(), par)).reshape(N, NG)[:, Row.OBSTACLES]
        x0[:, Var.SLACK] = np.clip(-rows / max(p.slack_max, 1e-9), 0.0, 1.0)
        x0 = x0.ravel()

        inf = np.inf
        l_lo, l_hi = self._rope_bounds(float(s0[2]))
        lbx = np.column_stack([bnd.lbF, np.full(N, -inf), l_lo, np.full(N, -inf), np.full((N, 2), -inf),
                               np.zeros((N, NOBS))]).ravel()
        ubx = np.column_stack([bnd.ubF, np.full(N, inf), l_hi, np.full(N, inf), np.full((N, 2), inf),
                               np.ones((N, NOBS))]).ravel()
        lbg = np.zeros((N, NG))
        ubg = np.full((N, NG), inf)
        ubg[:, Row.DYNAMICS] = 0.0
        lbg[:, Row.DF], ubg[:, Row.DF] = bnd.lbdF, bnd.ubdF
        lbg[:, Row.DPHI], ubg[:, Row.DPHI] = -p.phi_F, p.phi_F
        lbg[:, Row.PHI_THETA], ubg[:, Row.PHI_THETA] = -p.phi_theta, p.phi_theta
        args = {"x0": x0, "p": par, "lbx": lbx, "ubx": ubx, "lbg": lbg.ravel(), "ubg": ubg.ravel()}
        if warm is not None:
            args["lam_x0"] = shift_rows(warm.lam_x.reshape(N, NV))
            args["lam_g0"] = shift_rows(warm.lam_g.reshape(N, NG))
        solver = self._nlp.probe if probe else self._nlp.warm if warm is not None else self._nlp.cold
        sol = solver(**args)
        stats = solver.stats()
        wsol = np.asarray(sol["x"]).reshape(N, NV)
        Fm = np.concatenate([[s0[0]], wsol[:, Var.F]])
        q_exact = exact_states(bnd.q[0], Fm, p)
        slack = p.slack_max * wsol[:, Var.SLACK].max(axis=1)
        solved = bool(stats["success"])
        if not solved and stats["return_status"] == "Maximum_Iterations_Exceeded":
            g = np.asarray(self._nlp.g(wsol.ravel(), par)).ravel()
            off = np.concatenate([lbg.ravel() - g, g - ubg.ravel(), lbx - wsol.ravel(), wsol.ravel() - ubx])
            solved = float(off.max()) <= p.capped_feasibility_tol
        return ScheduleSolution(
            success=solved and np.array_equal(q_exact, bnd.q), status=str(stats["return_status"]),
            iterations=int(stats["iter_count"]), cost=float(sol["f"]), w=wsol, q=bnd.q, Fm=Fm,
            lam_x=np.asarray(sol["lam_x"]).ravel(), lam_g=np.asarray(sol["lam_g"]).ravel(), slack=slack)

    def _finish(self, sol: ScheduleSolution, start: Start, spent: Attempts) -> HumanPlan:
        phi, l, th = self._states(start, sol.w, start.th0)
        xh = self._rollout(start.xh0, sol.q, sol.Fm, phi, start.alpha, start.beta)
        xd = self._robot(xh, phi, l, th)
        self._prev = WarmStart(sol.w, sol.q, sol.lam_x, sol.lam_g)
        e_F = np.stack([np.cos(phi), np.sin(phi)], 1)
        return HumanPlan(
            F=sol.Fm[:, None] * e_F, e_F=e_F, l=l, theta=start.theta0 + (th - start.th0), xh=xh, xd=xd,
            q=sol.q.copy(), success=True, status=sol.status, iterations=spent.iterations,
            solve_time_s=time.perf_counter() - spent.t_start, cost=sol.cost, schedules_tried=spent.tries,
            horizon_s=self.params.N * self.params.T, slack=np.concatenate([[0.0], sol.slack]),
        )

    def _fail(self, start: Start, guess: np.ndarray, status: str, spent: Attempts) -> HumanPlan:
        """success=False with the guess as placeholder arrays; the previous plan is kept,
        shifted one step so that it stays aligned with time for the next call."""
        N = self.params.N
        if self._prev is not None:
            self._prev = self._prev.shifted()
        phi, l, th = self._states(start, guess, start.th0)
        Fm = np.concatenate([[start.F0], guess[:, Var.F]])
        xh = np.tile(start.xh0, (N + 1, 1))
        e_F = np.stack([np.cos(phi), np.sin(phi)], 1)
        return HumanPlan(
            F=Fm[:, None] * e_F, e_F=e_F, l=l, theta=th, xh=xh,
            xd=self._robot(xh, phi, l, th), q=np.full(N + 1, start.q0, dtype=int), success=False,
            status=status, iterations=spent.iterations, solve_time_s=time.perf_counter() - spent.t_start,
            schedules_tried=spent.tries, horizon_s=self.params.N * self.params.T,
        )

