"""guide_env.geometry: the one angle wrap, the robot's circles and fixed point, segment distances;
and no angle wrapped anywhere else in the source tree."""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np
import pytest

from guide_env import geometry as G

ROOT = Path(__file__).resolve().parents[2]
SCANNED = ("guide_env", "agents", "mpc_baseline", "deploy")
INLINE_WRAP = re.compile(
    r"atan2\(\s*(math|np|numpy)\.sin\("  # atan2(sin a, cos a)
    r"|%\s*\(?\s*2(\.0)?\s*\*\s*(math|np|numpy)\.pi"  # (a + pi) % (2 pi) - pi
    r"|%\s*(math|np|numpy)\.tau"
    r"|(math|np|numpy)\.(mod|fmod|remainder)\("  # np.mod(a + pi, 2 pi) and friends
)


def test_wrap_angle_range_and_idempotence() -> None:
    a = np.random.default_rng(0).uniform(-50.0, 50.0, 100_000)
    w = G.wrap_angle(a)
    assert w.min() >= -math.pi and w.max() < math.pi
    np.testing.assert_allclose(np.cos(w), np.cos(a), atol=1e-12)
    np.testing.assert_allclose(np.sin(w), np.sin(a), atol=1e-12)
    np.testing.assert_allclose(G.wrap_angle(w), w, rtol=0.0, atol=1e-15)
    assert G.wrap_angle(math.pi) == -math.pi and G.wrap_angle(-math.pi) == -math.pi
    assert G.wrap_angle(3 * math.pi / 2) == pytest.approx(-math.pi / 2)
    assert G.wrap_angle(-3 * math.pi / 2) == pytest.approx(math.pi / 2)
    assert G.wrap_angle(0.0) == 0.0


def test_wrap_angle_keeps_its_floating_point_results() -> None:
    """The formula guide_env.estimation wrapped with before this module, bit for bit; the float
    wrap and the array wrap agree bit for bit."""
    a = np.random.default_rng(1).uniform(-20.0, 20.0, 2_000)
    old = (np.asarray(a) + np.pi) % (2.0 * np.pi) - np.pi
    assert np.array_equal(G.wrap_angle(a), old)
    assert all(G.wrap_float(float(x)) == float(w) for x, w in zip(a, old))
    assert isinstance(G.wrap_float(1.0), float)
    assert isinstance(G.wrap_angle(1.0), np.floating)


def test_wrap_trig_is_the_atan2_form() -> None:
    for a in np.random.default_rng(2).uniform(-20.0, 20.0, 500):
        assert G.wrap_trig(float(a)) == math.atan2(math.sin(a), math.cos(a))
        assert G.wrap_trig(float(a)) == pytest.approx(float(G.wrap_angle(a)), abs=1e-14)


def test_fixed_point_and_base_centre_by_hand() -> None:
    assert G.fixed_point(1.0, 2.0, 0.0, 0.35) == (1.0 - 0.35, 2.0)
    fx, fy = G.fixed_point(1.0, 2.0, math.pi / 2, 0.35)
    assert fx == pytest.approx(1.0, abs=1e-15) and fy == pytest.approx(1.65)
    fx, fy = G.fixed_point(0.0, 0.0, math.pi, 0.5)
    assert (fx, fy) == pytest.approx((0.5, 0.0), abs=1e-15)
    for yaw in (0.3, -2.0, 3.1):
        x, y = G.base_from_fixed_point(*G.fixed_point(0.4, -1.2, yaw, 0.35), yaw, 0.35)
        assert (x, y) == pytest.approx((0.4, -1.2), abs=1e-15)
    # bit for bit the expression robot.py and the MPC controller used
    x, y, yaw, d = 3.7, -0.2, 1.234, 0.35
    assert G.fixed_point(x, y, yaw, d) == (x - d * math.cos(yaw), y - d * math.sin(yaw))


def test_body_circles_by_hand() -> None:
    c = G.body_circles(1.0, 2.0, 0.0, 0.18)
    assert c.shape == (2, 2)
    np.testing.assert_array_equal(c, [[1.18, 2.0], [1.0 - 0.18, 2.0]])
    np.testing.assert_allclose(G.body_circles(0.0, 0.0, math.pi / 2, 0.2), [[0.0, 0.2], [0.0, -0.2]], atol=1e-15)
    np.testing.assert_allclose(G.body_circles(0.0, 0.0, math.pi, 0.2), [[-0.2, 0.0], [0.2, 0.0]], atol=1e-15)


