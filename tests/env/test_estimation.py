"""Behaviour of the production UKF, BatchedHumanRobotUKF with a batch of one (the single env's
and the robot's filter), on a self-contained synthetic run: a human pulled behind a robot."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pytest
from scipy.stats import chi2
from ukf_reference import force_rule

from guide_env import ukf_kernels
from guide_env.batched_ukf import BatchedHumanRobotUKF
from guide_env.estimation import EstimatorParams
from guide_env.geometry import wrap_angle

DT = 0.05
K_ROPE, L0_ROPE = 200.0, 1.0  # N/m, m: elastic rope from the fixed point to the hand
OCCLUDED = (30.0, 31.0)  # s, no human detection
NO_LOCALIZATION = (30.4, 30.7)  # s, inside the occlusion: predict only
WARMUP = 5.0  # s, excluded from RMSE and NEES


class SingleEnvUKF:
    """BatchedHumanRobotUKF with N = 1 behind a single env's API: x0 (5,) or (7,), predict with
    u (3,) and a float force, update with (l, phi) and (xd, yd, theta) or None, outputs of one
    env. It only reshapes; the batched filter checks the arguments."""

    def __init__(self, params: EstimatorParams | None, x0: np.ndarray,
                 P0: np.ndarray | None = None, walking: bool = False) -> None:
        self._ukf = BatchedHumanRobotUKF(params, np.asarray(x0, dtype=float)[None], P0, walking)

    def reset(self, x0: np.ndarray, P0: np.ndarray | None = None, walking: bool = False) -> None:
        self._ukf.reset(None, np.asarray(x0, dtype=float)[None], P0, walking)

    def set_human_params(self, alpha: float, beta: float) -> None:
        self._ukf.set_human_params(alpha, beta)

    def predict(self, u_body: np.ndarray, force_magnitude: float) -> None:
        self._ukf.predict(np.asarray(u_body, dtype=float)[None],
                          np.asarray(force_magnitude, dtype=float).reshape(1))

    def update(self, range_bearing: tuple[float, float] | None,
               pose: tuple[float, float, float] | None) -> None:
        self._ukf.update(None if range_bearing is None else np.asarray(range_bearing, dtype=float)[None],
                         None if pose is None else np.asarray(pose, dtype=float)[None])

    @property
    def x(self) -> np.ndarray:
        return self._ukf.x[0]

    @property
    def P(self) -> np.ndarray:
        return self._ukf.P[0]

    @property
    def human_position(self) -> np.ndarray:
        return self._ukf.human_position[0]

    @property
    def human_velocity(self) -> np.ndarray:
        return self._ukf.human_velocity[0]

    @property
    def walking_by_force(self) -> bool:
        return bool(self._ukf.walking_by_force[0])

    @property
    def walking(self) -> bool:
        return bool(self._ukf.walking[0])


@dataclass
class Run:
    t: np.ndarray  # (K,)
    truth: np.ndarray  # (K, 7)
    est: np.ndarray  # (K, 7)
    cov: np.ndarray  # (K, 7, 7)
    detected: np.ndarray  # (K,) bool
    walking_true: np.ndarray  # (K,) bool, force rule or speed >= walking_speed
    walking_est: np.ndarray  # (K,) bool


def command(t: float, heading_turns: float) -> np.ndarray:
    """Robot body velocity: start at 2 s, S-turns, stops at 18-22 s and 36-39 s."""
    if t < 2.0 or 18.0 <= t < 22.0 or 36.0 <= t < 39.0:
        return np.zeros(3)
    return np.array([0.4, 0.0, heading_turns * np.cos(2.0 * np.pi * (t - 2.0) / 16.0)])


def simulate(seed: int, heading0: float = 0.0, duration: float = 45.0, realistic: bool = False,
             human_ab: tuple[float, float] = (0.019, 0.008),
             filter_ab: tuple[float, float] | None = None) -> Run:
    """Truth, sensors and filter in one loop.

    realistic=False: the human follows the filter's own stochastic model (the
    force rule on the felt force, Gauss-Markov velocity about alpha*F + beta),
    so NEES must be consistent. realistic=True: discrete steps at 1.8 Hz,
    0.3 s reaction delay, heading and step-length noise, no Gauss-Markov."""
    rng = np.random.default_rng(seed)
    p = EstimatorParams()
    alpha, beta = human_ab
    disc = np.array(p.discount_walking)
    n = int(round(duration / DT))

    # truth: robot at the origin, human behind the fixed point with a slack-ish rope (5 N)
    xd = np.array([0.0, 0.0, heading0])
    e0 = np.array([np.cos(heading0), np.sin(heading0)])
    xh = xd[:2] - (p.d_cf + L0_ROPE + 5.0 / K_ROPE) * e0
    vh = np.zeros(2)
    q, f_filt, f_sample, since = False, None, 0.0, 0.0
    q_hist: list[bool] = []  # for the reaction delay
    heading_err, gait_phase = 0.0, rng.uniform(0.0, 2.0 * np.pi)

    x0 = np.concatenate([xh + rng.normal(0.0, 0.1, 2), xd + rng.normal(0.0, [0.02, 0.02, 0.01])])
    ukf = SingleEnvUKF(p, x0)
    if filter_ab is not None:
        ukf.set_human_params(*filter_ab)

    def force_of(xh: np.ndarray, xd: np.ndarray) -> tuple[float, np.ndarray]:
        rope = xd[:2] - p.d_cf * np.array([np.cos(xd[2]), np.sin(xd[2])]) - xh
        d = float(np.hypot(*rope))
        return K_ROPE * max(0.0, d - L0_ROPE), rope / d

    out = {k: [] for k in ("t", "truth", "est", "cov", "det", "wt", "we")}
    f_meas = force_of(xh, xd)[0] + rng.normal(0.0, 0.3)
    for k in range(n):
        t = (k + 1) * DT
        u = command(k * DT, 0.35)
        force, e_f = force_of(xh, xd)
        # the human's force rule on the felt (low-pass) force, at the step period
        if f_filt is None:
            f_filt = f_sample = force
        else:
            f_filt += (1.0 - np.exp(-DT / p.force_tau)) * (force - f_filt)
            since += DT
            if since >= p.step_T - 1e-9:
                since -= p.step_T
                q = force_rule(q, f_filt, f_sample, p.F_th, p.delta_F, p.step_T)
                f_sample = f_filt
        q_hist.append(q)
        # robot: discounted command plus tracking noise
        c, s = np.cos(xd[2]), np.sin(xd[2])
        dv = (disc if q else np.ones(3)) * np.array([c * u[0] - s * u[1], s * u[0] + c * u[1], u[2]])
        xd_next = xd + dv * DT + rng.normal(0.0, np.array([p.q_robot_pos, p.q_robot_pos,
                                                           p.q_robot_yaw]) * np.sqrt(DT))
        xd_next[2] = wrap_angle(xd_next[2])
        # human
        if realistic:
            q_felt = q_hist[max(0, len(q_hist) - 1 - int(round(0.3 / DT)))]
            heading_err += -DT * heading_err + 0.1 * np.sqrt(2.0 * DT) * rng.normal()  # OU, 1 s
            gait = 1.0 + 0.3 * np.sin(2.0 * np.pi * 1.8 * k * DT + gait_phase)
            speed = q_felt * min(1.2, max(0.0, alpha * force + beta)) * gait
            ang = np.arctan2(e_f[1], e_f[0]) + heading_err
            target = speed * np.array([np.cos(ang), np.sin(ang)])
            xh_next = xh + vh * DT
            vh = target + np.exp(-DT / 0.2) * (vh - target)
        else:
            v_model = q * max(0.0, alpha * force + beta) * e_f
            a = np.exp(-DT / p.vel_tau)
            sigma_v = p.sigma_v_walk if q else p.sigma_v_stand
            xh_next = xh + vh * DT + rng.normal(0.0, p.q_human_pos * np.sqrt(DT), 2)
            vh = v_model + a * (vh - v_model) + rng.normal(0.0, sigma_v * np.sqrt(1 - a * a), 2)
        xh, xd = xh_next, xd_next

        # sensors
        rel = xh - xd[:2]
        l_true = float(np.hypot(*rel))
        detected = (rng.random() >= 0.02 and not OCCLUDED[0] <= t < OCCLUDED[1]
                    and 0.3 <= l_true <= 4.0)
        rb = None
        if detected:
            rb = (l_true + rng.normal(0.0, p.sigma_l),
                  float(wrap_angle(np.arctan2(rel[1], rel[0]) - xd[2] + rng.normal(0.0, p.sigma_phi))))
        pose = None
        if not NO_LOCALIZATION[0] <= t < NO_LOCALIZATION[1]:
            pose = tuple(xd + rng.normal(0.0, [p.sigma_pos, p.sigma_pos, p.sigma_yaw]))

        ukf.predict(u, f_meas)
        ukf.update(rb, pose)
        f_meas = force_of(xh, xd)[0] + rng.normal(0.0, 0.3)

        out["t"].append(t)
        out["truth"].append(np.concatenate([xh, xd, vh]))
        out["est"].append(ukf.x)
        out["cov"].append(ukf.P)
        out["det"].append(detected)
        out["wt"].append(q or bool(np.hypot(*vh) >= p.walking_speed))  # the flag's definition
        out["we"].append(ukf.walking)
    a = {k: np.array(v) for k, v in out.items()}
    return Run(a["t"], a["truth"], a["est"], a["cov"], a["det"], a["wt"], a["we"])


def human_errors(run: Run) -> np.ndarray:
    return (run.truth[:, 0:2] - run.est[:, 0:2])[run.t >= WARMUP]


def human_rmse(run: Run) -> float:
    return float(np.sqrt(np.mean(np.sum(human_errors(run) ** 2, axis=1))))


def human_nees(run: Run) -> np.ndarray:
    e = human_errors(run)
    cov = run.cov[run.t >= WARMUP][:, 0:2, 0:2]
    return np.einsum("ki,kij,kj->k", e, np.linalg.inv(cov), e)


@pytest.fixture(scope="module")
def matched_runs() -> list[Run]:
    return [simulate(seed) for seed in range(8)]


def test_run_has_stops_starts_and_force_range(matched_runs: list[Run]) -> None:
    """The scenario exercises what it claims: both states, dropouts, the occlusion."""
    run = matched_runs[0]
    changes = np.count_nonzero(np.diff(run.walking_true.astype(int)))
    assert changes >= 4  # start, two stops, two restarts
    assert not run.detected[(run.t >= OCCLUDED[0]) & (run.t < OCCLUDED[1])].any()
    assert 0.005 < 1.0 - run.detected.mean() < 0.06


def test_human_rmse_matched(matched_runs: list[Run]) -> None:
    rmse = [human_rmse(r) for r in matched_runs]
    assert max(rmse) <= 0.1, rmse


def test_nees_consistent_monte_carlo(matched_runs: list[Run]) -> None:
    """Bar-Shalom's Monte Carlo NEES test on the human position (2 dof).

    At each time the NEES averaged over the M independent runs is, for a
    consistent filter, chi2(2M)/M; it must lie in the two-sided 95% interval at
    about 95% of the times. Averaging over time as well would need independent
    errors across steps, which a 20 Hz filter does not have, so the band for the
    grand mean is the per-time one (conservative), not chi2(2MK)/(MK)."""
    nees = np.array([human_nees(r) for r in matched_runs])  # (M, K)
    m, dof = nees.shape[0], 2
    lo, hi = chi2.ppf([0.025, 0.975], dof * m) / m
    mean_over_runs = nees.mean(axis=0)
    inside = np.mean((mean_over_runs >= lo) & (mean_over_runs <= hi))
    assert inside >= 0.9, (inside, lo, hi)
    assert lo <= nees.mean() <= hi, nees.mean()


def test_walking_flag_tracks_truth(matched_runs: list[Run]) -> None:
    agree = np.mean([np.mean(r.walking_est == r.walking_true) for r in matched_runs])
    assert agree >= 0.9, agree


@pytest.mark.parametrize("filter_ab", [None, (0.024, 0.02)], ids=["default_ab", "identified_ab"])
def test_human_rmse_realistic_human(filter_ab: tuple[float, float] | None) -> None:
    """A human outside the filter's model: discrete steps, reaction delay, a
    force-velocity line the filter may not know. Its NEES has no exact
    distribution here; the check is only that it is not grossly overconfident."""
    for seed in range(2):
        run = simulate(100 + seed, realistic=True, human_ab=(0.024, 0.02), filter_ab=filter_ab)
        assert human_rmse(run) <= 0.1
        assert np.mean(human_nees(run)) <= chi2.ppf(0.95, 2)


def test_heading_west_crosses_pi() -> None:
    """theta oscillates about pi and phi (human behind) sits at +-pi: the wraps must not matter."""
    run = simulate(7, heading0=np.pi)
    theta = run.truth[:, 4]
    assert np.any(theta > 0.0) and np.any(theta < 0.0)  # crossed +-pi
    assert human_rmse(run) <= 0.1
    yaw_err = wrap_angle(run.est[:, 4] - theta)
    assert np.max(np.abs(yaw_err)) < 0.05
    assert np.all(np.abs(run.est[:, 4]) <= np.pi)
    assert np.mean(human_nees(run)) < 4.0


def test_bearing_residual_wraps() -> None:
    """A detection at phi = -pi + eps of a human predicted at phi = pi - eps moves the estimate by
    about 2 eps, not 2 pi."""
    ukf = SingleEnvUKF(None, np.array([-1.5, 0.0, 0.0, 0.0, 0.0]))
    before = ukf.human_position
    ukf.update((1.5, -np.pi + 0.01), (0.0, 0.0, 0.0))
    assert np.linalg.norm(ukf.human_position - before) < 0.05
    assert ukf.human_position[1] < before[1]  # moved toward -y (phi = -pi + 0.01 is below the x-axis)


def test_predict_only_grows_covariance(matched_runs: list[Run]) -> None:
    run = matched_runs[0]
    occl = (run.t >= OCCLUDED[0]) & (run.t < OCCLUDED[1])
    trace = np.trace(run.cov[:, 0:2, 0:2], axis1=1, axis2=2)
    assert np.all(np.diff(trace[occl]) > 0.0)  # no detection: human uncertainty only grows
    i_end = np.flatnonzero(occl)[-1]
    assert trace[i_end] > 3.0 * trace[np.flatnonzero(occl)[0] - 1]
    assert trace[i_end + 3] < 0.5 * trace[i_end]  # and shrinks once the human is seen again
    blind = (run.t >= NO_LOCALIZATION[0]) & (run.t < NO_LOCALIZATION[1])
    robot_trace = np.trace(run.cov[:, 2:4, 2:4], axis1=1, axis2=2)
    assert np.all(np.diff(robot_trace[blind]) > 0.0)  # nothing at all: predict only


def test_deterministic() -> None:
    a, b = simulate(3, duration=10.0), simulate(3, duration=10.0)
    assert np.array_equal(a.est, b.est) and np.array_equal(a.cov, b.cov)


def test_state_and_flags() -> None:
    ukf = SingleEnvUKF(None, np.array([-1.5, 0.0, 0.0, 0.0, 0.0]))
    assert not ukf.walking and not ukf.walking_by_force
    for _ in range(8):  # a force step well above F_th: the rule says walk
        ukf.predict(np.array([0.4, 0.0, 0.0]), 20.0)
    assert ukf.walking_by_force and ukf.walking
    assert ukf.human_velocity[0] > 0.0  # pulled toward +x
    assert ukf.x.shape == (7,) and ukf.P.shape == (7, 7)


def test_set_human_params_is_the_identified_model() -> None:
    """set_human_params(0.03, 0.0) gives the filter built with alpha = 0.03, beta = 0."""
    x0 = np.array([-1.5, 0.0, 0.0, 0.0, 0.0])
    default, identified = SingleEnvUKF(None, x0), SingleEnvUKF(None, x0)
    built = SingleEnvUKF(EstimatorParams(alpha=0.03, beta=0.0), x0)
    identified.set_human_params(0.03, 0.0)
    for _ in range(8):
        for f in (default, identified, built):
            f.predict(np.array([0.4, 0.0, 0.0]), 20.0)
    np.testing.assert_array_equal(identified.x, built.x)
    np.testing.assert_array_equal(identified.P, built.P)
    assert identified.human_velocity[0] != default.human_velocity[0]


@pytest.mark.parametrize("rule", [force_rule, ukf_kernels._force_rule],
                         ids=["reference_drives_the_simulated_human", "kernels"])
def test_force_rule_matches_paper(rule) -> None:
    kw = dict(F_th=8.0, delta_F=15.0, step_T=0.2)
    assert rule(False, 6.0, 2.0, **kw)  # fast rise starts walking
    assert not rule(False, 3.0, 2.0, **kw)
    assert rule(False, 10.0, 9.0, **kw)  # above threshold
    assert not rule(True, 10.0, 14.0, **kw)  # fast drop stops
    assert not rule(True, 7.5, 7.0, **kw)  # below threshold
    assert rule(True, 19.0, 20.0, **kw)


@pytest.mark.parametrize("call", [
    lambda f: f.predict(np.array([np.nan, 0.0, 0.0]), 10.0),
    lambda f: f.predict(np.zeros(2), 10.0),
    lambda f: f.predict(np.zeros(3), np.inf),
    lambda f: f.update((0.0, np.pi), None),
    lambda f: f.update(None, (0.0, 0.0)),
    lambda f: f.reset(np.zeros(4)),
])
def test_bad_input_raises(call) -> None:
    with pytest.raises(ValueError):
        call(SingleEnvUKF(None, np.array([-1.5, 0.0, 0.0, 0.0, 0.0])))


def test_bad_params_raise() -> None:
    with pytest.raises(ValueError, match="sigma_l"):
        EstimatorParams(sigma_l=0.0)
    with pytest.raises(ValueError, match="x0"):
        SingleEnvUKF(None, [0.0, 0.0, np.nan, 0.0, 0.0])
    with pytest.raises(ValueError, match="P0"):
        SingleEnvUKF(None, np.zeros(5), P0=-np.eye(7))
