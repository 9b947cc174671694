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

import dataclasses
import time
from dataclasses import dataclass

import casadi as ca
import numpy as np

from .params import HumanPlannerParams
from .robot_mpc import body_circles, finite_array, inflate, point_segment_distance, select_obstacles, softmin
from .solver import ipopt_solver

_NV = 10  # variables per step: F, phi, l, theta, x^h (2), obstacle slacks (4)
_NOBS = 4  # obstacle rows per step: human, robot front, robot rear, rope


def next_state(q: int, F_next: float, F: float, F_th: float, jump: float) -> int:
    """The paper's transition q_{k+1} = delta(q_k, F_{k+1}, F_k); jump = delta_F * T."""
    dF = F_next - F
    if q == 0:
        return int(dF >= jump or F >= F_th)
    return int(dF >= -jump and F >= F_th)


def walking_speed(F: np.ndarray, alpha: float, beta: float) -> np.ndarray:
    """Speed along the rope, v = max(0, alpha F + beta)."""
    return np.maximum(0.0, alpha * np.asarray(F) + beta)


@dataclass
class HumanPlan:
    """Plan over k = 0..N (index 0: now). Forces act on the human, towards the robot."""

    F: np.ndarray  # (N+1, 2) force vectors; F[0] the measured one
    e_F: np.ndarray  # (N+1, 2) force (= rope) directions, defined also where F = 0
    l: np.ndarray  # (N+1,) distance human -> fixed point x^f
    theta: np.ndarray  # (N+1,) robot yaw (continuous from theta0)
    xh: np.ndarray  # (N+1, 2) human positions (exact roll-out of F and q)
    xd: np.ndarray  # (N+1, 2) robot centre positions
    q: np.ndarray  # (N+1,) 0 standing, 1 walking
    success: bool
    status: str
    iterations: int  # IPOPT iterations, all schedules tried
    solve_time_s: float  # wall time of the whole plan() call
    cost: float = float("nan")
    schedules_tried: int = 0
    horizon_s: float = 3.0  # N * T
    obstacles: np.ndarray | None = None  # (3, n_obstacles, 2) the map points planned against: human, robot circles, rope
    clearance: np.ndarray | None = None  # (3, n_obstacles) their clearances
    slack: np.ndarray | None = None  # (N+1,) m of clearance given up at each step (<= slack_max)


    def robot_reference(self, t0: float, M: int, T: float) -> np.ndarray:
        """Stage-2 reference (M+1, 3): robot (x, y, yaw) at t0 + kT after the plan's start,
        linearly interpolated, held at the horizon's end."""
        t_plan = np.arange(len(self.xd)) * (self.horizon_s / (len(self.xd) - 1))
        t = np.clip(t0 + T * np.arange(M + 1), 0.0, t_plan[-1])
        return np.column_stack([np.interp(t, t_plan, self.xd[:, 0]), np.interp(t, t_plan, self.xd[:, 1]),
                                np.interp(t, t_plan, self.theta)])


@dataclass
class _Bounds:
    q: np.ndarray  # (N+1,) schedule
    lbF: np.ndarray  # (N,) bounds on F_1..F_N
    ubF: np.ndarray
    lbdF: np.ndarray  # (N,) bounds on F_{k+1} - F_k, k = 0..N-1
    ubdF: np.ndarray


