"""The learned controllers' braking shield: it passes free motion, stops short of walls, escapes them."""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
import pybullet as pb
import pytest

from agents.ppo import ScenarioMixEnv
from agents.shield import FRACTIONS, BrakingShield
from guide_env.config import load_env_config
from guide_env.controller import ScenarioInfo
from guide_env.geometry import body_circles, body_circles_batch
from guide_env.maps import OccupancyGrid
from guide_env.robot import KinematicLaikago
from guide_env.scenarios import load_scenario
from mpc_baseline.params import default_mpc_config

DT = 0.05


@pytest.fixture(scope="module")
def shield_factory():
    scenario = load_scenario("corridor")  # free space y in [1.0, 2.5]
    cfg = load_env_config()

    def make() -> BrakingShield:
        return BrakingShield(ScenarioInfo(scenario.name, scenario.grid, np.array(scenario.goal), None, cfg, DT))

    return make


def _drive(shield: BrakingShield, pose: np.ndarray, command: np.ndarray, steps: int) -> tuple[np.ndarray, float]:
    """Rate-limited kinematic motion under the shield; the end pose and the least circle clearance."""
    v, least = np.zeros(3), math.inf
    for _ in range(steps):
        target = shield.filter(pose, v, command)
        v = v + np.clip(target - v, -shield.step_change, shield.step_change)
        c, s = math.cos(pose[2]), math.sin(pose[2])
        pose = pose + DT * np.array([c * v[0] - s * v[1], s * v[0] + c * v[1], v[2]])
        centres = body_circles(pose[0], pose[1], pose[2], shield.offset)
        least = min(least, float(shield.grid.clearance(centres).min()))
    return pose, least


def test_free_motion_passes_unchanged(shield_factory):
    shield = shield_factory()
    command = np.array([0.8, 0.0, 0.0])  # along the corridor's axis, far from its end
    assert np.array_equal(shield.filter(np.array([4.0, 1.75, 0.0]), np.zeros(3), command), command)
    assert shield.interventions == 0


def test_full_speed_at_a_wall_stops_short_of_it(shield_factory):
    shield = shield_factory()
    start = np.array([5.0, 1.75, math.pi / 2])  # facing the wall 0.75 m away
    end, least = _drive(shield, start, np.array([0.8, 0.0, 0.0]), steps=100)
    assert least > 0.235  # the chassis never touches
    assert end[1] > start[1] + 0.1 and shield.interventions > 0  # it did approach, then held


def test_inside_the_margin_it_backs_away_without_turning_into_the_wall(shield_factory):
    shield = shield_factory()
    pose = np.array([5.0, 2.05, math.pi / 2])  # front circle 0.27 m from the wall ahead, inside 0.285
    safe = shield.filter(pose, np.zeros(3), np.array([0.5, 0.1, 0.8]))
    assert safe[0] < 0.0  # forward (towards the wall) became backward
    assert abs(safe[2]) < 0.2  # the commanded turn is dropped (what is left turns away from the wall point)
    assert 0.0 < safe[1] <= 0.1  # motion along the wall is kept (the wall point is a cell centre)


def _brake_clearance(shield: BrakingShield, pose: np.ndarray, v0: np.ndarray, target: np.ndarray) -> float:
    """Least body-circle clearance of one rate-limited step towards ``target``, then braking to a stop,
    simulated step by step (independently of the shield's vectorised rollout)."""
    v = v0 + np.clip(target - v0, -shield.step_change, shield.step_change)
    x, y, yaw = pose
    least = math.inf
    while True:
        yaw += DT * v[2]
        c, s = math.cos(yaw), math.sin(yaw)
        x, y = x + DT * (c * v[0] - s * v[1]), y + DT * (s * v[0] + c * v[1])
        centres = np.array([[x + shield.offset * c, y + shield.offset * s], [x - shield.offset * c, y - shield.offset * s]])
        least = min(least, float(shield.grid.clearance(centres).min()))
        if not v.any():
            return least
        v = np.sign(v) * np.maximum(np.abs(v) - shield.step_change, 0.0)


