"""Stage 2: robot trajectory-tracking MPC (paper, Motion Planning 2), and the
obstacle geometry shared with stage 1.

State (x^d, y^d, theta), input u = (vx, vy, omega) in the body frame,
x_{k+1} = x_k + D R_z(theta_k) u_k T, D = diag(0.85, 0.85, 0.9) while the human
walks (pulled robot), identity while standing. Cost: sum over k = 1..M of
||x_k - x_k*||^2_Qd (the yaw error as 2(1 - cos), so no wrapping) plus
sum_k ||u_k||^2_Rd. The paper's sum runs k = 0..M-1; its k = 0 term is a
constant, so we count k = M instead and every input pays for its effect.

Obstacles: the two body circles keep d_s + r_d + r_obs from a fixed number of map
points (parameters, so the NLP is built once). A point the current pose already
violates is relaxed to its current distance: the robot may not get closer but
is not asked to jump out.

Acceleration (not in the paper's model, but the robot's command filter has it): each
input differs from the one before (the first from the command now) by at most
accel_max T, and the pose the robot would brake to from step M, straight at full
deceleration, keeps clear too. Without it the 0.5 s horizon sees walls inside the
robot's 0.3 m stopping distance too late to stop short of them at full speed.
Braking from the command now is always feasible.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import casadi as ca
import numpy as np
from scipy.spatial import cKDTree

from guide_env.geometry import body_circles_batch, wrap_angle

from .params import RobotGeometry, RobotMPCParams, default_mpc_config
from .solver import ipopt_solver

_FAR = 1e3  # padding points sit this far from the anchors (m)


def softmin(d2: ca.SX, r_req: ca.SX, sharpness: float) -> ca.SX:
    """Smooth minimum over points of clearance d_j - r_j (d2: squared distances, 1 x n).

    One constraint softmin >= 0 per circle and step instead of one per point:
    the log-sum-exp lies below the true minimum (by at most log(n)/sharpness,
    when n points are equally close), so it implies every per-point constraint
    while IPOPT handles 16x fewer rows (the per-point form costs ~3x the time).
    """
    gap = ca.sqrt(d2 + 1e-10) - r_req
    low = ca.mmin(gap)
    return low - ca.log(ca.sum2(ca.exp(-sharpness * (gap - low)))) / sharpness


def inflate(radius: float, spacing: float) -> float:
    """Clearance to the chosen points that keeps `radius` from a straight wall.

    Greedy selection leaves gaps of up to 2*spacing between chosen points of a
    wall; a circle midway between two of them is then within `radius` of the
    wall unless its clearance to them is hypot(radius, spacing).
    """
    return float(np.hypot(radius, spacing))


def body_circles(xd: np.ndarray, theta: np.ndarray, geom: RobotGeometry) -> np.ndarray:
    """Centres of the two robot circles, shape (..., 2, 2): [front, rear]."""
    return body_circles_batch(xd, theta, geom.circle_offset)


def select_obstacles(
    points: np.ndarray, anchors: np.ndarray, n: int, min_spacing: float
) -> tuple[np.ndarray, np.ndarray]:
    """The n map points nearest the anchors (the predicted circle centres).

    Greedy in order of distance, skipping points closer than min_spacing to one
    already taken, so that a wall is covered over a longer stretch (the
    clearances are inflated to match, see `inflate`). Returns (n, 2) points, padded far away, and a mask of the
    real ones.
    """
    points = np.asarray(points, dtype=float).reshape(-1, 2)
    if not np.all(np.isfinite(points)):
        raise ValueError("obstacles: contains NaN or infinite coordinates")
    chosen: list[np.ndarray] = []
    if len(points):
        dist, _ = cKDTree(anchors).query(points)
        for idx in np.argsort(dist, kind="stable"):
            p = points[idx]
            if all(np.hypot(*(p - c)) >= min_spacing for c in chosen):
                chosen.append(p)
                if len(chosen) == n:
                    break
    out = np.tile(anchors.mean(axis=0) + _FAR, (n, 1))
    mask = np.zeros(n, dtype=bool)
    if chosen:
        out[: len(chosen)] = np.asarray(chosen)
        mask[: len(chosen)] = True
    return out, mask


@dataclass
class RobotPlan:
    u: np.ndarray  # (M, 3) body-frame (vx, vy, omega)
    x: np.ndarray  # (M+1, 3) predicted (x, y, theta), x[0] the current pose
    success: bool
    status: str
    iterations: int
    solve_time_s: float


class RobotMPC:
    """Tracking MPC of the robot pose; build once, call solve() every control step."""

    def __init__(self, params: RobotMPCParams | None = None) -> None:
        self.params = p = params or default_mpc_config().robot
        M, n = p.M, p.n_obstacles
        g = p.geometry
        self._radius_by_route = {gentle: inflate(g.robot_margin(gentle) + g.r_d + g.r_obs, p.obstacle_spacing)
                                 for gentle in (False, True)}
        self.gentle = False  # on a gentle route the robot keeps d_s_gentle

        U = ca.SX.sym("u", 3, M)
        X = ca.SX.sym("x", 3, M)  # states 1..M (multiple shooting)
        x0 = ca.SX.sym("x0", 3)
        ref = ca.SX.sym("ref", 3, M + 1)
        obs = ca.SX.sym("obs", 2, n)
        r_req = ca.SX.sym("r_req", 1, n)  # required clearance per point
        dvec = ca.SX.sym("D", 3)
        u_prev = ca.SX.sym("u_prev", 3)  # the command now

        def clearances(pose: ca.SX) -> list[ca.SX]:
            head = ca.vertcat(ca.cos(pose[2]), ca.sin(pose[2])) * g.circle_offset
            return [softmin(ca.sum1((obs - ca.repmat(centre, 1, n)) ** 2), r_req, p.softmin_sharpness)
                    for centre in (pose[:2] + head, pose[:2] - head)]

        Qd, Rd = p.Q_d, p.R_d
        cost = 0
        dyn, clear, rate = [], [], []
        prev, u_before = x0, u_prev
        for k in range(M):
            u = U[:, k]
            dyn.append(X[:, k] - (prev + dvec * body_to_world(prev[2], u) * p.T))
            rate.append(u - u_before)
            xk = X[:, k]
            e = xk - ref[:, k + 1]
            cost += Qd[0] * e[0] ** 2 + Qd[1] * e[1] ** 2 + Qd[2] * 2 * (1 - ca.cos(e[2]))
            cost += Rd[0] * u[0] ** 2 + Rd[1] * u[1] ** 2 + Rd[2] * u[2] ** 2
            clear += clearances(xk)
            prev, u_before = xk, u
        clear += clearances(braking_pose(X[:, M - 1], U[:, M - 1], p.accel_max))

        w = ca.vertcat(ca.vec(U), ca.vec(X))
        gexpr = ca.vertcat(*dyn, *clear, *rate)
        par = ca.vertcat(x0, ca.vec(ref), ca.vec(obs), ca.vec(r_req), dvec, u_prev)
        self._n_dyn = 3 * M
        self._n_clear = 2 * (M + 1)
        self._solver = ipopt_solver("robot_mpc", {"x": w, "f": cost, "g": gexpr, "p": par}, p.ipopt)
        inf = np.inf
        lbu = np.tile([p.vx_min, -p.vy_max, -p.omega_max], M)
        ubu = np.tile([p.vx_max, p.vy_max, p.omega_max], M)
        self._lbx = np.concatenate([lbu, np.full(3 * M, -inf)])
        self._ubx = np.concatenate([ubu, np.full(3 * M, inf)])
        step = np.tile(np.asarray(p.accel_max, dtype=float) * p.T, M)
        self._lbg = np.concatenate([np.zeros(self._n_dyn + self._n_clear), -step])
        self._ubg = np.concatenate([np.zeros(self._n_dyn), np.full(self._n_clear, inf), step])
        self._warm: dict[str, np.ndarray] | None = None

    def reset(self) -> None:
        """Forget the warm start (new episode)."""
        self._warm = None

    def solve(
        self, x0: np.ndarray, ref: np.ndarray, obstacles: np.ndarray, walking: bool,
        u_prev: np.ndarray | None = None,
    ) -> RobotPlan:
        """Track ref (M+1, 3) from pose x0 (3,), the command now u_prev (3,; default at rest);
        obstacles (n, 2) map points, any n."""
        p = self.params
        M = p.M
        x0 = finite_array(x0, (3,), "x0")
        ref = finite_array(ref, (M + 1, 3), "ref").copy()
        u_prev = np.zeros(3) if u_prev is None else finite_array(u_prev, (3,), "u_prev")
        # keep the reference yaw on the branch of the current yaw (the cost is wrap-free,
        # but the warm start and the returned angles stay continuous this way)
        ref[:, 2] = x0[2] + np.unwrap(wrap_angle(ref[:, 2] - x0[2]))

        stop = np.asarray(braking_pose(x0, u_prev, p.accel_max), dtype=float).ravel()
        anchors = np.vstack([ref, x0, stop])
        anchors = body_circles(anchors[:, :2], anchors[:, 2], p.geometry).reshape(-1, 2)
        obs, mask = select_obstacles(obstacles, anchors, p.n_obstacles, p.obstacle_spacing)
        circles_now = body_circles(x0[:2], x0[2], p.geometry)
        d0 = np.linalg.norm(obs[None, :, :] - circles_now[:, None, :], axis=2).min(0)
        r_req = np.where(mask, np.maximum(np.minimum(self._radius_by_route[self.gentle], d0), 0.0), 0.0)
        # the smooth min lies below the true one: where several points are relaxed to their
        # current distance, standing still would violate softmin >= 0; each circle's bound is
        # then its current smooth min (no closer than now in that measure either), and the
        # braking pose's the smaller of that and its own now
        now = self._softmin_now(circles_now, obs, r_req)
        now_stop = np.minimum(now, self._softmin_now(body_circles(stop[:2], stop[2], p.geometry), obs, r_req))
        lbg = self._lbg.copy()
        lbg[self._n_dyn:self._n_dyn + self._n_clear] = np.concatenate(
            [np.tile(np.minimum(now, 0.0) - 1e-6, M), np.minimum(now_stop, 0.0) - 1e-3])
        dvec = np.asarray(p.D_walking if walking else (1.0, 1.0, 1.0))
        par = np.concatenate([x0, ref.ravel(), obs.ravel(), r_req, dvec, u_prev])

        args = {"p": par, "lbx": self._lbx, "ubx": self._ubx, "lbg": lbg, "ubg": self._ubg}
        if self._warm is None:
            # braking from the command now: feasible by construction (the reference may run
            # through a wall)
            args["x0"] = self._braking_guess(x0, u_prev, dvec)
        else:
            args.update(self._warm)
        t0 = time.perf_counter()
        sol = self._solver(**args)
        elapsed = time.perf_counter() - t0
        stats = self._solver.stats()
        w = np.asarray(sol["x"]).ravel()
        U = w[: 3 * M].reshape(M, 3)
        X = np.vstack([x0, w[3 * M :].reshape(M, 3)])
        success = bool(stats["success"])
        if success:
            lam_g = np.asarray(sol["lam_g"]).ravel()
            lam_x = np.asarray(sol["lam_x"]).ravel()
            nd = self._n_dyn
            self._warm = {
                "x0": np.concatenate([_shift(U), _shift(X[1:])]),
                "lam_x0": np.concatenate([_shift(lam_x[:nd].reshape(M, 3)), _shift(lam_x[nd:].reshape(M, 3))]),
                "lam_g0": np.concatenate([
                    _shift(lam_g[:nd].reshape(M, 3)), _shift(lam_g[nd:nd + 2 * M].reshape(M, 2)),
                    lam_g[nd + 2 * M:nd + self._n_clear], _shift(lam_g[nd + self._n_clear:].reshape(M, 3))]),
            }
        else:
            self._warm = None
        return RobotPlan(U, X, success, str(stats["return_status"]), int(stats["iter_count"]), elapsed)

    def _softmin_now(self, circles: np.ndarray, obs: np.ndarray, r_req: np.ndarray) -> np.ndarray:
        """`softmin` of each circle (2, 2) against the points, in NumPy."""
        sharp = self.params.softmin_sharpness
        gaps = np.linalg.norm(obs[None, :, :] - circles[:, None, :], axis=2) - r_req
        low = gaps.min(axis=1)
        return low - np.log(np.exp(-sharp * (gaps - low[:, None])).sum(axis=1)) / sharp

    def _braking_guess(self, x0: np.ndarray, u_prev: np.ndarray, dvec: np.ndarray) -> np.ndarray:
        """Decision variables of braking at full deceleration from u_prev."""
        p = self.params
        step = np.asarray(p.accel_max, dtype=float) * p.T
        k = np.arange(1, p.M + 1)[:, None]
        U = np.sign(u_prev) * np.maximum(np.abs(u_prev) - k * step, 0.0)
        X, x = np.empty((p.M, 3)), x0.copy()
        for i in range(p.M):
            x = x + dvec * np.asarray(body_to_world(x[2], U[i]), dtype=float).ravel() * p.T
            X[i] = x
        return np.concatenate([U.ravel(), X.ravel()])


def body_to_world(theta, u):
    """World-frame (vx, vy, omega) of body-frame u at yaw theta (CasADi or NumPy)."""
    c, s = ca.cos(theta), ca.sin(theta)
    return ca.vertcat(c * u[0] - s * u[1], s * u[0] + c * u[1], u[2])


def braking_pose(pose, u, accel_max: tuple[float, float, float]):
    """The pose (x, y, theta) the robot stops at from body velocity u, decelerating at
    accel_max in a straight line (linear) and in yaw (CasADi or NumPy)."""
    a_lin = min(accel_max[0], accel_max[1])
    speed = ca.sqrt(u[0] ** 2 + u[1] ** 2 + 1e-8)
    world = body_to_world(pose[2], u)
    reach = speed / (2 * a_lin)  # stopping distance / speed
    return ca.vertcat(pose[0] + world[0] * reach, pose[1] + world[1] * reach,
                      pose[2] + u[2] * ca.fabs(u[2]) / (2 * accel_max[2]))


def _shift(a: np.ndarray) -> np.ndarray:
    """Drop the first row, repeat the last (warm start from the previous solution)."""
    return np.vstack([a[1:], a[-1:]]).ravel()


def finite_array(a: np.ndarray, shape: tuple[int, ...], name: str) -> np.ndarray:
    """a as a float array of the given shape, or a ValueError naming it."""
    a = np.asarray(a, dtype=float)
    if a.shape != shape:
        raise ValueError(f"{name}: expected shape {shape}, got {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{name}: contains NaN or infinite values")
    return a
