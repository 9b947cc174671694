"""The rope chain, the FCD force loop and the robot's force-limited drive (guide_env/world.py)."""

import numpy as np
import pytest

from guide_env.config import load_env_config
from guide_env.world import World, rope_tension

DT = 1 / 240
ONE_SUBSTEP = {"physics_hz": 240.0, "control_hz": 240.0}  # a World step is one physics substep
IMMOVABLE = {"mass": 1e12, "yaw_inertia": 1e12}  # a base the rope cannot move


def test_slack_rope_pulls_with_zero_force():
    assert rope_tension(1.0, 0.5, 0.3, 200.0, 0.8, 5.0) == 0.0


def test_taut_rope_pulls_with_k_times_elongation():
    assert rope_tension(1.2, 0.0, 0.3, 200.0, 0.8, 5.0) == pytest.approx(200 * 0.1)
    assert rope_tension(1.2, 0.4, 0.3, 200.0, 0.8, 5.0) == pytest.approx(200 * 0.1 + 5 * 0.4)
    assert rope_tension(1.2, -10.0, 0.3, 200.0, 0.8, 5.0) == 0.0  # a taut rope never pushes


def _world(traction: str = "fcd", n: int = 1, **overrides) -> World:
    return World(load_env_config(traction=traction, rates=ONE_SUBSTEP, **overrides), n)


def _hand_behind(world: World, distance: float) -> np.ndarray:
    """A hand ``distance`` behind each base's fixed point, along the base's axis (N, 2)."""
    base, d_cf = world.state.base, world.cfg.robot.d_cf
    axis = np.stack([np.cos(base[:, 2]), np.sin(base[:, 2])], axis=1)
    return base[:, :2] - (d_cf + distance) * axis


def test_the_rope_pulls_the_fixed_point_toward_the_hand_with_the_tension():
    """One substep from rest (the drive has nothing to correct): the rope's force on the base is the tension along fixed point -> hand (here (-3, 4) / 5), and, acting
    d_cf behind the centre, turns the base by d_cf x its lateral part."""
    world = _world("elastic")
    world.reset(np.arange(1), np.zeros((1, 3)), np.array([[-0.35 - 0.9, 1.2]]))  # 1.5 m from the fixed point
    tension = world.step(np.zeros((1, 1)))[0]
    assert tension == pytest.approx(200 * (1.5 - 0.3 - 0.8))
    r = world.cfg.robot
    vx, vy, w = world.state.base[0, 3:]
    assert (vx, vy) == pytest.approx((DT * tension * -0.6 / r.mass, DT * tension * 0.8 / r.mass), rel=1e-12)
    assert w == pytest.approx(DT * -r.d_cf * tension * 0.8 / r.yaw_inertia, rel=1e-12)


def _step_response(f0: float, f1: float, seconds: float = 1.5):
    """Hold the chain at a fixed distance (an immovable base, a still hand) and step the commanded
    force; the load cell's noise (0.3 N) is drawn at each reel-loop tick (80 Hz)."""
    rng = np.random.default_rng(0)
    world = _world(robot=IMMOVABLE)
    world.reset(np.arange(1), np.zeros((1, 3)), np.zeros((1, 2)))
    world.state.human[:] = _hand_behind(world, 0.3 + 0.8 + f0 / 200 + 0.05)
    world.reset(np.arange(1), np.zeros((1, 3)), world.state.human.copy())  # at rest at that distance

    def step() -> float:
        loop_tick = world.state.tick[0] % world.loop_every == 0
        return float(world.step(rng.standard_normal((1, 1)) if loop_tick else np.zeros((1, 1)))[0])

    world.command[:, 3] = f0
    for _ in range(int(1.0 / DT)):
        step()
    world.command[:, 3] = f1
    forces, lengths, speeds = [], [], []
    for _ in range(int(seconds / DT)):
        forces.append(step())
        lengths.append(world.state.string_length[0])
        speeds.append(world.state.reel_speed[0])
    assert np.allclose(world.state.base[0], 0.0, atol=1e-6)  # the base did not move
    return np.array(forces), np.array(lengths), np.array(speeds), world