def test_a_command_towards_a_wall_is_cut_to_its_largest_safe_fraction(shield_factory: Callable[[], BrakingShield]) -> None:
    """Driving at 0.6 m/s towards the wall and asked for 0.8: the shield sends the largest fraction
    of the command whose step-then-brake keeps the margin (the unchanged command where that is
    the whole), the clearest fraction where none does, and counts each cut."""
    command, v0 = np.array([0.8, 0.0, 0.0]), np.array([0.6, 0.0, 0.0])
    seen: set[str] = set()
    for y in np.arange(1.60, 2.005, 0.01):  # front circle from 0.7 m to 0.3 m off the wall at y = 2.5
        shield = shield_factory()
        pose = np.array([5.0, y, math.pi / 2])
        sent = shield.filter(pose, v0, command)
        matches = [f for f in FRACTIONS if np.array_equal(sent, f * command)]
        assert len(matches) == 1, f"y={y:.2f}: {sent} is no fraction of the command"
        fraction = matches[0]
        clearance = {f: _brake_clearance(shield, pose, v0, f * command) for f in FRACTIONS}
        if any(c >= shield.needed for c in clearance.values()):
            assert clearance[fraction] >= shield.needed, f"y={y:.2f}: sent an unsafe fraction {fraction}"
            assert all(clearance[f] < shield.needed for f in FRACTIONS if f > fraction), f"y={y:.2f}: a larger one was safe"
            seen.add("whole" if fraction == 1.0 else "cut")
        else:
            assert clearance[fraction] == max(clearance.values()), f"y={y:.2f}: not the least bad"
            seen.add("least bad")
        assert shield.interventions == int(fraction < 1.0)
    assert seen == {"whole", "cut", "least bad"}  # the sweep exercised every branch


def test_the_shield_reads_the_rate_limited_command_and_keeps_the_force(shield_factory: Callable[[], BrakingShield]) -> None:
    """``__call__`` judges from the env's command state (the history's last row): from rest 0.8 m/s is
    safe 0.42 m short of the wall, from 0.6 m/s it is cut; the force command passes as it came."""
    shield = shield_factory()
    action = shield.scale.to_action(np.array([0.8, 0.0, 0.0, 37.0]))
    pose = np.array([5.0, 1.9, math.pi / 2])  # front circle 0.42 m from the wall
    history = np.zeros((4, 4))
    assert np.array_equal(shield(action, {"robot_pose": pose, "action_history": history}), action)
    history[-1] = [0.6, 0.0, 0.0, 20.0]
    sent = shield.scale.to_command(shield(action, {"robot_pose": pose, "action_history": history}))
    assert 0.0 <= sent[0] < 0.8 and sent[1] == sent[2] == 0.0
    assert sent[3] == pytest.approx(37.0, rel=1e-6)  # easing the pull is the policy's call


def test_the_shield_circles_are_the_mpc_geometry_and_cover_the_chassis(shield_factory: Callable[[], BrakingShield]) -> None:
    """The circle radius is RobotGeometry.r_d (not the env's 0.2 m body circle, which leaves the
    chassis corners out): every corner of the Laikago chassis' bounding box lies inside a circle."""
    shield = shield_factory()
    assert shield.needed == pytest.approx(default_mpc_config().geometry.r_d + 0.05)
    assert shield.offset == default_mpc_config().geometry.circle_offset
    client = pb.connect(pb.DIRECT)
    try:
        robot = KinematicLaikago(client, load_env_config().robot)
        robot.reset(0.0, 0.0, 0.0)
        (x0, y0, _), (x1, y1, _) = pb.getAABB(robot.body, -1, physicsClientId=client)
    finally:
        pb.disconnect(client)
    radius = shield.needed - 0.05
    for x in (x0, x1):
        for y in (y0, y1):
            centre = shield.offset if x > 0 else -shield.offset
            assert math.hypot(x - centre, y) <= radius, f"chassis corner ({x:.3f}, {y:.3f}) outside the circle"


def _drive_in_the_corridor(shield: bool) -> tuple[int, float, bool, dict]:
    """Full speed sideways towards the corridor's wall (0.75 m off), the reel at zero force, for 4 s:
    the steps run, the least collision reward term, whether the episode ended early, the last info."""
    env = ScenarioMixEnv(["corridor"], (0, 10), {"episode": {"time_limit": 4.0, "time_per_metre": 0.0}}, office_pool=8, shield=shield)
    try:
        obs, _ = env.reset(seed=0)
        steps, worst, done = 0, 0.0, False
        while not done:
            obs, _, terminated, truncated, info = env.step(np.array([0.0, 1.0, 0.0, -1.0], np.float32))
            assert env.observation_space.contains(obs)
            steps, worst, done = steps + 1, min(worst, info["reward_terms"]["collision"]), terminated or truncated
        return steps, worst, terminated, info
    finally:
        env.close()


def test_the_shielded_training_env_stops_the_robot_short_of_a_wall() -> None:
    """Unshielded the command drives the robot into the wall (a collision ends the episode); shielded
    it runs the time limit without touching, and the episode's info counts the shield's cuts."""
    steps, worst, terminated, info = _drive_in_the_corridor(shield=False)
    assert terminated and worst < 0.0 and info["shield_interventions"] == 0
    steps, worst, terminated, info = _drive_in_the_corridor(shield=True)
    assert not terminated and steps == round(4.0 / DT) and worst == 0.0
    assert info["shield_interventions"] > 0


def test_a_circle_crabbing_along_a_wall_turns_away_from_it(shield_factory):
    shield = shield_factory()
    pose = np.array([5.0, 1.3, -0.8])  # heading into the wall at y = 1.0, front circle inside the margin
    safe = shield.filter(pose, np.zeros(3), np.array([0.3, 0.3, -0.5]))
    assert safe[2] > 0.0  # the commanded clockwise turn would swing the front circle into the wall


