"""Numba kernels of BatchedHumanRobotUKF: one predict and one update over the env axis.

Each kernel loops over the envs and does the filter's algebra per env (Cholesky of P, the 15
Julier points, process or measurement model, circular means, covariances, gain) in scalar loops,
in place on the batch's arrays. The caller checks the arguments. The kernels are serial
(no parallel=True) because the simulator shares its few cores with other work. A P that is not
positive definite raises numpy's LinAlgError, as np.linalg.cholesky does, with the envs before
it already advanced.

numba's cache watches this file only, so the parameter columns and the force rule, which the
compiled code freezes, are written out here rather than taken from guide_env.estimation
(tests/env/test_estimation.py checks the force rule against the paper's table).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit
from numpy.linalg import LinAlgError

from guide_env.estimation import STATE_DIM

# columns of the per-env parameter array: the EstimatorParams fields, discount_walking split
PARAM_COLUMNS: tuple[str, ...] = (
    "dt", "d_cf", "alpha", "beta", "sigma_l", "sigma_phi", "sigma_pos", "sigma_yaw", "F_th",
    "delta_F", "step_T", "force_tau", "walking_speed", "discount_vx", "discount_vy",
    "discount_omega", "vel_tau", "sigma_v_walk", "sigma_v_stand", "q_human_pos", "q_robot_pos",
    "q_robot_yaw", "kappa")
COL = {name: i for i, name in enumerate(PARAM_COLUMNS)}

# numba freezes module-level ints as constants
_D_CF, _ALPHA, _BETA = COL["d_cf"], COL["alpha"], COL["beta"]
_SIGMA_L, _SIGMA_PHI, _SIGMA_POS, _SIGMA_YAW = (COL["sigma_l"], COL["sigma_phi"],
                                                COL["sigma_pos"], COL["sigma_yaw"])
_F_TH, _DELTA_F, _STEP_T, _FORCE_TAU = COL["F_th"], COL["delta_F"], COL["step_T"], COL["force_tau"]
_DISCOUNT = COL["discount_vx"]  # then vy, omega
_VEL_TAU, _SIGMA_V_WALK, _SIGMA_V_STAND = COL["vel_tau"], COL["sigma_v_walk"], COL["sigma_v_stand"]
_Q_HUMAN, _Q_ROBOT, _Q_YAW = COL["q_human_pos"], COL["q_robot_pos"], COL["q_robot_yaw"]
_KAPPA = COL["kappa"]

_N = STATE_DIM
_THETA = 4  # index of the robot yaw in the state
_N_SIGMA = 2 * _N + 1
_TAU = 2.0 * math.pi
# Taylor coefficients (-1)^(n/2) / n! of sin and cos
_SIN3, _SIN5, _SIN7, _SIN9, _SIN11 = (
    (-1) ** (n // 2) / math.factorial(n) for n in (3, 5, 7, 9, 11))
_COS2, _COS4, _COS6, _COS8, _COS10, _COS12 = (
    (-1) ** (n // 2) / math.factorial(n) for n in (2, 4, 6, 8, 10, 12))
_N_POSE = 5  # states h reads: human position, robot pose
# sigma points that differ from x in the first 5 states: x, then x + L[:, k], x - L[:, k], k < 5
_H_POINTS = (0,) + tuple(range(1, 1 + _N_POSE)) + tuple(range(1 + _N, 1 + _N + _N_POSE))

# numba's default error model tests every division for zero to raise ZeroDivisionError; numpy's
# lets it give inf or nan and keeps the loops free of those branches. "contract" lets LLVM fuse
# a * b + c into one FMA (one rounding instead of two), the only fast-math licence taken.
_JIT = {"cache": True, "error_model": "numpy", "fastmath": {"contract"}}


@njit(**_JIT)
def _force_rule(q: bool, f_next: float, f_prev: float, F_th: float, delta_F: float,
                step_T: float) -> bool:
    """The paper's transition equation q_{k+1} = delta(q_k, F_{k+1}, F_k) on the load cell's force."""
    dF = f_next - f_prev
    if q:
        return dF >= -delta_F * step_T and f_prev >= F_th
    return dF >= delta_F * step_T or f_prev >= F_th


@njit(**_JIT)
def _wrap(a: float) -> float:
    """geometry.wrap_angle of one float (to rounding); angles in range skip the slow modulo."""
    if -math.pi <= a < math.pi:
        return a
    return (a + math.pi) % _TAU - math.pi


@njit(**_JIT)
def _sin_cos(a: float) -> tuple[float, float]:
    """(sin a, cos a). Small angles (the sigma points' yaw offsets, a turn per step) take the
    Taylor series, several times cheaper than libm's pair; for |a| <= 0.25 its truncation error
    is below 3e-18, so it agrees with libm to an ulp."""
    if not abs(a) <= 0.25:
        return math.sin(a), math.cos(a)
    b = a * a
    s = a * (1.0 + b * (_SIN3 + b * (_SIN5 + b * (_SIN7 + b * (_SIN9 + b * _SIN11)))))
    c = 1.0 + b * (_COS2 + b * (_COS4 + b * (_COS6 + b * (_COS8 + b * (_COS10 + b * _COS12)))))
    return s, c


@njit(**_JIT)
def _small_angle(sn: float, cs: float) -> float:
    """atan2(sn, cs), by the twice cheaper atan where cs > 0 (angles within +-pi/2)."""
    return math.atan(sn / cs) if cs > 0.0 else math.atan2(sn, cs)


@njit(**_JIT)
def _sigma_points(x: np.ndarray, P: np.ndarray, scale: float, L: np.ndarray, sig: np.ndarray,
                  cos_yaw: np.ndarray, sin_yaw: np.ndarray) -> None:
    """Julier points of (x, P) into sig (15, 7): x, x + L[:, k], x - L[:, k] with L L^T = scale P
    (lower Cholesky factor, into L whose upper triangle stays zero), yaw wrapped; the cosine and
    sine of each point's yaw into cos_yaw, sin_yaw (15,).

    The yaws are x's plus or minus L[4, k], zero for k > 4, so angle addition gets all 15 from
    the sines and cosines of x's yaw and 5 small offsets."""
    for j in range(_N):
        for i in range(j, _N):
            acc = scale * P[i, j]
            for k in range(j):
                acc -= L[i, k] * L[j, k]
            if i == j:
                if not acc > 0.0:
                    raise LinAlgError("P is not positive definite")
                L[j, j] = math.sqrt(acc)
            else:
                L[i, j] = acc / L[j, j]
    c0, s0 = math.cos(x[_THETA]), math.sin(x[_THETA])
    cos_yaw[0], sin_yaw[0] = c0, s0
    for j in range(_N):
        sig[0, j] = x[j]
    for k in range(_N):
        for j in range(_N):
            sig[1 + k, j] = x[j] + L[j, k]
            sig[1 + _N + k, j] = x[j] - L[j, k]
        sig[1 + k, _THETA] = _wrap(sig[1 + k, _THETA])
        sig[1 + _N + k, _THETA] = _wrap(sig[1 + _N + k, _THETA])
        sd, cd = _sin_cos(L[_THETA, k]) if k <= _THETA else (0.0, 1.0)
        cos_yaw[1 + k], sin_yaw[1 + k] = c0 * cd - s0 * sd, s0 * cd + c0 * sd
        cos_yaw[1 + _N + k], sin_yaw[1 + _N + k] = c0 * cd + s0 * sd, s0 * cd - c0 * sd


@njit(**_JIT)
def _julier_weights(kappa: float, w: np.ndarray) -> float:
    """filterpy's Julier weights (mean and covariance alike) into w (15,); returns n + kappa."""
    lam = _N + kappa
    w[:] = 0.5 / lam
    w[0] = kappa / lam
    return lam


@njit(**_JIT)
def predict(x: np.ndarray, P: np.ndarray, par: np.ndarray, u: np.ndarray, force: np.ndarray,
            dt: np.ndarray, q_force: np.ndarray, force_seen: np.ndarray, force_filt: np.ndarray,
            force_sample: np.ndarray, since_step: np.ndarray) -> None:
    """The predict of every env: the force rule, then x (N, 7), P (N, 7, 7) in place."""
    L = np.zeros((_N, _N))
    sig = np.empty((_N_SIGMA, _N))
    cos_yaw, sin_yaw, w = np.empty(_N_SIGMA), np.empty(_N_SIGMA), np.empty(_N_SIGMA)
    for i in range(x.shape[0]):
        p, h = par[i], dt[i]
        f = max(0.0, force[i])  # a slack rope can read slightly negative
        if not force_seen[i]:  # the first force only seeds the low-pass and the sample
            force_seen[i] = True
            force_filt[i] = f
            force_sample[i] = f
        else:
            k = 1.0 if p[_FORCE_TAU] == 0.0 else 1.0 - math.exp(-h / p[_FORCE_TAU])
            force_filt[i] += k * (f - force_filt[i])
            since_step[i] += h
            if since_step[i] >= p[_STEP_T] - 1e-9:
                since_step[i] -= p[_STEP_T]
                q_force[i] = _force_rule(q_force[i], force_filt[i], force_sample[i], p[_F_TH],
                                         p[_DELTA_F], p[_STEP_T])
                force_sample[i] = force_filt[i]
        walking = q_force[i]
        lam = _julier_weights(p[_KAPPA], w)
        _sigma_points(x[i], P[i], lam, L, sig, cos_yaw, sin_yaw)

        # process model per sigma point, in place
        if walking:
            speed = max(0.0, p[_ALPHA] * f + p[_BETA])
            d0, d1, d2 = p[_DISCOUNT], p[_DISCOUNT + 1], p[_DISCOUNT + 2]
        else:
            speed, d0, d1, d2 = 0.0, 1.0, 1.0, 1.0
        a = math.exp(-h / p[_VEL_TAU])
        u0, u1, turn = u[i, 0], u[i, 1], d2 * u[i, 2] * h
        s_turn, c_turn = _sin_cos(turn)
        xi, Pi = x[i], P[i]
        xi[:] = 0.0  # becomes the mean, accumulated point by point (x is no longer needed)
        sum_sin = sum_cos = 0.0  # of the new yaws, by angle addition
        for k in range(_N_SIGMA):
            c, sn = cos_yaw[k], sin_yaw[k]
            vm_x = vm_y = 0.0
            if walking:
                rope_x = sig[k, 2] - p[_D_CF] * c - sig[k, 0]
                rope_y = sig[k, 3] - p[_D_CF] * sn - sig[k, 1]
                dist = math.sqrt(rope_x * rope_x + rope_y * rope_y)
                if dist > 1e-6:
                    vm_x, vm_y = speed / dist * rope_x, speed / dist * rope_y
                else:  # a rope of zero length has no direction: pull along the heading
                    vm_x, vm_y = speed * c, speed * sn
            sig[k, 0] += sig[k, 5] * h
            sig[k, 1] += sig[k, 6] * h
            sig[k, 5] = vm_x + a * (sig[k, 5] - vm_x)
            sig[k, 6] = vm_y + a * (sig[k, 6] - vm_y)
            sig[k, 2] += d0 * (c * u0 - sn * u1) * h
            sig[k, 3] += d1 * (sn * u0 + c * u1) * h
            sig[k, _THETA] = _wrap(sig[k, _THETA] + turn)
            for j in range(_N):
                xi[j] += w[k] * sig[k, j]
            sum_sin += w[k] * (sn * c_turn + c * s_turn)
            sum_cos += w[k] * (c * c_turn - sn * s_turn)
        xi[_THETA] = math.atan2(sum_sin, sum_cos)  # the circular mean

        # covariance of the residuals (yaw wrapped), point by point into the lower triangle,
        # which keeps 28 sums independent rather than chaining 15 terms in each
        for r in range(_N):
            for c in range(r + 1):
                Pi[r, c] = 0.0
        for k in range(_N_SIGMA):
            for j in range(_N):
                sig[k, j] -= xi[j]
            sig[k, _THETA] = _wrap(sig[k, _THETA])
            for r in range(_N):
                wr = w[k] * sig[k, r]
                for c in range(r + 1):
                    Pi[r, c] += wr * sig[k, c]
        for r in range(_N):
            for c in range(r):
                Pi[c, r] = Pi[r, c]
        # + Q (diagonal)
        sigma_v = p[_SIGMA_V_WALK] if walking else p[_SIGMA_V_STAND]
        var_v = sigma_v**2 * (1.0 - a * a)  # a^2 = exp(-2 dt / vel_tau)
        Pi[0, 0] += p[_Q_HUMAN]**2 * h
        Pi[1, 1] += p[_Q_HUMAN]**2 * h
        Pi[2, 2] += p[_Q_ROBOT]**2 * h
        Pi[3, 3] += p[_Q_ROBOT]**2 * h
        Pi[_THETA, _THETA] += p[_Q_YAW]**2 * h
        Pi[5, 5] += var_v
        Pi[6, 6] += var_v


@njit(**_JIT)
def update(x: np.ndarray, P: np.ndarray, par: np.ndarray, range_bearing: np.ndarray,
           detected: np.ndarray, pose: np.ndarray, localized: np.ndarray) -> None:
    """The update of every env on its measured part of z = (l, phi, xd, yd, theta):
    (l, phi) where detected, (xd, yd, theta) where localized; other envs keep (x, P).

    h reads the first 5 states only, and points 6, 7, 13, 14 (x +- L[:, 5 or 6]) differ from x
    in the velocity alone, so their h is point 0's: h runs on the 11 points of _H_POINTS, point
    0 weighted for 5. Point 0's residual dx is zero and the others' are +-L[:, k], so
    Pxz = w1 sum_k L[:, k] (dz(x + L[:, k]) - dz(x - L[:, k]))^T over k <= 4."""
    L = np.zeros((_N, _N))
    sig = np.empty((_N_SIGMA, _N))
    cos_yaw, sin_yaw, w = np.empty(_N_SIGMA), np.empty(_N_SIGMA), np.empty(_N_SIGMA)
    n_h = len(_H_POINTS)
    wz, cos_phi, sin_phi = np.empty(n_h), np.empty(n_h), np.empty(n_h)
    dz = np.empty((n_h, 5))  # residuals of the measured components, in z order
    y, noise = np.empty(5), np.empty(5)
    S, Ls, inv_diag = np.empty((5, 5)), np.zeros((5, 5)), np.empty(5)
    Pxz, W = np.empty((_N, 5)), np.empty((_N, 5))
    for i in range(x.shape[0]):
        det, loc = detected[i], localized[i]
        if not (det or loc):
            continue
        p, xi, Pi = par[i], x[i], P[i]
        lam = _julier_weights(p[_KAPPA], w)
        _sigma_points(xi, Pi, lam, L, sig, cos_yaw, sin_yaw)  # sigma 0 is x itself
        wz[:] = w[1]
        wz[0] = w[0] + 4.0 * w[1]

        # measurement model per point, predicted measurement (circular in the angles),
        # residuals dz and y = z - zp
        m = 0
        if det:
            mean_l = sum_sin = sum_cos = 0.0
            for q in range(n_h):
                k = _H_POINTS[q]
                ex, ey = sig[k, 0] - sig[k, 2], sig[k, 1] - sig[k, 3]
                dist = math.sqrt(ex * ex + ey * ey)
                ca, sa = (ex / dist, ey / dist) if dist > 0.0 else (1.0, 0.0)  # atan2(0, 0) = 0
                # bearing phi = atan2(ey, ex) - yaw, by its cosine and sine
                cos_phi[q] = ca * cos_yaw[k] + sa * sin_yaw[k]
                sin_phi[q] = sa * cos_yaw[k] - ca * sin_yaw[k]
                dz[q, 0] = dist
                mean_l += wz[q] * dist
                sum_sin += wz[q] * sin_phi[q]
                sum_cos += wz[q] * cos_phi[q]
            for q in range(n_h):
                dz[q, 0] -= mean_l
                # phi - mean phi, wrapped: the angle of phi's direction turned back by the mean
                dz[q, 1] = _small_angle(sin_phi[q] * sum_cos - cos_phi[q] * sum_sin,
                                        cos_phi[q] * sum_cos + sin_phi[q] * sum_sin)
            y[0] = range_bearing[i, 0] - mean_l
            y[1] = _wrap(_wrap(range_bearing[i, 1]) - math.atan2(sum_sin, sum_cos))
            noise[0], noise[1] = p[_SIGMA_L]**2, p[_SIGMA_PHI]**2
            m = 2
        if loc:
            mean_x = mean_y = sum_sin = sum_cos = 0.0
            for q in range(n_h):
                k = _H_POINTS[q]
                mean_x += wz[q] * sig[k, 2]
                mean_y += wz[q] * sig[k, 3]
                sum_sin += wz[q] * sin_yaw[k]
                sum_cos += wz[q] * cos_yaw[k]
            mean_yaw = math.atan2(sum_sin, sum_cos)
            for q in range(n_h):
                k = _H_POINTS[q]
                dz[q, m] = sig[k, 2] - mean_x
                dz[q, m + 1] = sig[k, 3] - mean_y
                dz[q, m + 2] = _wrap(sig[k, _THETA] - mean_yaw)
            y[m] = pose[i, 0] - mean_x
            y[m + 1] = pose[i, 1] - mean_y
            y[m + 2] = _wrap(_wrap(pose[i, 2]) - mean_yaw)
            noise[m] = noise[m + 1] = p[_SIGMA_POS]**2
            noise[m + 2] = p[_SIGMA_YAW]**2
            m += 3

        # S = sum w dz dz^T + R, Pxz = sum w dx dz^T
        for a in range(m):
            for b in range(a + 1):
                acc = 0.0
                for q in range(n_h):
                    acc += wz[q] * dz[q, a] * dz[q, b]
                S[a, b] = acc
            S[a, a] += noise[a]
            for r in range(_N):
                acc = 0.0
                for k in range(min(r, _THETA) + 1):
                    acc += L[r, k] * (dz[1 + k, a] - dz[1 + _N_POSE + k, a])
                Pxz[r, a] = w[1] * acc
        # With S = Ls Ls^T (Cholesky) and W = Pxz Ls^-T, K = W Ls^-1, so K y = W (Ls^-1 y) and
        # K S K^T = W W^T: one forward substitution, and P stays symmetric by construction.
        for b in range(m):
            for a in range(b, m):
                acc = S[a, b]
                for k in range(b):
                    acc -= Ls[a, k] * Ls[b, k]
                if a == b:
                    Ls[b, b] = math.sqrt(acc)
                    inv_diag[b] = 1.0 / Ls[b, b]
                else:
                    Ls[a, b] = acc * inv_diag[b]
        for a in range(m):  # Ls W^T = Pxz^T and Ls t = y, over all rows at once
            for r in range(_N):
                acc = Pxz[r, a]
                for b in range(a):
                    acc -= Ls[a, b] * W[r, b]
                W[r, a] = acc * inv_diag[a]
            acc = y[a]
            for b in range(a):
                acc -= Ls[a, b] * y[b]
            y[a] = acc * inv_diag[a]
        for r in range(_N):
            acc = 0.0
            for a in range(m):
                acc += W[r, a] * y[a]
            xi[r] += acc
        xi[_THETA] = _wrap(xi[_THETA])
        for r in range(_N):
            for c in range(r + 1):
                acc = 0.0
                for a in range(m):
                    acc += W[r, a] * W[c, a]
                Pi[r, c] -= acc
                Pi[c, r] = Pi[r, c]
