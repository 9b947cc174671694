"""The rope chain, the FCD force loop and the robot's force-limited drive."""

import math

import numpy as np
import pybullet as pb
import pytest

from guide_env.config import load_env_config
from guide_env.robot import KinematicLaikago
from guide_env.traction import Traction, rope_forces, rope_tension

DT = 1 / 240


def test_slack_rope_pulls_with_zero_force():
    assert rope_tension(distance=1.0, distance_rate=0.5, string_length=0.3, K=200, L0=0.8, damping=5) == 0.0


def test_taut_rope_pulls_with_k_times_elongation():
    assert rope_tension(1.2, 0.0, 0.3, K=200, L0=0.8, damping=5) == pytest.approx(200 * 0.1)
    assert rope_tension(1.2, 0.4, 0.3, K=200, L0=0.8, damping=5) == pytest.approx(200 * 0.1 + 5 * 0.4)


def test_rope_forces_are_equal_and_opposite_along_the_rope():
    on_robot, on_hand = rope_forces((0.0, 0.0), (-3.0, 4.0), 10.0)
    assert np.allclose(np.add(on_robot, on_hand), 0.0)
    assert np.allclose(on_robot, (-6.0, 8.0))  # toward the hand
    assert math.hypot(*on_hand) == pytest.approx(10.0)


def _step_response(f0: float, f1: float, seconds: float = 1.5):
    """Hold the chain at a fixed distance and step the commanded force."""
    rng = np.random.default_rng(0)
    tr = Traction("fcd", load_env_config().rope, load_env_config().fcd, DT)
    tr.reset(0.3)
    distance = 0.3 + 0.8 + f0 / 200 + 0.05
    measure = lambda f: f + 0.3 * rng.standard_normal()  # noqa: E731
    tr.command = f0
    for _ in range(int(1.0 / DT)):
        tr.substep(distance, 0.0, measure)
    tr.command = f1
    forces = [tr.substep(distance, 0.0, measure) for _ in range(int(seconds / DT))]
    return np.array(forces), tr


def test_fcd_force_step_meets_the_design_figures():
    forces, _ = _step_response(10.0, 30.0)
    t90 = np.argmax(forces >= 10 + 0.9 * 20) * DT
    assert 0 < t90 <= 0.3
    assert forces.max() <= 30 + 0.1 * 20


def test_fcd_reel_respects_speed_and_travel_limits():
    forces, tr = _step_response(10.0, 200.0, seconds=2.0)
    assert tr.state.string_length == pytest.approx(load_env_config().fcd.s_min)
    assert abs(tr.state.reel_speed) <= load_env_config().fcd.reel_speed_max + 1e-12


def test_hold_mode_locks_the_reel():
    tr = Traction("fcd", load_env_config().rope, load_env_config(fcd={"hold": True}).fcd, DT)
    tr.reset(0.3)
    tr.command = 30.0
    for _ in range(240):
        tr.substep(1.15, 0.0, lambda f: f)
    assert tr.state.string_length == 0.3


@pytest.fixture
def robot():
    client = pb.connect(pb.DIRECT)
    pb.setGravity(0, 0, 0, physicsClientId=client)
    pb.setPhysicsEngineParameter(fixedTimeStep=DT, physicsClientId=client)
    r = KinematicLaikago(client, load_env_config().robot)
    r.reset(0.0, 0.0, 0.0)
    yield r, client
    pb.disconnect(client)


def _steady_speed(robot, pull: float) -> float:
    r, client = robot
    r.command = np.array([0.5, 0.0, 0.0])
    for _ in range(int(3.0 / DT)):
        pos, orn = pb.getBasePositionAndOrientation(r.body, physicsClientId=client)
        lin, ang = pb.getBaseVelocity(r.body, physicsClientId=client)
        r.drive(pos, 0.0, lin, ang[2], (-pull, 0.0), 0.0)
        pb.stepSimulation(physicsClientId=client)
    return r.velocity()[0]


def test_a_50N_backward_pull_slows_the_robot_by_5_to_20_percent(robot):
    v = _steady_speed(robot, 50.0)
    assert 0.05 <= 1 - v / 0.5 <= 0.20


def test_a_pull_beyond_the_drive_limit_drags_the_robot(robot):
    assert _steady_speed(robot, load_env_config().robot.drive_force_max + 30.0) < 0.0
