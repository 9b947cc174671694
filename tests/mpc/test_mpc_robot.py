import numpy as np
import pytest

from mpc_baseline.params import default_mpc_config
from mpc_baseline.robot_mpc import RobotMPC, body_circles

P = default_mpc_config().robot


@pytest.fixture(scope="module")
def mpc() -> RobotMPC:
    return RobotMPC(P)


def arc_reference(t0: float) -> np.ndarray:
    """Pose reference on a circle of radius 2 m at 0.5 m/s, yaw along the tangent."""
    t = t0 + P.T * np.arange(P.M + 1)
    a = 0.25 * t
    return np.column_stack([2 * np.sin(a), 2 * (1 - np.cos(a)), a])


def check_bounds(plan) -> None:
    tol = 1e-6
    u = plan.u
    assert np.all(u[:, 0] >= P.vx_min - tol) and np.all(u[:, 0] <= P.vx_max + tol)
    assert np.all(np.abs(u[:, 1]) <= P.vy_max + tol) and np.all(np.abs(u[:, 2]) <= P.omega_max + tol)


@pytest.mark.parametrize("walking", [True, False])
def test_tracks_reference_within_bounds(mpc, walking):
    mpc.reset()
    x = np.array([0.0, 0.3, 0.0])  # starts 0.3 m off the path
    D = np.array(P.D_walking if walking else (1.0, 1.0, 1.0))
    u = np.zeros(3)
    for i in range(80):
        ref = arc_reference(i * P.T)
        plan = mpc.solve(x, ref, np.zeros((0, 2)), walking, u_prev=u)
        assert plan.success, plan.status
        check_bounds(plan)
        # the prediction is the model: x_{k+1} = x_k + D R(theta_k) u_k T
        k = 0
        c, s = np.cos(plan.x[k, 2]), np.sin(plan.x[k, 2])
        vel = np.array([c * plan.u[k, 0] - s * plan.u[k, 1], s * plan.u[k, 0] + c * plan.u[k, 1], plan.u[k, 2]])
        np.testing.assert_allclose(plan.x[1], plan.x[0] + D * vel * P.T, atol=1e-8)
        x, u = plan.x[1], plan.u[0]
    err = np.hypot(*(x[:2] - arc_reference(80 * P.T)[0, :2]))
    assert err < 0.05
    assert abs(np.angle(np.exp(1j * (x[2] - arc_reference(80 * P.T)[0, 2])))) < 0.1


def test_saturates_on_fast_reference(mpc):
    mpc.reset()
    ref = np.column_stack([2.0 * P.T * np.arange(P.M + 1), np.zeros(P.M + 1), np.zeros(P.M + 1)])  # 2 m/s
    plan = mpc.solve(np.zeros(3), ref, np.zeros((0, 2)), walking=False, u_prev=np.array([P.vx_max, 0.0, 0.0]))
    assert plan.success
    check_bounds(plan)
    assert plan.u[0, 0] == pytest.approx(P.vx_max, abs=1e-3)


def test_keeps_body_circles_clear_of_obstacles(mpc):
    """The reference drives straight through a post; the robot goes round it."""
    mpc.reset()
    post = np.array([[1.0, 0.0], [1.0, 0.05], [1.0, -0.05]])
    g = P.geometry
    r = g.d_s + g.r_d + g.r_obs
    x, u = np.array([0.0, 0.02, 0.0]), np.zeros(3)
    for i in range(60):
        t = i * P.T + P.T * np.arange(P.M + 1)
        ref = np.column_stack([0.5 * t, np.zeros(P.M + 1), np.zeros(P.M + 1)])
        plan = mpc.solve(x, ref, post, walking=True, u_prev=u)
        assert plan.success, plan.status
        check_bounds(plan)
        for k in range(1, P.M + 1):
            for c in body_circles(plan.x[k, :2], plan.x[k, 2], g):
                assert np.linalg.norm(post - c, axis=1).min() >= r - 1e-4
        x, u = plan.x[1], plan.u[0]
    assert x[0] > 1.0  # it got past the post


def test_inside_the_margin_of_a_wall_it_stays_feasible_and_gets_no_closer(mpc):
    """Many wall points relaxed to their current distance: u = 0 must stay feasible (the
    smooth min lies below the true minimum), and a reference into the wall is not followed."""
    mpc.reset()
    g = P.geometry
    wall = np.column_stack([np.linspace(-2, 2, 81), np.full(81, 0.3)])
    x = np.array([0.0, 0.0, 0.0])  # circles 0.3 m from the wall: inside d_s + r_d + r_obs
    start = np.linalg.norm(wall[None] - body_circles(x[:2], x[2], g)[:, None], axis=2).min()
    for _ in range(10):
        ref = np.tile([0.0, 0.5, 0.0], (P.M + 1, 1))
        plan = mpc.solve(x, ref, wall, walking=False)
        assert plan.success, plan.status
        x = plan.x[1]
        assert np.linalg.norm(wall[None] - body_circles(x[:2], x[2], g)[:, None], axis=2).min() >= start - 0.005


def test_commands_respect_acceleration_and_brake_before_a_wall(mpc):
    """Full speed at a wall 1.2 m ahead, reference through it: each input within accel_max T of
    the one before, and the robot stops short of the wall (the braking pose keeps clear)."""
    mpc.reset()
    g = P.geometry
    wall = np.column_stack([np.full(41, 1.2), np.linspace(-1, 1, 41)])
    x, u = np.zeros(3), np.array([P.vx_max, 0.0, 0.0])
    step = np.asarray(P.accel_max) * P.T
    for _ in range(40):
        ref = np.column_stack([x[0] + P.vx_max * P.T * np.arange(P.M + 1), np.zeros(P.M + 1), np.zeros(P.M + 1)])
        plan = mpc.solve(x, ref, wall, walking=False, u_prev=u)
        assert plan.success, plan.status
        rates = np.diff(np.vstack([u, plan.u]), axis=0)
        assert np.all(np.abs(rates) <= step + 1e-6)
        u, x = plan.u[0], plan.x[1]
        clear = np.linalg.norm(wall[None] - body_circles(x[:2], x[2], g)[:, None], axis=2).min()
        assert clear >= g.r_d + g.d_s - 0.01


def test_bad_inputs_raise(mpc):
    with pytest.raises(ValueError, match="ref"):
        mpc.solve(np.zeros(3), np.zeros((3, 3)), np.zeros((0, 2)), True)
    with pytest.raises(ValueError, match="x0"):
        mpc.solve(np.array([0.0, np.inf, 0.0]), np.zeros((P.M + 1, 3)), np.zeros((0, 2)), True)
    with pytest.raises(ValueError, match="obstacles"):
        mpc.solve(np.zeros(3), np.zeros((P.M + 1, 3)), np.array([[np.nan, 0.0]]), True)
