"""Adaptive identification of the force-velocity law v = alpha F + beta
(paper, Force-Based Human Motion Model 4).

The manoeuvre ramps the rope tension slowly through the walking range (`force_reference`)
once the person walks. The fit (`fit_displacement`) is on the law integrated: the distance the
person walked along the path against the impulse of the lagged force and time. The paper
low-passes and differentiates the positions instead; the estimated positions' noise and the
UKF's prior-built walking model then bias and scatter the speed (alpha 10-30 % off in the
simulator), while the integral form needs no differentiation.
"""

from __future__ import annotations

import numpy as np

from .params import IdentificationParams


def force_reference(t: np.ndarray | float, ramp_from: float | None = None,
                    params: IdentificationParams | None = None) -> np.ndarray:
    """Tension reference F_ref(t) of the manoeuvre: from 0 at F_start_rate up to F_start while the
    person starts walking; from ``ramp_from`` (s, once they walk steadily) at F_rate up to F_end."""
    p = params or IdentificationParams()
    t = np.asarray(t, dtype=float)
    if np.any(t < 0):
        raise ValueError("t: the manoeuvre starts at t = 0; negative times given")
    if ramp_from is None:
        return np.minimum(p.F_start_rate * t, p.F_start)
    return np.clip(p.F_start + p.F_rate * (t - ramp_from), p.F_start, p.F_end)


def _check_times(t: np.ndarray) -> float:
    dt = np.diff(t)
    if t.ndim != 1 or len(t) < 20 or np.any(dt <= 0) or np.ptp(dt) > 1e-6 * max(dt.mean(), 1e-12) + 1e-9:
        raise ValueError("t: need at least 20 strictly increasing, uniformly spaced samples (resample first)")
    return float(dt.mean())


def fit_displacement(t: np.ndarray, force: np.ndarray, distance: np.ndarray, lags: tuple[float, float],
                     params: IdentificationParams | None = None) -> tuple[float, float, float, float]:
    """Fit the walked distance d(t) = d0 + alpha int F(t' - lag) dt' + beta t (the force-velocity
    law integrated: no differentiation of noisy positions) over samples of steady walking;
    the lag in [lags[0], lags[1]] (s) of the smallest residual. Returns (alpha, beta, residual
    std (m), lag)."""
    p = params or IdentificationParams()
    t, force, distance = (np.asarray(a, dtype=float) for a in (t, force, distance))
    if force.shape != t.shape or distance.shape != t.shape:
        raise ValueError(f"t, force, distance: expected equal 1-D shapes, got {t.shape}, {force.shape}, {distance.shape}")
    for name, a in (("t", t), ("force", force), ("distance", distance)):
        if not np.all(np.isfinite(a)):
            raise ValueError(f"{name}: contains NaN or infinite values")
    dt = _check_times(t)
    if not 0 <= lags[0] <= lags[1]:
        raise ValueError(f"lags: expected 0 <= low <= high, got {lags}")
    best: tuple[float, float, float, float] | None = None
    for k in range(int(round(lags[0] / dt)), int(round(lags[1] / dt)) + 1):
        F = np.concatenate([np.full(k, force[0]), force[: len(force) - k]])  # F(t - lag)
        impulse = np.concatenate([[0.0], np.cumsum(0.5 * (F[1:] + F[:-1]) * dt)])
        A = np.column_stack([np.ones_like(t), impulse, t - t[0]])
        coef = np.linalg.lstsq(A, distance, rcond=None)[0]
        res = float(np.std(distance - A @ coef, ddof=3))
        alpha, beta = coef[1], coef[2]
        if best is None or res < best[2]:
            best = (float(alpha), float(beta), res, k * dt)
    if np.ptp(force) < 1.0:
        raise ValueError("force: too narrow a force range to fit (run the manoeuvre longer)")
    assert best is not None
    return best
