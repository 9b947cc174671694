"""Stage 1's NLP (the human motion planner's, see human_planner's docstring), built once.

Its layout: per step k = 1..N the decision variables `Var` (NV of them, in this order) and
the constraint rows `Row` (NG), so that `x` and `g` are (N, NV) and (N, NG) arrays raveled
row by row; the parameters `PARAMETERS`, each raveled as CasADi's vec() does (column-major).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import casadi as ca

from .params import HumanPlannerParams
from .robot_mpc import softmin
from .solver import Solver, ipopt_solver


class Var:
    """Columns of the decision variables of one step."""

    F, PHI, L, THETA = 0, 1, 2, 3  # force magnitude, its angle, rope length, robot yaw
    GUESS = slice(0, 4)  # (F, phi, l, theta): what an initial guess gives
    XH = slice(4, 6)  # the human's position
    SLACK = slice(6, 10)  # obstacle slacks, in units of slack_max, one per Row.OBSTACLES row


NV = 10
NOBS = 4  # obstacle rows per step: human, robot front, robot rear, rope


class Row:
    """Constraint rows of one step."""

    DYNAMICS = slice(0, 2)  # the human's walking step, = 0
    DF = 2  # F_{k+1} - F_k, within the schedule's guard bounds
    DPHI = 3  # phi_{k+1} - phi_k, within +-phi_F
    PHI_THETA = 4  # phi_{k+1} - theta_{k+1}, within +-phi_theta
    OBSTACLES = slice(5, 9)  # smooth-min clearances (human, robot front, robot rear, rope), >= 0


NG = 9
HUMAN, ROBOT, ROPE = 0, 1, 2  # the bodies' obstacle sets: rows of r_req and of the planner's (3, n) arrays
PARAMETERS = ("xh0", "s0", "q", "ab", "ref", "target", "obs", "r_req")


@dataclass
class StageOneNLP:
    """The NLP's constraint function ``g(x, p)`` and its three IPOPT solvers: warm-started
    (``warm``), cold (``cold``) and iteration-capped for a call's second schedule (``probe``)."""

    g: ca.Function
    warm: Solver
    cold: Solver
    probe: Solver


def build_nlp(p: HumanPlannerParams, gentle: bool = False) -> StageOneNLP:
    """Stage 1's NLP for the parameters p; ``gentle``: on a gentle route, where the bound on
    phi - theta widens to phi_theta_gentle for pulls up to F_th + gentle_force (a smooth step
    over the next 2 N, so that IPOPT sees no kink)."""
    N, n, g = p.N, p.n_obstacles, p.geometry
    W = ca.SX.sym("w", NV, N)
    Fm, phi, ell, th, XH, S = W[Var.F, :], W[Var.PHI, :], W[Var.L, :], W[Var.THETA, :], W[Var.XH, :], W[Var.SLACK, :]
    P = {
        "xh0": ca.SX.sym("xh0", 2),
        "s0": ca.SX.sym("s0", 4),  # F0, phi0, l0, theta0
        "q": ca.SX.sym("q", N),  # q_0..q_{N-1}
        "ab": ca.SX.sym("ab", 2),
        "ref": ca.SX.sym("ref", 2, N),  # x^h* for k = 0..N-1
        "target": ca.SX.sym("target", 2),
        "obs": ca.SX.sym("obs", 2, 3 * n),  # the n points of each body: human, robot, rope
        "r_req": ca.SX.sym("r_req", 3, n),  # required clearances: rows HUMAN, ROBOT, ROPE
    }
    Fm = ca.horzcat(P["s0"][0], Fm)
    phi = ca.horzcat(P["s0"][1], phi)
    ell = ca.horzcat(P["s0"][2], ell)
    th = ca.horzcat(P["s0"][3], th)
    XH = ca.horzcat(P["xh0"], XH)
    alpha, beta = P["ab"][0], P["ab"][1]
    Qh, Qt, QF = p.Q_h, p.Q_t, p.Q_F
    obs_h, obs_d, obs_r = P["obs"][:, :n], P["obs"][:, n:2 * n], P["obs"][:, 2 * n:]  # HUMAN, ROBOT, ROPE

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
        if gentle:  # scaled so that the row keeps its bounds +-phi_theta
            step = 1 / (1 + ca.exp((Fm[k + 1] - p.F_th - p.gentle_force - 1.0) / 0.25))
            phith = phith * p.phi_theta / (p.phi_theta + (p.phi_theta_gentle - p.phi_theta) * step)
        # obstacles at step k+1
        xh = XH[:, k + 1]
        xf = xh + ell[k + 1] * ek1
        eth = e(th[k + 1])
        xd = xf + g.d_cf * eth
        rows = [softmin(ca.sum1((obs_h - ca.repmat(xh, 1, n)) ** 2), P["r_req"][HUMAN, :], p.softmin_sharpness)]
        for c in (xd + g.circle_offset * eth, xd - g.circle_offset * eth):
            rows.append(softmin(ca.sum1((obs_d - ca.repmat(c, 1, n)) ** 2), P["r_req"][ROBOT, :], p.softmin_sharpness))
        rel = obs_r - ca.repmat(xh, 1, n)
        seg = xf - xh
        t = ca.fmin(1, ca.fmax(0, (seg.T @ rel) / (ell[k + 1] ** 2)))
        near = rel - seg @ t
        rows.append(softmin(ca.sum1(near**2), P["r_req"][ROPE, :], p.softmin_sharpness))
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


    par = ca.vertcat(*(ca.vec(P[name]) for name in PARAMETERS))
    gexpr = ca.vertcat(*blocks)
    nlp = {"x": ca.vec(W), "f": cost, "g": gexpr, "p": par}
    name = "human_planner_gentle" if gentle else "human_planner"
    solver = ipopt_solver(name, nlp, p.ipopt)
    # a schedule without the previous plan's multipliers solves from a cold interior
    # point: IPOPT's warm-start initialisation with zero multipliers takes several times
    # the iterations of a cold start
    cold = dataclasses.replace(p.ipopt, warm_start=False)
    cold_solver = ipopt_solver(f"{name}_cold", nlp, cold) if p.ipopt.warm_start else solver
    # the second schedule of a call: fewer iterations, so that one call stays bounded
    probe = dataclasses.replace(cold, max_iter=min(p.probe_max_iter, p.ipopt.max_iter))
    return StageOneNLP(ca.Function("g", [ca.vec(W), par], [gexpr]), solver, cold_solver,
                       ipopt_solver(f"{name}_probe", nlp, probe))