def test_fcd_force_step_meets_the_design_figures():
    forces, *_ = _step_response(10.0, 30.0)
    t90 = np.argmax(forces >= 10 + 0.9 * 20) * DT
    assert 0 < t90 <= 0.3
    assert forces.max() <= 30 + 0.1 * 20


def test_fcd_reel_respects_speed_and_travel_limits():
    _, lengths, speeds, world = _step_response(10.0, 200.0, seconds=2.0)
    f = load_env_config().fcd
    assert world.state.string_length[0] == pytest.approx(f.s_min)
    assert np.abs(speeds).max() == pytest.approx(f.reel_speed_max)  # it reels in at the limit, no faster
    assert np.abs(np.diff(lengths)).max() <= f.reel_speed_max * DT + 1e-12
    assert lengths.min() >= f.s_min


def test_the_force_loop_does_not_wind_up_at_the_travel_limit():
    """After 2 s of asking 200 N with the reel at s_min, a 30 N command is met as quickly as from a
    standing start (the integral stopped while the reel was saturated)."""
    _, _, _, world = _step_response(10.0, 200.0, seconds=2.0)
    assert abs(world.state.integral[0]) < 1.0  # N s: no 2 s x 170 N of error piled up
    world.command[:, 3] = 30.0
    forces = [float(world.step(np.zeros((1, 1)))[0]) for _ in range(int(1.0 / DT))]
    assert abs(np.mean(forces[-60:]) - 30.0) < 0.5


@pytest.mark.parametrize("traction, fcd", [("fcd", {"hold": True}), ("elastic", {}), ("inelastic", {})])
def test_hold_mode_and_the_fixed_string_modes_lock_the_reel(traction, fcd):
    world = _world(traction, fcd=fcd, robot=IMMOVABLE)
    world.reset(np.arange(1), np.zeros((1, 3)), _hand_behind(world, 1.15))
    world.command[:, 3] = 30.0
    for _ in range(240):
        world.step(np.zeros((1, 1)))
    assert world.state.string_length[0] == 0.3
    assert world.state.reel_speed[0] == 0.0
    K = 3000.0 if traction == "inelastic" else 200.0
    assert world.state.tension[0] == pytest.approx(K * (1.15 - 0.3 - 0.8))  # the pull the fixed string gives


# ------------------------------------------------------------ the base's force-limited drive
def _steady_speed(pull: float, seconds: float = 3.0) -> np.ndarray:
    """The base commanded to 0.5 m/s forward while the hand is held each substep at the distance
    that makes the rope pull ``pull`` N straight back along the body axis; its (vx, vy, yaw_rate)."""
    world = _world("elastic")
    world.reset(np.arange(1), np.zeros((1, 3)), np.zeros((1, 2)))
    stretch = 0.3 + 0.8 + pull / 200.0
    world.reset(np.arange(1), np.zeros((1, 3)), _hand_behind(world, stretch))
    world.command[:, :3] = [0.5, 0.0, 0.0]
    for _ in range(int(seconds / DT)):
        world.state.human[:] = _hand_behind(world, stretch)
        assert world.step(np.zeros((1, 1)))[0] == pytest.approx(pull)
    return world.state.base[0, 3:].copy()


def test_a_50N_backward_pull_slows_the_robot_by_5_to_20_percent():
    vx, vy, w = _steady_speed(50.0)
    assert 0.05 <= 1 - vx / 0.5 <= 0.20
    assert vy == pytest.approx(0.0, abs=1e-12) and w == pytest.approx(0.0, abs=1e-12)


def test_a_pull_beyond_the_drive_limit_drags_the_robot():
    assert _steady_speed(load_env_config().robot.drive_force_max + 30.0)[0] < 0.0