class HumanMotionPlanner:
    """Build the NLP once; plan() every planner step (5 Hz)."""

    def __init__(self, params: HumanPlannerParams | None = None) -> None:
        self.params = p = params or HumanPlannerParams()
        N, n, g = p.N, p.n_obstacles, p.geometry
        self._r_h = inflate(g.d_s + g.r_h + g.r_obs, p.obstacle_spacing)
        self._r_d = inflate(g.d_s + g.r_d + g.r_obs, p.obstacle_spacing)
        self._r_rope = inflate(g.rope_clearance + g.r_obs, p.obstacle_spacing)

        W = ca.SX.sym("w", _NV, N)
        Fm, phi, ell, th, XH, S = W[0, :], W[1, :], W[2, :], W[3, :], W[4:6, :], W[6:10, :]
        P = {
            "xh0": ca.SX.sym("xh0", 2),
            "s0": ca.SX.sym("s0", 4),  # F0, phi0, l0, theta0
            "q": ca.SX.sym("q", N),  # q_0..q_{N-1}
            "ab": ca.SX.sym("ab", 2),
            "ref": ca.SX.sym("ref", 2, N),  # x^h* for k = 0..N-1
            "target": ca.SX.sym("target", 2),
            "obs": ca.SX.sym("obs", 2, 3 * n),  # the n points of each body: human, robot, rope
            "r_req": ca.SX.sym("r_req", 3, n),  # required clearances: human, robot, rope
        }
        Fm = ca.horzcat(P["s0"][0], Fm)
        phi = ca.horzcat(P["s0"][1], phi)
        ell = ca.horzcat(P["s0"][2], ell)
        th = ca.horzcat(P["s0"][3], th)
        XH = ca.horzcat(P["xh0"], XH)
        alpha, beta = P["ab"][0], P["ab"][1]
        Qh, Qt, QF = p.Q_h, p.Q_t, p.Q_F
        obs_h, obs_d, obs_r = P["obs"][:, :n], P["obs"][:, n:2 * n], P["obs"][:, 2 * n:]

        def e(a: ca.SX) -> ca.SX:
            return ca.vertcat(ca.cos(a), ca.sin(a))

        # robot centres k = 0..N, whose steps should stay within stage 2's reach (robot_limits)
        XD = [XH[:, k] + ell[k] * e(phi[k]) + g.d_cf * e(th[k]) for k in range(N + 1)]
        vx_min, vx_max, vy_max, omega_max = (v * p.T for v in p.robot_limits)
        cost = 0
        blocks = []
        for k in range(N):
            ek, ek1 = e(phi[k]), e(phi[k + 1])
            v = ca.fmax(0, alpha * Fm[k] + beta)
            dyn = XH[:, k + 1] - (XH[:, k] + P["q"][k] * v * ek * p.T)
            dF = Fm[k + 1] - Fm[k]
            dphi = phi[k + 1] - phi[k]
            phith = phi[k + 1] - th[k + 1]
            # obstacles at step k+1
            xh = XH[:, k + 1]
            xf = xh + ell[k + 1] * ek1
            eth = e(th[k + 1])
            xd = xf + g.d_cf * eth
            rows = [softmin(ca.sum1((obs_h - ca.repmat(xh, 1, n)) ** 2), P["r_req"][0, :], p.softmin_sharpness)]
            for c in (xd + g.circle_offset * eth, xd - g.circle_offset * eth):
                rows.append(softmin(ca.sum1((obs_d - ca.repmat(c, 1, n)) ** 2), P["r_req"][1, :], p.softmin_sharpness))
            rel = obs_r - ca.repmat(xh, 1, n)
            seg = xf - xh
            t = ca.fmin(1, ca.fmax(0, (seg.T @ rel) / (ell[k + 1] ** 2)))
            near = rel - seg @ t
            rows.append(softmin(ca.sum1(near**2), P["r_req"][2, :], p.softmin_sharpness))
            # slacks in units of slack_max: a penalty gradient of w_slack * slack_max, not w_slack,
            # keeps IPOPT's gradient-based objective scaling from drowning the other costs
            sigma = p.slack_max * S[:, k]
            blocks.append(ca.vertcat(dyn, dF, dphi, phith, ca.vertcat(*rows) + sigma))
            # the robot's step in its own frame (mid-step yaw) and its turn: beyond the limits a
            # quadratic penalty, not a bound (hard rows leave IPOPT no feasible point in many
            # safe-stop restarts), on a smooth max(0, x) (1 cm wide): max() itself has a kink
            # that costs IPOPT iterations on every solve
            th_mid = 0.5 * (th[k] + th[k + 1])
            move = XD[k + 1] - XD[k]
            fwd = ca.cos(th_mid) * move[0] + ca.sin(th_mid) * move[1]
            lat = -ca.sin(th_mid) * move[0] + ca.cos(th_mid) * move[1]
            turn = th[k + 1] - th[k]
            over = ca.vertcat(fwd - vx_max, vx_min - fwd, lat - vy_max, -vy_max - lat, turn - omega_max, -omega_max - turn)
            cost += p.w_reach * ca.sumsqr(0.5 * (over + ca.sqrt(over**2 + 1e-4)))
            cost += p.w_slack * ca.sum1(sigma) + p.w_slack * 10 * ca.sumsqr(sigma)

            ex = XH[:, k] - P["ref"][:, k]
            cost += Qh[0] * ex[0] ** 2 + Qh[1] * ex[1] ** 2
            dFv = Fm[k + 1] * ek1 - Fm[k] * ek
            cost += QF[0] * dFv[0] ** 2 + QF[1] * dFv[1] ** 2
            cost += p.w_dtheta * (1 - ca.cos(th[k + 1] - th[k]))
            cost += p.w_l * (p.K * (ell[k + 1] - ell[k]) - dF) ** 2
        eN = XH[:, N] - P["target"]
        cost += Qt[0] * eN[0] ** 2 + Qt[1] * eN[1] ** 2

        self._order = ("xh0", "s0", "q", "ab", "ref", "target", "obs", "r_req")
        par = ca.vertcat(*(ca.vec(P[name]) for name in self._order))
        gexpr = ca.vertcat(*blocks)
        self._ng_step = 9
        nlp = {"x": ca.vec(W), "f": cost, "g": gexpr, "p": par}
        self._g = ca.Function("g", [ca.vec(W), par], [gexpr])
        self._solver = ipopt_solver("human_planner", nlp, p.ipopt)
        # a schedule without the previous plan's multipliers solves from a cold interior
        # point: IPOPT's warm-start initialisation with zero multipliers takes several times
        # the iterations of a cold start
        cold = dataclasses.replace(p.ipopt, warm_start=False)
        self._cold_solver = ipopt_solver("human_planner_cold", nlp, cold) if p.ipopt.warm_start else self._solver
        # the second schedule of a call: fewer iterations, so that one call stays bounded
        probe = dataclasses.replace(cold, max_iter=min(p.probe_max_iter, p.ipopt.max_iter))
        self._probe_solver = ipopt_solver("human_planner_probe", nlp, probe)
        self._prev: dict[str, np.ndarray] | None = None
        self._stop_next = 0  # the stop schedule the next call tries first

    @property
    def warm(self) -> bool:
        """A previous plan will warm-start the next call."""
        return self._prev is not None

    def reset(self) -> None:
        """Forget the previous plan (new episode)."""
        self._prev = None
        self._stop_next = 0

    # ---- schedules -------------------------------------------------------
    def _bounds(self, q: np.ndarray, F0: float) -> _Bounds | None:
        """Guard bounds that make the transition rule produce schedule q; None if impossible."""
        p = self.params
        N, th, jump, m = p.N, p.F_th, p.delta_F * p.T, p.guard_margin
        lbF, ubF = np.full(N, p.F_min), np.full(N, p.F_max)
        lbdF, ubdF = np.full(N, -np.inf), np.full(N, np.inf)
        for k in range(N):
            a, b = int(q[k]), int(q[k + 1])
            if k == 0:
                walk_now = F0 >= th  # exact rule on the measured force
                if (a, b) == (1, 1):
                    if not walk_now:
                        return None
                    lbdF[0] = -jump + m
                elif (a, b) == (1, 0):
                    if walk_now:
                        ubdF[0] = -jump - m
                elif (a, b) == (0, 0):
                    if walk_now:
                        return None
                    ubdF[0] = jump - m
                elif not walk_now:  # (0, 1)
                    lbdF[0] = jump + m
                continue
            if b == 1:
                lbF[k - 1] = max(lbF[k - 1], th + m)
                if a == 1:
                    lbdF[k] = -jump + m
            else:
                ubF[k - 1] = min(ubF[k - 1], th - m)
                if a == 0:
                    ubdF[k] = jump - m
        if np.any(lbF > ubF):
            return None
        return _Bounds(np.asarray(q, dtype=int), lbF, ubF, lbdF, ubdF)

    def _schedule(self, q0: int, first_stand: int, restart: int) -> np.ndarray:
        """q_0 = q0; standing for first_stand <= k < restart, walking elsewhere."""
        q = np.ones(self.params.N + 1, dtype=int)
        q[first_stand:restart] = 0
        q[0] = q0
        return q

    # ---- planning ---------------------------------------------------------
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
        success=False, and the controller keeps its shifted previous plan.
        """
        t_start = time.perf_counter()
        p = self.params
        N = p.N
        xh0 = finite_array(xh0, (2,), "xh0")
        xd0 = finite_array(xd0, (2,), "xd0")
        theta0 = float(finite_array(theta0, (), "theta0"))
        F0 = float(finite_array(F0, (), "F0"))
        ref = finite_array(ref_path, (N + 1, 2), "ref_path")
        target = ref[-1] if target is None else finite_array(target, (2,), "target")
        alpha, beta = float(finite_array(alpha, (), "alpha")), float(finite_array(beta, (), "beta"))
        if F0 < 0:
            raise ValueError(f"F0: tension must be >= 0, got {F0}")
        if q0 not in (0, 1):
            raise ValueError(f"q0: expected 0 (standing) or 1 (walking), got {q0!r}")
        if alpha <= 0:
            raise ValueError(f"alpha: must be > 0 (speed grows with force), got {alpha}")

        g = p.geometry
        e_th0 = np.array([np.cos(theta0), np.sin(theta0)])
        rope0 = xd0 - g.d_cf * e_th0 - xh0
        l0 = float(np.hypot(*rope0))
        if l0 < 1e-3:
            raise ValueError("xh0, xd0: the human is at the robot's fixed point (rope length 0)")
        phi0 = float(np.arctan2(rope0[1], rope0[0]))
        # yaw on the branch of the rope angle so that |phi - theta| is the true angle
        th0 = phi0 + (theta0 - phi0 + np.pi) % (2 * np.pi) - np.pi
        s0 = np.array([F0, phi0, l0, th0])

        guess = self._guess(s0, initial)
        # the step to k=1 is committed (F_0, q_0 fixed): fail only on a true collision,
        # a cut into the safety margin is relaxed like the current state's
        xh1 = xh0 + q0 * walking_speed(F0, alpha, beta) * np.array([np.cos(phi0), np.sin(phi0)]) * p.T
        obs, r_req, mask = self._obstacles(obstacles, xh0, xh1, s0, guess, ref)
        if np.any(mask[0] & (np.linalg.norm(obs[0] - xh1, axis=1) < g.r_h + g.r_obs)):
            return self._fail(t_start, guess, s0, xh0, q0, "committed first step collides", 0, 0)
        base = {"xh0": xh0, "s0": s0, "ab": np.array([alpha, beta]), "ref": ref[:N], "target": target,
                "obs": obs.reshape(-1, 2), "r_req": r_req}

        asap = self._asap(q0, F0)
        tried: list[tuple[int, ...]] = []
        results = []
        iterations = 0

        def attempt(q: np.ndarray) -> None:
            nonlocal iterations
            key = tuple(int(v) for v in q)
            if key in tried or len(tried) >= p.max_schedule_tries:
                return
            tried.append(key)
            bnd = self._bounds(q, F0)
            if bnd is None:
                return
            res = self._solve(bnd, base, guess, warm=self._prev if key == self._incumbent_key(q0) else None,
                              probe=len(tried) > 1)
            iterations += res["iterations"]
            if res["success"]:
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
                attempt(self._schedule(q0, first, min(restarts[k], N + 1)))
                self._stop_next = (k + 1) % len(restarts)

        if not results:
            return self._fail(t_start, guess, s0, xh0, q0, "no feasible schedule", iterations, len(tried))
        best = min(results, key=lambda r: r["cost"])
        plan = self._finish(best, s0, xh0, theta0, th0, alpha, beta, t_start, iterations, len(tried))
        plan.obstacles, plan.clearance = obs, r_req
        return plan

    def _asap(self, q0: int, F0: float) -> np.ndarray:
        """Walk from the first step the rule allows."""
        if q0 == 1 and F0 < self.params.F_th:
            return self._schedule(1, 1, 2)
        return self._schedule(q0, 1, 1)

    def _incumbent_key(self, q0: int) -> tuple[int, ...] | None:
        if self._prev is None:
            return None
        q = np.concatenate([self._prev["q"][1:], self._prev["q"][-1:]])
        q[0] = q0
        return tuple(int(v) for v in q)

    def _incumbent(self, q0: int, F0: float) -> np.ndarray | None:
        key = self._incumbent_key(q0)
        if key is None or self._bounds(np.array(key), F0) is None:
            return None
        return np.array(key)

    def _guess(self, s0: np.ndarray, initial: np.ndarray | None = None) -> np.ndarray:
        """Initial primal values (N, 4): shifted previous plan, else ``initial``, else hold the
        current state."""
        p = self.params
        if self._prev is None and initial is None:
            F = np.clip(max(s0[0], p.F_th + 2.0), p.F_min, p.F_max)
            l = np.clip(s0[2], p.l_min, p.l_max)
            return np.tile([F, s0[1], l, s0[3]], (p.N, 1))
        if self._prev is not None:
            w = self._prev["w"][:, :4]
            w = np.vstack([w[1:], w[-1:]])
        else:
            w = finite_array(initial, (p.N, 4), "initial").copy()
            w[:, 0] = np.clip(w[:, 0], p.F_min, p.F_max)
            w[:, 2] = np.clip(w[:, 2], p.l_min, p.l_max)
        # the angles may sit on another 2*pi branch than the current rope angle
        shift = 2 * np.pi * np.round((w[0, 1] - s0[1]) / (2 * np.pi))
        w[:, 1] -= shift
        w[:, 3] -= shift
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

    def _obstacles(self, points: np.ndarray, xh0: np.ndarray, xh1: np.ndarray, s0: np.ndarray, guess: np.ndarray, ref: np.ndarray):
        """The n_obstacles map points nearest each body's predicted motion (human, robot
        circles, rope: one set each, so that a wall by the robot does not use up the points a
        door jamb by the person needs), (3, n, 2); their relaxed clearances (3, n); real-point
        masks (3, n)."""
        p, g = self.params, self.params.geometry
        phi = np.concatenate([[s0[1]], guess[:, 1]])
        l = np.concatenate([[s0[2]], guess[:, 2]])
        th = np.concatenate([[s0[3]], guess[:, 3]])
        xh = np.vstack([xh0, ref[1:]])
        xd = self._robot(xh, phi, l, th)
        xf = xd - g.d_cf * np.stack([np.cos(th), np.sin(th)], 1)
        rope = (xh[:, None] + np.linspace(0.0, 1.0, 4)[None, :, None] * (xf - xh)[:, None]).reshape(-1, 2)
        chosen = [select_obstacles(points, anchors, p.n_obstacles, p.obstacle_spacing)
                  for anchors in (xh, body_circles(xd, th, g).reshape(-1, 2), rope)]
        obs = np.stack([c[0] for c in chosen])
        mask = np.stack([c[1] for c in chosen])
        circles0 = body_circles(xd[0], th[0], g)
        d_h = np.minimum(np.linalg.norm(obs[0] - xh0, axis=1), np.linalg.norm(obs[0] - xh1, axis=1))
        d_d = np.linalg.norm(obs[1][:, None, :] - circles0[None], axis=2).min(1)
        d_r = point_segment_distance(obs[2], xh0, xf[0])
        req = np.stack([np.minimum(self._r_h, d_h), np.minimum(self._r_d, d_d), np.minimum(self._r_rope, d_r)])
        return obs, np.where(mask, np.maximum(req, 0.0), 0.0), mask

    def _rope_bounds(self, l0: float) -> tuple[np.ndarray, np.ndarray]:
        """Bounds on l_1..l_N: [l_min, l_max], from a rope length outside them reached at half
        the robot's top speed (the person walked on into a short rope during a stop; the
        robot cannot open it to l_min in one step)."""
        p = self.params
        reach = 0.5 * p.robot_limits[1] * p.T * np.arange(1, p.N + 1)
        return np.minimum(p.l_min, l0 + reach), np.maximum(p.l_max, l0 - reach)

    def _solve(self, bnd: _Bounds, base: dict, guess: np.ndarray, warm: dict | None, probe: bool = False) -> dict:
        p = self.params
        N = p.N
        values = {**base, "q": bnd.q[:N].astype(float)}
        # casadi vec() is column-major: (k, 2) arrays flatten row-wise, r_req (3, n) column-wise
        values["r_req"] = np.asarray(values["r_req"]).ravel(order="F")
        par = np.concatenate([np.ravel(np.asarray(values[name], dtype=float)) for name in self._order])
        # guess forces inside the schedule's bounds, positions from the exact roll-out
        w = guess.copy()
        w[:, 0] = np.clip(w[:, 0], bnd.lbF, bnd.ubF)
        Fm = np.concatenate([[base["s0"][0]], w[:, 0]])
        phi = np.concatenate([[base["s0"][1]], w[:, 1]])
        xh = self._rollout(base["xh0"], bnd.q, Fm, phi, *base["ab"])
        x0 = np.hstack([w, xh[1:], np.zeros((N, _NOBS))])
        # slacks start at the guess's violations: IPOPT starts feasible in the obstacle rows
        rows = np.asarray(self._g(x0.ravel(), par)).reshape(N, self._ng_step)[:, 5:]
        x0[:, 6:] = np.clip(-rows / max(p.slack_max, 1e-9), 0.0, 1.0)
        x0 = x0.ravel()

        inf = np.inf
        l_lo, l_hi = self._rope_bounds(float(base["s0"][2]))
        lbx = np.column_stack([bnd.lbF, np.full(N, -inf), l_lo, np.full(N, -inf), np.full((N, 2), -inf),
                               np.zeros((N, _NOBS))]).ravel()
        ubx = np.column_stack([bnd.ubF, np.full(N, inf), l_hi, np.full(N, inf), np.full((N, 2), inf),
                               np.ones((N, _NOBS))]).ravel()
        ng = self._ng_step
        lbg = np.zeros((N, ng))
        ubg = np.full((N, ng), inf)
        ubg[:, :2] = 0.0
        lbg[:, 2], ubg[:, 2] = bnd.lbdF, bnd.ubdF
        lbg[:, 3], ubg[:, 3] = -p.phi_F, p.phi_F
        lbg[:, 4], ubg[:, 4] = -p.phi_theta, p.phi_theta
        args = {"x0": x0, "p": par, "lbx": lbx, "ubx": ubx, "lbg": lbg.ravel(), "ubg": ubg.ravel()}
        if warm is not None:
            args["lam_x0"] = _shift_rows(warm["lam_x"].reshape(N, _NV))
            args["lam_g0"] = _shift_rows(warm["lam_g"].reshape(N, ng))
        solver = self._probe_solver if probe else self._solver if warm is not None else self._cold_solver
        sol = solver(**args)
        stats = solver.stats()
        wsol = np.asarray(sol["x"]).reshape(N, _NV)
        Fm = np.concatenate([[base["s0"][0]], wsol[:, 0]])
        q_exact = self._exact_q(bnd.q[0], Fm)
        slack = p.slack_max * wsol[:, 6:].max(axis=1)
        solved = bool(stats["success"])
        if not solved and stats["return_status"] == "Maximum_Iterations_Exceeded":
            g = np.asarray(self._g(wsol.ravel(), par)).ravel()
            off = np.concatenate([lbg.ravel() - g, g - ubg.ravel(), lbx - wsol.ravel(), wsol.ravel() - ubx])
            solved = float(off.max()) <= p.capped_feasibility_tol
        ok = solved and np.array_equal(q_exact, bnd.q)
        return {
            "success": ok,
            "status": str(stats["return_status"]),
            "iterations": int(stats["iter_count"]),
            "cost": float(sol["f"]),
            "w": wsol,
            "q": bnd.q,
            "Fm": Fm,
            "lam_x": np.asarray(sol["lam_x"]).ravel(),
            "lam_g": np.asarray(sol["lam_g"]).ravel(),
            "slack": slack,
        }

    def _exact_q(self, q0: int, Fm: np.ndarray) -> np.ndarray:
        p = self.params
        q = np.empty(p.N + 1, dtype=int)
        q[0] = q0
        for k in range(p.N):
            q[k + 1] = next_state(int(q[k]), float(Fm[k + 1]), float(Fm[k]), p.F_th, p.delta_F * p.T)
        return q

    def _finish(self, res, s0, xh0, theta0, th0, alpha, beta, t_start, iterations, tries) -> HumanPlan:
        w = res["w"]
        Fm = res["Fm"]
        phi = np.concatenate([[s0[1]], w[:, 1]])
        l = np.concatenate([[s0[2]], w[:, 2]])
        th = np.concatenate([[th0], w[:, 3]])
        xh = self._rollout(xh0, res["q"], Fm, phi, alpha, beta)
        xd = self._robot(xh, phi, l, th)
        self._prev = {"w": w, "q": res["q"], "lam_x": res["lam_x"], "lam_g": res["lam_g"]}
        e_F = np.stack([np.cos(phi), np.sin(phi)], 1)
        return HumanPlan(
            F=Fm[:, None] * e_F, e_F=e_F, l=l, theta=theta0 + (th - th0), xh=xh, xd=xd, q=res["q"].copy(),
            success=True, status=res["status"], iterations=iterations,
            solve_time_s=time.perf_counter() - t_start, cost=res["cost"], schedules_tried=tries,
            horizon_s=self.params.N * self.params.T, slack=np.concatenate([[0.0], res["slack"]]),
        )

    def _fail(self, t_start, guess, s0, xh0, q0, status, iterations, tries) -> HumanPlan:
        """success=False with the guess as placeholder arrays; the previous plan is kept,
        shifted one step so that it stays aligned with time for the next call."""
        N = self.params.N
        if self._prev is not None:
            prev = self._prev
            self._prev = {
                "w": np.vstack([prev["w"][1:], prev["w"][-1:]]),
                "q": np.concatenate([prev["q"][1:], prev["q"][-1:]]),
                "lam_x": _shift_rows(prev["lam_x"].reshape(N, _NV)),
                "lam_g": _shift_rows(prev["lam_g"].reshape(N, self._ng_step)),
            }
        phi = np.concatenate([[s0[1]], guess[:, 1]])
        l = np.concatenate([[s0[2]], guess[:, 2]])
        th = np.concatenate([[s0[3]], guess[:, 3]])
        Fm = np.concatenate([[s0[0]], guess[:, 0]])
        xh = np.tile(xh0, (N + 1, 1))
        e_F = np.stack([np.cos(phi), np.sin(phi)], 1)
        return HumanPlan(
            F=Fm[:, None] * e_F, e_F=e_F, l=l, theta=th, xh=xh,
            xd=self._robot(xh, phi, l, th), q=np.full(N + 1, q0, dtype=int), success=False,
            status=status, iterations=iterations, solve_time_s=time.perf_counter() - t_start,
            schedules_tried=tries, horizon_s=self.params.N * self.params.T,
        )


def _shift_rows(a: np.ndarray) -> np.ndarray:
    return np.vstack([a[1:], a[-1:]]).ravel()
