import numpy as np
import pytest

from mpc_checks import SUBJECTS
from mpc_baseline.identification import identification_profile, identify_alpha_beta


def synthetic(alpha: float, beta: float, seed: int):
    """80 Hz load cell and localisation-rate speed: force ramps through the walking range."""
    rng = np.random.default_rng(seed)
    t = np.arange(0.0, 20.0, 1 / 80)
    force = np.clip(2.0 * t, 0.0, 36.0) + 2.0 * np.sin(2 * np.pi * 0.3 * t)
    walking = force >= 8.0
    v = np.where(walking, np.maximum(0.0, alpha * force + beta), 0.0)
    return t, force + rng.normal(0, 0.5, t.size), v + rng.normal(0, 0.05, t.size)


@pytest.mark.parametrize("subject", ["H1", "H2"])
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_recovers_paper_subjects(subject, seed):
    alpha, beta = SUBJECTS[subject]
    a, b, res = identify_alpha_beta(*synthetic(alpha, beta, seed))
    assert abs(a - alpha) <= 0.1 * alpha
    assert abs(b - beta) <= 0.02
    assert 0 <= res < 0.05


def test_profile_accelerates_then_holds():
    t = np.linspace(0, 10, 101)
    v = identification_profile(t)
    assert v[0] == 0 and np.all(np.diff(v) >= 0)
    assert v[-1] == pytest.approx(0.7)
    np.testing.assert_allclose(v[:10], 0.2 * t[:10])  # uniform acceleration


def test_bad_inputs_raise():
    t, F, v = synthetic(*SUBJECTS["H1"], seed=0)
    with pytest.raises(ValueError, match="cutoff_hz"):
        identify_alpha_beta(t, F, v, cutoff_hz=100.0)
    with pytest.raises(ValueError, match="uniformly"):
        identify_alpha_beta(t ** 1.01, F, v)
    with pytest.raises(ValueError, match="walking samples"):
        identify_alpha_beta(t, np.full_like(F, 3.0), v)
    with pytest.raises(ValueError, match="negative"):
        identification_profile(-1.0)