def test_body_circles_batch_matches_the_single_pose() -> None:
    rng = np.random.default_rng(3)
    xy, yaw = rng.uniform(-5.0, 5.0, (4, 3, 2)), rng.uniform(-4.0, 4.0, (4, 3))
    batch = G.body_circles_batch(xy, yaw, 0.18)
    assert batch.shape == (4, 3, 2, 2)
    for i in np.ndindex(yaw.shape):
        np.testing.assert_allclose(batch[i], G.body_circles(*xy[i], yaw[i], 0.18), rtol=0.0, atol=1e-15)
    assert G.body_circles_batch(np.array([1.0, 2.0]), 0.0, 0.18).shape == (2, 2)


def test_point_segment_distance_by_hand() -> None:
    a, b = np.array([0.0, 0.0]), np.array([2.0, 0.0])
    p = np.array([[1.0, 1.0], [-3.0, 4.0], [5.0, -4.0], [0.5, 0.0]])
    np.testing.assert_allclose(G.point_segment_distance(p, a, b), [1.0, 5.0, 5.0, 0.0])
    # a degenerate segment is its point
    np.testing.assert_allclose(G.point_segment_distance(p, a, a), np.hypot(p[:, 0], p[:, 1]))


def test_segment_projections_by_hand() -> None:
    a = np.array([[0.0, 0.0], [2.0, 0.0]])
    b = np.array([[2.0, 0.0], [2.0, 2.0]])
    t, d2 = G.segment_projections(np.array([[1.0, 1.0], [3.0, 3.0]]), a, b)
    np.testing.assert_allclose(t, [[0.5, 0.5], [1.0, 1.0]])
    np.testing.assert_allclose(d2, [[1.0, 1.0], [10.0, 2.0]])


def test_segment_samples_and_clearance() -> None:
    pts = G.segment_samples([0.0, 0.0], [1.0, 0.0], 0.3)
    assert len(pts) == 5 and np.diff(pts[:, 0]).max() <= 0.3
    np.testing.assert_array_equal(pts[[0, -1]], [[0.0, 0.0], [1.0, 0.0]])
    assert len(G.segment_samples([1.0, 1.0], [1.0, 1.0], 0.1)) == 2
    # distance to a wall along y = 1: least at the segment's end nearest it
    assert G.segment_clearance(lambda q: 1.0 - q[:, 1], [0.0, 0.0], [0.0, 0.8], 0.05) == pytest.approx(0.2)


def inline_wraps() -> list[str]:
    found = []
    for package in SCANNED:
        for path in sorted((ROOT / package).rglob("*.py")):
            if path == ROOT / "guide_env" / "geometry.py":
                continue
            for n, line in enumerate(path.read_text().splitlines(), 1):
                code = line.split("#", 1)[0]
                if INLINE_WRAP.search(code):
                    found.append(f"{path.relative_to(ROOT)}:{n}: {line.strip()}")
    return found


def test_the_scan_finds_each_pattern() -> None:
    for line in ("d = math.atan2(math.sin(a), math.cos(a))", "w = (a + np.pi) % (2 * np.pi) - np.pi",
                 "w = (a + math.pi) % (2.0 * math.pi) - math.pi", "w = (a + math.pi) % math.tau - math.pi",
                 "w = np.mod(a + np.pi, 2 * np.pi) - np.pi", "w = math.remainder(a, math.tau)"):
        assert INLINE_WRAP.search(line), line
    assert not INLINE_WRAP.search("i = (k + 1) % n_head")


def test_no_angle_is_wrapped_outside_geometry() -> None:
    found = inline_wraps()
    assert not found, "wrap with guide_env.geometry (wrap_angle, wrap_float):\n" + "\n".join(found)


def test_nearest_branch_keeps_the_angle_within_pi_of_its_reference() -> None:
    from guide_env.geometry import nearest_branch

    for ref in (-7.0, -1.0, 0.0, 2.5, 9.0):
        for a in np.linspace(-12.0, 12.0, 49):
            b = nearest_branch(a, ref)
            assert -np.pi - 1e-12 <= b - ref < np.pi + 1e-12
            assert abs(math.remainder(b - a, 2 * math.pi)) < 1e-9
