"""BatchedHumanRobotUKF against K independent HumanRobotUKF filters on the same inputs.

HumanRobotUKF is the single filter written for reading (tests/env/ukf_reference.py); it is
checked here against filterpy's Julier points, and the batched kernels against it."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import pytest
from ukf_reference import HumanRobotUKF, force_rule

from guide_env.batched_ukf import BatchedHumanRobotUKF
from guide_env.estimation import EstimatorParams
from guide_env.geometry import wrap_angle

STEPS = 200
K_ROPE, L0_ROPE = 200.0, 1.0  # N/m, m: elastic rope from the fixed point to the hand
TOL = 1e-9  # x absolute (m, rad, m/s); P relative to sqrt(P_ii P_jj)
SET_PARAMS_AT, RESET_AT = 60, 100  # steps of the mid-run set_human_params and reset
BLACKOUT = (120, 124)  # steps where no env measures anything


def env_params(k: int) -> EstimatorParams:
    """Different parameters per env, among them kappa (the weights), force_tau = 0 and dt."""
    return EstimatorParams(
        dt=0.04 if k == 5 else 0.05, d_cf=0.3 + 0.02 * k, alpha=0.015 + 0.002 * k,
        beta=0.004 * (k % 3), sigma_l=0.04 + 0.005 * k, sigma_phi=0.02 + 0.004 * k,
        F_th=6.0 + k, delta_F=12.0 + k, step_T=0.15 + 0.02 * k, force_tau=0.0 if k == 3 else 0.1,
        discount_walking=(0.85, 0.9, 0.95) if k % 2 else (1.0, 1.0, 1.0), vel_tau=0.4 + 0.05 * k,
        walking_speed=0.08 + 0.01 * k, kappa=(1.0, 2.0, 0.5)[k % 3])


@dataclass
class Inputs:
    """Per-step inputs for K envs; rows without a measurement hold NaN."""

    x0: np.ndarray  # (K, 5)
    u: np.ndarray  # (T, K, 3)
    force: np.ndarray  # (T, K)
    range_bearing: np.ndarray  # (T, K, 2)
    detected: np.ndarray  # (T, K) bool
    pose: np.ndarray  # (T, K, 3)
    localized: np.ndarray  # (T, K) bool


def make_inputs(params: list[EstimatorParams], seed: int) -> Inputs:
    """A human pulled on an elastic rope behind a robot driving S-turns with two stops per env
    (so the force rule switches both ways), detections dropping out 20% of the time and in an
    env-specific occlusion, localization missing 10%. Envs 0 and 1 head west across +-pi."""
    rng = np.random.default_rng(seed)
    k_envs = len(params)
    out = {name: [] for name in ("u", "force", "rb", "det", "pose", "loc")}
    x0 = np.empty((k_envs, 5))
    for k, p in enumerate(params):
        heading = (3.1, -3.1)[k] if k < 2 else rng.uniform(-np.pi, np.pi)
        xd = np.array([rng.uniform(-2, 2), rng.uniform(-2, 2), heading])
        e = np.array([np.cos(heading), np.sin(heading)])
        xh = xd[:2] - (p.d_cf + L0_ROPE + 3.0 / K_ROPE) * e
        x0[k] = np.concatenate([xh + rng.normal(0.0, 0.1, 2), xd + rng.normal(0.0, 0.01, 3)])
        q, f_filt, f_sample, since = False, None, 0.0, 0.0
        stops = [(40 + 7 * k, 75 + 7 * k), (140 + 3 * k, 165 + 3 * k)]
        occluded = (80 + 5 * k, 95 + 5 * k)
        rows: dict[str, list] = {name: [] for name in out}
        for t in range(STEPS):
            stopped = any(a <= t < b for a, b in stops)
            u = np.zeros(3) if stopped else np.array(
                [0.4 + 0.05 * k, 0.02 * np.sin(0.1 * t), 0.4 * np.cos(2 * np.pi * t * p.dt / (6 + k))])
            c, s = np.cos(xd[2]), np.sin(xd[2])
            xd = xd + np.array([c * u[0] - s * u[1], s * u[0] + c * u[1], u[2]]) * p.dt
            xd[2] = wrap_angle(xd[2])
            rope = xd[:2] - p.d_cf * np.array([np.cos(xd[2]), np.sin(xd[2])]) - xh
            dist = float(np.hypot(*rope))
            force = K_ROPE * max(0.0, dist - L0_ROPE)
            if f_filt is None:
                f_filt = f_sample = force
            else:
                f_filt += (1.0 - np.exp(-p.dt / 0.1)) * (force - f_filt)
                since += p.dt
                if since >= p.step_T - 1e-9:
                    since -= p.step_T
                    q = force_rule(q, f_filt, f_sample, p.F_th, p.delta_F, p.step_T)
                    f_sample = f_filt
            xh = xh + q * (0.02 * force + 0.01) * rope / dist * p.dt + rng.normal(0.0, 0.005, 2)
            rel = xh - xd[:2]
            det = rng.random() >= 0.2 and not occluded[0] <= t < occluded[1]
            rb = (np.array([np.hypot(*rel) + rng.normal(0.0, p.sigma_l),
                            wrap_angle(np.arctan2(rel[1], rel[0]) - xd[2] + rng.normal(0.0, p.sigma_phi))])
                  if det else np.full(2, np.nan))
            loc = rng.random() >= 0.1
            pose = xd + rng.normal(0.0, [p.sigma_pos, p.sigma_pos, p.sigma_yaw]) if loc else np.full(3, np.nan)
            if BLACKOUT[0] <= t < BLACKOUT[1]:
                det = loc = False
            for name, value in (("u", u), ("force", force + rng.normal(0.0, 0.5)), ("rb", rb),
                                ("det", det), ("pose", pose), ("loc", loc)):
                rows[name].append(value)
        for name, values in rows.items():
            out[name].append(values)
    a = {name: np.swapaxes(np.array(v), 0, 1) for name, v in out.items()}  # (T, K, ...)
    return Inputs(x0, a["u"], a["force"], a["rb"], a["det"].astype(bool), a["pose"],
                  a["loc"].astype(bool))


def deviation(batch: BatchedHumanRobotUKF, singles: list[HumanRobotUKF]) -> tuple[float, float]:
    """(max |dx| with the yaw wrapped, max |dP_ij| / sqrt(P_ii P_jj)) over the envs."""
    x = np.array([f.x for f in singles])
    P = np.array([f.P for f in singles])
    dx = batch.x - x
    dx[:, 4] = wrap_angle(dx[:, 4])
    sd = np.sqrt(np.diagonal(P, axis1=1, axis2=2))
    dP = np.abs(batch.P - P) / (sd[:, :, None] * sd[:, None, :])
    return float(np.max(np.abs(dx))), float(np.max(dP))


def run_both(inputs: Inputs, check: Callable[[str, int], None], batch: BatchedHumanRobotUKF,
             singles: list[HumanRobotUKF]) -> None:
    """Feed the same inputs to both; check(phase, step) after each predict and update. Two envs
    (the only one in a batch of one) get new alpha, beta and are reset mid-run."""
    rng = np.random.default_rng(1)
    n = len(singles)
    set_envs, reset_envs = (np.array([1, 4]), np.array([2, 6])) if n > 6 else (np.zeros(1, int),) * 2
    for t in range(STEPS):
        if t == SET_PARAMS_AT:
            ab = np.array([[0.03, 0.02], [0.01, 0.0]])[: set_envs.size]
            batch.set_human_params(ab[:, 0], ab[:, 1], envs=set_envs)
            for (a, b), k in zip(ab, set_envs):
                singles[k].set_human_params(a, b)
        if t == RESET_AT:
            m = reset_envs.size
            x0 = np.column_stack([inputs.x0[reset_envs] + rng.normal(0.0, 0.05, (m, 5)),
                                  rng.normal(0.0, 0.1, (m, 2))])
            P0 = np.diag([0.05, 0.05, 1e-3, 1e-3, 1e-3, 0.02, 0.02]) ** 2
            walk = np.array([True, False])[:m]
            batch.reset(np.isin(np.arange(n), reset_envs), x0, P0, walking=walk)
            for row, k in enumerate(reset_envs):
                singles[k].reset(x0[row], P0, walk[row])
        batch.predict(inputs.u[t], inputs.force[t])
        for k, f in enumerate(singles):
            f.predict(inputs.u[t, k], inputs.force[t, k])
        check("predict", t)
        det, loc = inputs.detected[t], inputs.localized[t]
        # all-or-nothing steps use the None forms of the arguments
        batch.update(None if not det.any() else inputs.range_bearing[t],
                     None if not loc.any() else inputs.pose[t],
                     detected=None if det.all() or not det.any() else det,
                     localized=None if loc.all() or not loc.any() else loc)
        for k, f in enumerate(singles):
            f.update(inputs.range_bearing[t, k] if det[k] else None,
                     inputs.pose[t, k] if loc[k] else None)
        check("update", t)


def compare(k_envs: int, seed: int) -> dict[str, float]:
    params = [env_params(k) for k in range(k_envs)]
    inputs = make_inputs(params, seed)
    walking0 = np.arange(k_envs) % 4 == 1
    singles = [HumanRobotUKF(p, x0, walking=w) for p, x0, w in zip(params, inputs.x0, walking0)]
    batch = BatchedHumanRobotUKF(params, inputs.x0, walking=walking0)
    worst = {"x": 0.0, "P": 0.0}

    def check(phase: str, t: int) -> None:
        dx, dP = deviation(batch, singles)
        worst["x"], worst["P"] = max(worst["x"], dx), max(worst["P"], dP)
        assert dx <= TOL and dP <= TOL, (phase, t, dx, dP)
        assert np.array_equal(batch.walking, [f.walking for f in singles]), (phase, t)
        assert np.array_equal(batch.walking_by_force, [f.walking_by_force for f in singles]), (phase, t)

    run_both(inputs, check, batch, singles)
    x = batch.x
    np.testing.assert_array_equal(batch.human_position, x[:, 0:2])
    np.testing.assert_array_equal(batch.robot_pose, x[:, 2:5])
    np.testing.assert_array_equal(batch.human_velocity, x[:, 5:7])
    np.testing.assert_array_equal(batch.position_cov_human, batch.P[:, 0:2, 0:2])
    return worst


def test_inputs_exercise_the_filter() -> None:
    """The scenario has what the comparison claims: both force-rule transitions, yaw crossing
    +-pi, mixed detection masks and a step with no measurement anywhere."""
    params = [env_params(k) for k in range(8)]
    inputs = make_inputs(params, seed=0)
    walking: list[np.ndarray] = []
    singles = [HumanRobotUKF(p, x0) for p, x0 in zip(params, inputs.x0)]
    for t in range(STEPS):
        for k, f in enumerate(singles):
            f.predict(inputs.u[t, k], inputs.force[t, k])
        walking.append([f.walking_by_force for f in singles])
    changes = np.abs(np.diff(np.array(walking, dtype=int), axis=0)).sum(axis=0)
    assert np.all(changes >= 2)  # starts and stops in every env
    mixed = inputs.detected.any(axis=1) & ~inputs.detected.all(axis=1)
    assert mixed.sum() > STEPS // 2
    assert not inputs.detected[BLACKOUT[0]].any() and not inputs.localized[BLACKOUT[0]].any()
    yaw0 = inputs.pose[:, 0, 2][inputs.localized[:, 0]]
    assert np.any(yaw0 > 3.0) and np.any(yaw0 < -3.0)


def test_reference_sigma_points_follow_filterpy() -> None:
    """The reference's hand-drawn sigma points are filterpy's Julier points (yaw near pi, so the
    wrap matters)."""
    from filterpy.kalman import JulierSigmaPoints

    ukf = HumanRobotUKF(None, np.array([-1.5, 0.2, 0.1, -0.1, np.pi - 0.01, 0.3, 0.0]))
    for _ in range(3):
        ukf.predict(np.array([0.4, 0.0, 0.2]), 20.0)

    def subtract(a: np.ndarray, b: np.ndarray) -> np.ndarray:
        d = np.subtract(a, b)
        d[4] = wrap_angle(d[4])
        return d

    ref = JulierSigmaPoints(7, kappa=ukf.params.kappa, subtract=subtract).sigma_points(ukf.x, ukf.P)
    np.testing.assert_allclose(ukf._sigma_points(), ref, rtol=0.0, atol=1e-12)


@pytest.mark.parametrize("seed", [0, 1])
def test_matches_single_filters(seed: int) -> None:
    worst = compare(8, seed)
    assert worst["x"] <= TOL and worst["P"] <= TOL, worst


def test_batch_of_one_equals_single() -> None:
    worst = compare(1, seed=2)
    assert worst["x"] <= TOL and worst["P"] <= TOL, worst


def test_masked_rows_are_ignored() -> None:
    """Rows the masks leave out may hold anything; envs with nothing keep (x, P) exactly."""
    x0 = np.array([[-1.5, 0.0, 0.0, 0.0, 0.0], [-1.4, 0.1, 0.0, 0.0, np.pi - 0.01]])
    batch = BatchedHumanRobotUKF(None, x0)
    single = HumanRobotUKF(None, x0[0])
    batch.predict(np.array([[0.4, 0.0, 0.1]] * 2), np.array([12.0, 12.0]))
    single.predict(np.array([0.4, 0.0, 0.1]), 12.0)
    x1, P1 = batch.x[1], batch.P[1]
    batch.update(np.array([[1.5, np.pi - 0.02], [np.nan, np.inf]]),
                 np.array([[0.02, 0.0, 0.005], [-1.0, np.nan, 0.0]]),
                 detected=np.array([True, False]), localized=np.array([True, False]))
    single.update((1.5, np.pi - 0.02), (0.02, 0.0, 0.005))
    np.testing.assert_allclose(batch.x[0], single.x, rtol=0.0, atol=TOL)
    assert np.array_equal(batch.x[1], x1) and np.array_equal(batch.P[1], P1)


def test_default_P0_matches_single() -> None:
    params = [env_params(k) for k in range(3)]
    batch = BatchedHumanRobotUKF(params, np.zeros((3, 7)))
    expected = [HumanRobotUKF(p, np.zeros(7)).default_P0() for p in params]
    np.testing.assert_array_equal(batch.default_P0(), expected)
    np.testing.assert_array_equal(batch.P, expected)


def _filter(n: int = 3) -> BatchedHumanRobotUKF:
    return BatchedHumanRobotUKF(None, np.tile([-1.5, 0.0, 0.0, 0.0, 0.0], (n, 1)))


@pytest.mark.parametrize("name, call", [
    ("x0", lambda: BatchedHumanRobotUKF(None, np.zeros(5))),
    ("x0", lambda: _filter().reset(None, np.zeros((3, 4)))),
    ("x0", lambda: _filter().reset([0, 2], np.zeros((3, 5)))),
    ("P0", lambda: _filter().reset(None, np.zeros((3, 5)), P0=np.eye(6))),
    ("P0", lambda: _filter().reset(None, np.zeros((3, 5)), P0=np.zeros((2, 7, 7)))),
    ("P0", lambda: _filter().reset(None, np.zeros((3, 5)), P0=-np.eye(7))),
    ("walking", lambda: _filter().reset(None, np.zeros((3, 5)), walking=[True, False])),
    ("envs", lambda: _filter().reset([0, 3], np.zeros((2, 5)))),
    ("envs", lambda: _filter().reset([1, 1], np.zeros((2, 5)))),
    ("envs", lambda: _filter().reset(np.array([True, False]), np.zeros((1, 5)))),
    ("params", lambda: BatchedHumanRobotUKF([EstimatorParams()] * 2, np.zeros((3, 5)))),
    ("u_body", lambda: _filter().predict(np.zeros((3, 2)), np.zeros(3))),
    ("u_body", lambda: _filter().predict(np.zeros(3), np.zeros(3))),
    ("u_body", lambda: _filter().predict(np.full((3, 3), np.nan), np.zeros(3))),
    ("force_magnitude", lambda: _filter().predict(np.zeros((3, 3)), np.zeros(4))),
    ("force_magnitude", lambda: _filter().predict(np.zeros((3, 3)), 10.0)),
    ("dt", lambda: _filter().predict(np.zeros((3, 3)), np.zeros(3), dt=np.full(2, 0.05))),
    ("dt", lambda: _filter().predict(np.zeros((3, 3)), np.zeros(3), dt=0.0)),
    ("range_bearing", lambda: _filter().update(np.ones((3, 3)), None)),
    ("range_bearing", lambda: _filter().update(np.ones(2), None)),
    ("range_bearing", lambda: _filter().update(np.zeros((3, 2)), None)),  # l = 0
    ("detected", lambda: _filter().update(np.ones((3, 2)), None, detected=np.ones(2, bool))),
    ("detected", lambda: _filter().update(np.ones((3, 2)), None, detected=np.ones(3))),
    ("detected", lambda: _filter().update(None, np.zeros((3, 3)), detected=np.ones(3, bool))),
    ("pose", lambda: _filter().update(None, np.zeros((3, 2)))),
    ("localized", lambda: _filter().update(None, np.zeros((3, 3)), localized=np.ones(4, bool))),
    ("alpha", lambda: _filter().set_human_params(np.zeros(2), 0.0)),
    ("beta", lambda: _filter().set_human_params(0.02, np.nan)),
])
def test_bad_input_raises_naming_argument(name: str, call: Callable[[], None]) -> None:
    with pytest.raises(ValueError, match=name):
        call()
