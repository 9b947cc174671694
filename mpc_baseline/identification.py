"""Adaptive identification of the force-velocity law v = alpha F + beta
(paper, Force-Based Human Motion Model 4).

The robot drives a uniformly accelerated straight line with the force control
device disabled (`identification_profile`); the measured rope tension and the
human's measured speed along the rope are low-pass filtered (zero-phase
Butterworth) and fitted by least squares over the walking samples.
"""

from __future__ import annotations

import numpy as np
from scipy.signal import butter, filtfilt

from .params import IdentificationParams


def identification_profile(t: np.ndarray | float, params: IdentificationParams | None = None) -> np.ndarray:
    """Robot forward speed vx(t) of the manoeuvre: accelerate uniformly from 0, then hold."""
    p = params or IdentificationParams()
    t = np.asarray(t, dtype=float)
    if np.any(t < 0):
        raise ValueError("t: the manoeuvre starts at t = 0; negative times given")
    return np.minimum(p.accel * t, p.v_hold)


def identify_alpha_beta(
    t: np.ndarray,
    force: np.ndarray,
    velocity: np.ndarray,
    cutoff_hz: float | None = None,
    params: IdentificationParams | None = None,
) -> tuple[float, float, float]:
    """Fit v = alpha F + beta; returns (alpha, beta, residual_std).

    t: uniformly sampled times (s); force: rope tension (N); velocity: the
    human's speed along the rope (m/s). Samples count as walking when the
    filtered force is at least F_walk_min and the filtered speed at least
    v_walk_min (the selection is mostly on the regressor, so it does not bias
    the slope the way selecting on speed alone would).
    """
    p = params or IdentificationParams()
    cutoff = p.cutoff_hz if cutoff_hz is None else float(cutoff_hz)
    t = np.asarray(t, dtype=float)
    force = np.asarray(force, dtype=float)
    velocity = np.asarray(velocity, dtype=float)
    if t.ndim != 1 or force.shape != t.shape or velocity.shape != t.shape:
        raise ValueError(f"t, force, velocity: expected equal 1-D shapes, got {t.shape}, {force.shape}, {velocity.shape}")
    for name, a in (("t", t), ("force", force), ("velocity", velocity)):
        if not np.all(np.isfinite(a)):
            raise ValueError(f"{name}: contains NaN or infinite values")
    dt = np.diff(t)
    if len(t) < 20 or np.any(dt <= 0) or np.ptp(dt) > 1e-6 * max(dt.mean(), 1e-12) + 1e-9:
        raise ValueError("t: need at least 20 strictly increasing, uniformly spaced samples (resample first)")
    nyquist = 0.5 / dt.mean()
    if not 0 < cutoff < nyquist:
        raise ValueError(f"cutoff_hz: must lie in (0, {nyquist:.3g}) Hz for this sampling, got {cutoff}")

    b, a = butter(p.filter_order, cutoff / nyquist)
    F_f = filtfilt(b, a, force)
    v_f = filtfilt(b, a, velocity)
    walking = (F_f >= p.F_walk_min) & (v_f >= p.v_walk_min)
    if walking.sum() < 10 or np.ptp(F_f[walking]) < 1.0:
        raise ValueError("force, velocity: too few walking samples over too narrow a force range to fit (run the manoeuvre longer)")
    A = np.column_stack([F_f[walking], np.ones(int(walking.sum()))])
    (alpha, beta), *_ = np.linalg.lstsq(A, v_f[walking], rcond=None)
    residual = v_f[walking] - A @ np.array([alpha, beta])
    return float(alpha), float(beta), float(residual.std(ddof=2))
