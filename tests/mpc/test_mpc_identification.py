"""The adaptive identification: the displacement fit recovers alpha, beta and the lag of data
the force-velocity law generates; the manoeuvre's force reference; inputs the fit refuses."""

from __future__ import annotations

import numpy as np
import pytest

from mpc_checks import SUBJECTS
from mpc_baseline.identification import fit_displacement, force_reference

DT = 0.05  # 20 Hz, the controller's log rate
Data = tuple[np.ndarray, np.ndarray, np.ndarray]


def walked(t: np.ndarray, force: np.ndarray, alpha: float, beta: float, lag: float) -> np.ndarray:
    """The law's walked distance: speed alpha F(t - lag) + beta (F before the log: its first
    value) integrated exactly over the piecewise-linear force."""
    k = round(lag / DT)
    felt = np.concatenate([np.full(k, force[0]), force[: len(force) - k]])
    speed = alpha * felt + beta
    return np.concatenate([[0.0], np.cumsum(0.5 * (speed[1:] + speed[:-1]) * DT)])


def noisy(t: np.ndarray, force: np.ndarray, distance: np.ndarray, seed: int, distance_sigma: float) -> Data:
    """The logged force with load-cell noise (0.3 N), the distance with estimator noise."""
    rng = np.random.default_rng(seed)
    return t, force + rng.normal(0, 0.3, t.size), distance + rng.normal(0, distance_sigma, t.size)


def manoeuvre(alpha: float, beta: float, seed: int, lag: float = 0.35) -> Data:
    """7 s of the manoeuvre's ramp (11 N at 2.5 N/s, held at 26 N from 6 s), 3 cm distance noise."""
    t = np.arange(0.0, 7.0, DT)
    force = np.clip(11.0 + 2.5 * t, 11.0, 26.0)
    return noisy(t, force, walked(t, force, alpha, beta, lag), seed, 0.03)


def exciting(alpha: float, beta: float, seed: int, lag: float) -> Data:
    """8 s of a swinging force (18 +- 6 N at 0.5 Hz on a 1 N/s ramp), which pins the lag down; 1 cm noise."""
    t = np.arange(0.0, 8.0, DT)
    force = 18.0 + 6.0 * np.sin(np.pi * t) + t
    return noisy(t, force, walked(t, force, alpha, beta, lag), seed, 0.01)


@pytest.mark.parametrize("subject", ["H1", "H2"])
@pytest.mark.parametrize("lag", [0.1, 0.25, 0.4])
def test_noise_free_manoeuvre_is_fit_exactly(subject: str, lag: float) -> None:
    """On the manoeuvre's own force reference and the law's exact distance, the search over
    0-0.6 s returns the true lag and alpha, beta to rounding, with no residual."""
    alpha, beta = SUBJECTS[subject]
    t = np.arange(0.0, 12.0, DT)
    force = force_reference(t, ramp_from=1.0)
    a, b, res, found = fit_displacement(t, force, 3.0 + walked(t, force, alpha, beta, lag), lags=(0.0, 0.6))
    assert found == pytest.approx(lag, abs=1e-9)
    assert a == pytest.approx(alpha, rel=1e-9) and b == pytest.approx(beta, abs=1e-9)
    assert res < 1e-9


@pytest.mark.parametrize("subject", ["H1", "H2"])
@pytest.mark.parametrize("lag", [0.1, 0.25, 0.4])
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_lag_search_recovers_the_law_from_noisy_data(subject: str, lag: float, seed: int) -> None:
    """With load-cell and position noise the search finds the lag to one sample, alpha to 8 %,
    beta to 0.025 m/s, and a residual of the distance noise (1 cm)."""
    alpha, beta = SUBJECTS[subject]
    a, b, res, found = fit_displacement(*exciting(alpha, beta, seed, lag), lags=(0.0, 0.6))
    assert abs(found - lag) <= DT + 1e-9
    assert abs(a / alpha - 1) < 0.08 and abs(b - beta) < 0.025
    assert 0.007 < res < 0.013


def test_the_returned_lag_has_the_smallest_residual_of_the_candidates() -> None:
    """The search returns the candidate (every sample from low to high) whose fit leaves the least
    residual, with that candidate's alpha and beta."""
    data = exciting(*SUBJECTS["H2"], seed=0, lag=0.25)
    best = fit_displacement(*data, lags=(0.0, 0.6))
    single = [fit_displacement(*data, lags=(k * DT, k * DT)) for k in range(13)]
    assert best[2] == min(fit[2] for fit in single)
    assert best == pytest.approx(min(single, key=lambda fit: fit[2]))
    assert sorted(fit[3] for fit in single) == pytest.approx(DT * np.arange(13))


