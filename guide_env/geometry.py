"""Plane geometry shared by the env, the baselines, the MPC and the deploy adapters (no PyBullet).

Angles: every angle in the project is wrapped here, to [-pi, pi) by ``wrap_angle`` (arrays and
floats) or ``wrap_float`` (a Python float, the same value without numpy's per-call overhead).
``wrap_trig`` is the atan2(sin, cos) form some callers used before this module; it is kept, not
merged into ``wrap_angle``, because the two round differently (by up to a few ulp) and the
simulator's behaviour is pinned bit for bit.

The robot: its footprint is two circles of radius ``RobotConfig.body_circle_radius`` centred
+-``body_circle_offset`` along the body axis (paper, Fig. 5b), and the traction device's fixed
point (the rope's anchor) is ``d_cf`` behind the base centre. These values are stated once, in
the env's robot config; a planner wanting a larger footprint adds a margin on top.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

# --- angles ------------------------------------------------------------------------------------


def wrap_angle(a: np.ndarray | float) -> np.ndarray | float:
    """Wrap angles to [-pi, pi) (numpy: floats give a numpy float64, arrays an array).

    Exactly +-pi gives -pi; by rounding an input just below -pi (the next float down) gives +pi.
    """
    return (np.asarray(a) + np.pi) % (2.0 * np.pi) - np.pi


def nearest_branch(a: np.ndarray | float, ref: np.ndarray | float) -> np.ndarray | float:
    """The angle equal to ``a`` modulo 2 pi within [-pi, pi) of ``ref`` (ref + the wrapped difference)."""
    return ref + (a - ref + np.pi) % (2.0 * np.pi) - np.pi


def wrap_float(a: float) -> float:
    """``wrap_angle`` for one Python float, bit-identical, without numpy's per-call overhead."""
    return (a + math.pi) % math.tau - math.pi


def wrap_trig(a: float) -> float:
    """``atan2(sin a, cos a)``: a wrap to [-pi, pi] through the trigonometric functions.

    It rounds differently from ``wrap_angle``: for about 6 % of the angles in [-3, 3] the two
    differ in the last bits (an ulp or two). Kept for the callers whose results were defined
    with it (the sensors' noisy bearing and yaw, the path follower's yaw error, the heading
    rate metric, the chase camera).
    """
    return math.atan2(math.sin(a), math.cos(a))


# --- the robot's footprint and the rope's anchor --------------------------------------------------


def fixed_point(x: float, y: float, yaw: float, d_cf: float) -> tuple[float, float]:
    """The traction device's fixed point (the rope's anchor), ``d_cf`` behind the base centre."""
    return x - d_cf * math.cos(yaw), y - d_cf * math.sin(yaw)


def base_from_fixed_point(fx: float, fy: float, yaw: float, d_cf: float) -> tuple[float, float]:
    """The base centre whose fixed point is (fx, fy) at heading ``yaw``: ``d_cf`` ahead of it."""
    return fx + d_cf * math.cos(yaw), fy + d_cf * math.sin(yaw)


def body_circles(x: float, y: float, yaw: float, offset: float) -> np.ndarray:
    """Centres (2, 2) of the two circles that cover the robot, [front, rear]: +-``offset``
    along the body axis from the base centre (x, y) (paper, Fig. 5b)."""
    e = np.array([math.cos(yaw), math.sin(yaw)])
    return np.array([[x, y]]) + np.array([[offset], [-offset]]) * e


def body_circles_batch(xy: np.ndarray, yaw: np.ndarray, offset: float) -> np.ndarray:
    """``body_circles`` for many poses: centres (..., 2, 2), [front, rear], of base centres
    ``xy`` (..., 2) with headings ``yaw`` (...). Uses numpy's cos/sin (which may round a
    scalar differently from ``math``'s by an ulp: use ``body_circles`` for one float pose)."""
    yaw = np.asarray(yaw)
    e = np.stack([np.cos(yaw), np.sin(yaw)], axis=-1)
    off = offset * e
    return np.stack([xy + off, xy - off], axis=-2)


# --- segments -------------------------------------------------------------------------------------


def point_segment_distance(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Distances (n,) of points ``p`` (n, 2) to the segment a-b (each (2,))."""
    ab = b - a
    t = np.clip((p - a) @ ab / max(float(ab @ ab), 1e-12), 0.0, 1.0)
    return np.linalg.norm(p - (a + t[:, None] * ab), axis=1)


def segment_projections(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """For points p (n, 2) and segments a-b (m, 2 each): the clamped fraction t (n, m) of each
    point's nearest point along each segment and the squared distance (n, m) to it."""
    ab = b - a
    den = np.maximum((ab * ab).sum(axis=1), 1e-18)
    t = np.clip(((p[:, None] - a) * ab).sum(axis=2) / den, 0.0, 1.0)
    return t, ((a + t[..., None] * ab - p[:, None]) ** 2).sum(axis=2)


def segment_samples(a: np.ndarray, b: np.ndarray, spacing: float) -> np.ndarray:
    """Points (n, 2) along the segment a-b, both ends included, at most ``spacing`` apart."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    d = b - a
    n = max(2, math.ceil(math.hypot(d[0], d[1]) / spacing) + 1)
    return a + (np.arange(n) / (n - 1))[:, None] * d


def segment_clearance(clearance: Callable[[np.ndarray], np.ndarray], a: np.ndarray, b: np.ndarray, spacing: float) -> float:
    """Least of ``clearance`` (a map's distance field, xy (n, 2) -> (n,)) over the segment a-b,
    sampled by ``segment_samples`` at most ``spacing`` apart."""
    return float(np.min(clearance(segment_samples(a, b, spacing))))