class _NumpyShield(BrakingShield):
    """The NumPy implementation the compiled kernels replaced: the reference for their decisions.
    ``outcome`` names the branch its last ``filter`` took."""

    outcome = ""

    def __call__(self, action: np.ndarray, observation: dict[str, np.ndarray]) -> np.ndarray:
        command = self.scale.to_command(np.asarray(action, dtype=float))
        command[:3] = self.filter(observation["robot_pose"], observation["action_history"][-1], command)
        return self.scale.to_action(command)

    def filter(self, pose: np.ndarray, current: np.ndarray, command: np.ndarray) -> np.ndarray:
        pose, command = np.asarray(pose, float), np.asarray(command, float)[:3]
        circles = self.grid.clearance(body_circles(pose[0], pose[1], pose[2], self.offset))
        if circles.min() < self.needed:
            self.interventions += 1
            self.outcome = "escape"
            return self._escape(pose, command, int(np.argmin(circles)), float(circles.min()))
        clearance = self._clearances(pose, np.asarray(current, float)[:3], FRACTIONS[:, None] * command)
        safe = clearance >= self.needed
        best = int(np.argmax(safe)) if safe.any() else int(np.argmax(clearance))
        self.interventions += int(best > 0)
        self.outcome = ("whole" if best == 0 else "cut") if safe.any() else "least bad"
        return FRACTIONS[best] * command

    def _clearances(self, pose: np.ndarray, v0: np.ndarray, targets: np.ndarray) -> np.ndarray:
        braked = np.arange(self.steps)[None, :, None] * self.step_change
        v1 = v0 + np.clip(targets - v0, -self.step_change, self.step_change)
        v = np.sign(v1)[:, None, :] * np.maximum(np.abs(v1)[:, None, :] - braked, 0.0)
        yaw = pose[2] + np.cumsum(v[..., 2], axis=1) * self.dt
        heading = np.exp(1j * yaw)
        z = complex(pose[0], pose[1]) + np.cumsum(heading * (v[..., 0] + 1j * v[..., 1]), axis=1) * self.dt
        return self.grid.clearance(body_circles_batch(np.stack([z.real, z.imag], axis=-1), yaw, self.offset)).min(axis=(1, 2))


def _poses_near_walls(grid: OccupancyGrid, rng: np.random.Generator, n: int) -> np.ndarray:
    """n poses (x, y, yaw) whose base centre lies in free space within 1 m of a wall."""
    x0, x1, y0, y1 = grid.extent
    poses = np.empty((0, 3))
    while len(poses) < n:
        xy = rng.uniform((x0, y0), (x1, y1), (4 * n, 2))
        xy = xy[(grid.clearance(xy) > 0.0) & (grid.clearance(xy) < 1.0)]
        poses = np.vstack([poses, np.column_stack([xy, rng.uniform(-math.pi, math.pi, len(xy))])])
    return poses[:n]


@pytest.mark.parametrize("name", ["corridor", "doorway", "l_turn", "random_office:3"])
def test_the_compiled_shield_decides_as_the_numpy_one(name: str) -> None:
    """On random poses near walls, rate-limited command states and commands (actions past the box
    included), ``filter`` and ``__call__`` return the NumPy implementation's results and count the
    same interventions, through every branch."""
    scenario, cfg = load_scenario(name), load_env_config()
    info = ScenarioInfo(scenario.name, scenario.grid, np.array(scenario.goal), None, cfg, DT)
    shield, reference = BrakingShield(info), _NumpyShield(info)
    rng = np.random.default_rng(0)
    r = cfg.robot
    low, high = np.array([r.vx_min, -r.vy_max, -r.yaw_rate_max]), np.array([r.vx_max, r.vy_max, r.yaw_rate_max])
    seen: set[str] = set()
    for pose in _poses_near_walls(scenario.grid, rng, 1500):
        current, command = rng.uniform(low, high), rng.uniform(1.2 * low, 1.2 * high)
        np.testing.assert_allclose(shield.filter(pose, current, command), reference.filter(pose, current, command),
                                   rtol=0.0, atol=1e-12, err_msg=f"pose {pose}, current {current}, command {command}")
        seen.add(reference.outcome)
        history = np.zeros((cfg.episode.history, 4), np.float32)
        history[-1, :3] = current
        observation = {"robot_pose": pose.astype(np.float32), "action_history": history}
        action = rng.uniform(-1.2, 1.2, 4).astype(np.float32)
        sent = shield(action, observation)
        assert sent.dtype == np.float32 and sent.shape == (4,)
        np.testing.assert_allclose(sent, reference(action, observation), rtol=0.0, atol=1e-12)
        seen.add(reference.outcome)
    assert shield.interventions == reference.interventions
    assert seen == {"whole", "cut", "least bad", "escape"}
