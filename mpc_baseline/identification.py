"""Adaptive identification of the force-velocity law v = alpha F + beta
(paper, Force-Based Human Motion Model 4).

During the manoeuvre the reel is held and the robot's speed ramps the rope tension slowly
through the walking range (`force_reference`). The human's speed along the rope is taken
model-free from the estimated positions (`speed_along`: zero-phase low-pass, then central
differences; the UKF's own velocity leans on its prior alpha, beta). Force and speed are
low-pass filtered alike and fitted by least squares over the steady walking samples, with
the force shifted by the force-to-speed lag that fits best (`fit_with_lag`).
"""

from __future__ import annotations

import numpy as np
from scipy.signal import butter, filtfilt

from .params import IdentificationParams


def force_reference(t: np.ndarray | float, params: IdentificationParams | None = None) -> np.ndarray:
    """Tension reference F_ref(t) of the manoeuvre: F_start, ramped at F_rate up to F_end."""
    p = params or IdentificationParams()
    t = np.asarray(t, dtype=float)
    if np.any(t < 0):
        raise ValueError("t: the manoeuvre starts at t = 0; negative times given")
    return np.minimum(p.F_start + p.F_rate * t, p.F_end)


def _lowpass(x: np.ndarray, dt: float, p: IdentificationParams, cutoff_hz: float | None = None) -> np.ndarray:
    cutoff = p.cutoff_hz if cutoff_hz is None else float(cutoff_hz)
    nyquist = 0.5 / dt
    if not 0 < cutoff < nyquist:
        raise ValueError(f"cutoff_hz: must lie in (0, {nyquist:.3g}) Hz for this sampling, got {cutoff}")
    b, a = butter(p.filter_order, cutoff / nyquist)
    return filtfilt(b, a, x, axis=0)


def _check_times(t: np.ndarray) -> float:
    dt = np.diff(t)
    if t.ndim != 1 or len(t) < 20 or np.any(dt <= 0) or np.ptp(dt) > 1e-6 * max(dt.mean(), 1e-12) + 1e-9:
        raise ValueError("t: need at least 20 strictly increasing, uniformly spaced samples (resample first)")
    return float(dt.mean())


def speed_along(t: np.ndarray, positions: np.ndarray, directions: np.ndarray,
                params: IdentificationParams | None = None) -> np.ndarray:
    """Speed (m/s) of positions (n, 2) along the unit directions (n, 2): low-passed positions,
    central differences, projected."""
    p = params or IdentificationParams()
    t = np.asarray(t, dtype=float)
    positions, directions = np.asarray(positions, dtype=float), np.asarray(directions, dtype=float)
    if positions.shape != (len(t), 2) or directions.shape != (len(t), 2):
        raise ValueError(f"positions, directions: expected shape ({len(t)}, 2), got {positions.shape}, {directions.shape}")
    dt = _check_times(t)
    velocity = np.gradient(_lowpass(positions, dt, p), dt, axis=0)
    return np.sum(velocity * directions, axis=1)


def identify_alpha_beta(
    t: np.ndarray,
    force: np.ndarray,
    velocity: np.ndarray,
    cutoff_hz: float | None = None,
    params: IdentificationParams | None = None,
) -> tuple[float, float, float]:
    """Fit v = alpha F + beta; returns (alpha, beta, residual_std).

    t: uniformly sampled times (s); force: rope tension (N); velocity: the human's speed
    along the rope (m/s). Samples count as walking when the filtered force is at least
    F_walk_min and the filtered speed at least v_walk_min, from settle_time after the start
    of each walking stretch on (the person's start-up is not the steady law).
    """
    p = params or IdentificationParams()
    t = np.asarray(t, dtype=float)
    force = np.asarray(force, dtype=float)
    velocity = np.asarray(velocity, dtype=float)
    if t.ndim != 1 or force.shape != t.shape or velocity.shape != t.shape:
        raise ValueError(f"t, force, velocity: expected equal 1-D shapes, got {t.shape}, {force.shape}, {velocity.shape}")
    for name, a in (("t", t), ("force", force), ("velocity", velocity)):
        if not np.all(np.isfinite(a)):
            raise ValueError(f"{name}: contains NaN or infinite values")
    dt = _check_times(t)
    F_f, v_f = _lowpass(force, dt, p, cutoff_hz), _lowpass(velocity, dt, p, cutoff_hz)
    walking = (F_f >= p.F_walk_min) & (v_f >= p.v_walk_min)
    # samples since the current walking stretch began
    run = np.zeros(len(t), dtype=int)
    for k in range(len(t)):
        run[k] = run[k - 1] + 1 if walking[k] and k > 0 else int(walking[k])
    walking &= run * dt > p.settle_time
    if walking.sum() < 10 or np.ptp(F_f[walking]) < 1.0:
        raise ValueError("force, velocity: too few walking samples over too narrow a force range to fit (run the manoeuvre longer)")
    A = np.column_stack([F_f[walking], np.ones(int(walking.sum()))])
    (alpha, beta), *_ = np.linalg.lstsq(A, v_f[walking], rcond=None)
    residual = v_f[walking] - A @ np.array([alpha, beta])
    return float(alpha), float(beta), float(residual.std(ddof=2))


def fit_with_lag(t: np.ndarray, force: np.ndarray, velocity: np.ndarray, max_lag: float,
                 params: IdentificationParams | None = None) -> tuple[float, float, float, float]:
    """v(t) = alpha F(t - lag) + beta over lags 0..max_lag (the person reacts late: reaction
    time, felt-force filter, step): the lag of the smallest residual; (alpha, beta, residual, lag)."""
    t = np.asarray(t, dtype=float)
    dt = _check_times(t)
    best: tuple[float, float, float, float] | None = None
    for k in range(int(round(max_lag / dt)) + 1):
        try:
            a, b, res = identify_alpha_beta(t[k:], np.asarray(force)[: len(t) - k], np.asarray(velocity)[k:], params=params)
        except ValueError:
            continue
        if best is None or res < best[2]:
            best = (a, b, res, k * dt)
    if best is None:
        raise ValueError("force, velocity: too few walking samples at every lag to fit (run the manoeuvre longer)")
    return best