@pytest.mark.parametrize("subject", ["H1", "H2"])
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_recovers_paper_subjects_at_the_nominal_lag(subject: str, seed: int) -> None:
    """The controller's setting (the nominal 0.35 s lag) on the manoeuvre's noisy ramp: alpha to
    10 %, beta to 0.02 m/s, and a residual of the 3 cm distance noise."""
    alpha, beta = SUBJECTS[subject]
    a, b, res, _ = fit_displacement(*manoeuvre(alpha, beta, seed), lags=(0.35, 0.35))
    assert abs(a - alpha) <= 0.1 * alpha
    assert abs(b - beta) <= 0.02
    assert 0.02 < res < 0.04


@pytest.mark.parametrize("subject", ["H1", "H2"])
def test_a_wrong_nominal_lag_shifts_beta_not_alpha(subject: str) -> None:
    """On a ramp a lag fixed 0.15 s too long moves the speed by alpha * F_rate * 0.15 s into beta;
    alpha stays (noise-free data, 2.5 N/s ramp, true lag 0.2 s)."""
    alpha, beta = SUBJECTS[subject]
    t = np.arange(0.0, 7.0, DT)
    force = 11.0 + 2.5 * t
    distance = walked(t, force, alpha, beta, 0.2)
    a, b, _, _ = fit_displacement(t, force, distance, lags=(0.35, 0.35))
    assert a == pytest.approx(alpha, rel=0.01)
    assert b - beta == pytest.approx(alpha * 2.5 * 0.15, rel=0.1)
    a, b, _, lag = fit_displacement(t, force, distance, lags=(0.0, 0.6))
    assert lag == pytest.approx(0.2) and a == pytest.approx(alpha, rel=1e-9) and b == pytest.approx(beta, abs=1e-9)


def test_force_reference_starts_then_ramps_and_holds() -> None:
    """0 -> F_start at F_start_rate, held; after ramp_from, F_start -> F_end at F_rate, held."""
    t = np.linspace(0, 10, 101)
    start = force_reference(t)
    assert start[0] == 0 and np.all(np.diff(start) >= 0) and start[-1] == pytest.approx(11.0)
    np.testing.assert_allclose(start[:13], 8.0 * t[:13])  # F_start_rate 8 N/s until 11 N at 1.375 s
    ramp = force_reference(t, ramp_from=2.0)
    assert ramp[0] == pytest.approx(11.0) and ramp[-1] == pytest.approx(27.0)
    np.testing.assert_allclose(ramp[30:60], 11.0 + 2.0 * (t[30:60] - 2.0))


def test_bad_inputs_raise() -> None:
    """Non-uniform or too short logs, a flat force, a bad lag range, mismatched shapes, NaN and
    negative times are refused with a ValueError naming the problem."""
    t, F, d = manoeuvre(*SUBJECTS["H1"], seed=0)
    fit_displacement(t[:20], F[:20], d[:20], (0.35, 0.35))  # 20 samples are enough
    with pytest.raises(ValueError, match="at least 20"):
        fit_displacement(t[:19], F[:19], d[:19], (0.35, 0.35))
    with pytest.raises(ValueError, match="uniformly"):
        fit_displacement(t ** 1.01, F, d, (0.35, 0.35))
    with pytest.raises(ValueError, match="strictly increasing"):
        fit_displacement(t[::-1], F, d, (0.35, 0.35))
    with pytest.raises(ValueError, match="force range"):
        fit_displacement(t, np.full_like(F, 12.0), d, (0.35, 0.35))
    with pytest.raises(ValueError, match="lags"):
        fit_displacement(t, F, d, (0.5, 0.2))
    with pytest.raises(ValueError, match="lags"):
        fit_displacement(t, F, d, (-0.1, 0.2))
    with pytest.raises(ValueError, match="shapes"):
        fit_displacement(t, F[:-1], d, (0.35, 0.35))
    with pytest.raises(ValueError, match="distance: contains NaN"):
        fit_displacement(t, F, np.where(t > 3.0, np.nan, d), (0.35, 0.35))
    with pytest.raises(ValueError, match="negative"):
        force_reference(-1.0)
