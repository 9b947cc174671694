import numpy as np
import pytest

from mpc_checks import SUBJECTS
from mpc_baseline.identification import fit_displacement, force_reference


def synthetic(alpha: float, beta: float, seed: int, lag: float = 0.35):
    """20 Hz: the manoeuvre's force ramp (load-cell noise), the person reacting ``lag`` late,
    their walked distance with estimator noise."""
    rng = np.random.default_rng(seed)
    dt = 0.05
    t = np.arange(0.0, 7.0, dt)
    force = np.clip(11.0 + 2.5 * t, 11.0, 26.0)
    k = round(lag / dt)
    felt = np.concatenate([np.full(k, force[0]), force[:-k]])
    distance = np.cumsum((alpha * felt + beta) * dt)
    return t, force + rng.normal(0, 0.3, t.size), distance + rng.normal(0, 0.03, t.size)


@pytest.mark.parametrize("subject", ["H1", "H2"])
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_recovers_paper_subjects(subject, seed):
    alpha, beta = SUBJECTS[subject]
    a, b, res, lag = fit_displacement(*synthetic(alpha, beta, seed), lags=(0.35, 0.35))
    assert abs(a - alpha) <= 0.1 * alpha
    assert abs(b - beta) <= 0.02
    assert 0 <= res < 0.05 and lag == pytest.approx(0.35)


def test_lag_search_and_its_beta_trade_off():
    """A wrong nominal lag shifts beta by alpha * F_rate * error, not alpha."""
    alpha, beta = SUBJECTS["H2"]
    data = synthetic(alpha, beta, seed=0, lag=0.2)
    a, b, _, lag = fit_displacement(*data, lags=(0.35, 0.35))
    assert abs(a / alpha - 1) < 0.05 and abs(b - beta) < 0.02  # shift ~ alpha * 2.5 N/s * 0.15 s
    a, b, _, lag = fit_displacement(*data, lags=(0.0, 0.6))
    assert 0.0 <= lag <= 0.6 and abs(a / alpha - 1) < 0.05


def test_force_reference_starts_then_ramps_and_holds():
    t = np.linspace(0, 10, 101)
    start = force_reference(t)
    assert start[0] == 0 and np.all(np.diff(start) >= 0) and start[-1] == pytest.approx(11.0)
    ramp = force_reference(t, ramp_from=2.0)
    assert ramp[0] == pytest.approx(11.0) and ramp[-1] == pytest.approx(27.0)
    np.testing.assert_allclose(ramp[30:60], 11.0 + 2.0 * (t[30:60] - 2.0))


def test_bad_inputs_raise():
    t, F, d = synthetic(*SUBJECTS["H1"], seed=0)
    with pytest.raises(ValueError, match="uniformly"):
        fit_displacement(t ** 1.01, F, d, (0.35, 0.35))
    with pytest.raises(ValueError, match="force range"):
        fit_displacement(t, np.full_like(F, 12.0), d, (0.35, 0.35))
    with pytest.raises(ValueError, match="lags"):
        fit_displacement(t, F, d, (0.5, 0.2))
    with pytest.raises(ValueError, match="shapes"):
        fit_displacement(t, F[:-1], d, (0.35, 0.35))
    with pytest.raises(ValueError, match="negative"):
        force_reference(-1.0)
