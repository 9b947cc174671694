"""GuideDog-v0: the Gymnasium contract, determinism, input errors and a full baseline episode."""

from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import yaml
from gymnasium.utils.env_checker import check_env as gym_check_env
from stable_baselines3.common.env_checker import check_env as sb3_check_env

import guide_env  # noqa: F401
from agents.baselines import PathFollower
from guide_env.loader import ConfigError
from guide_env.maps import MapError

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def env():
    e = gym.make("GuideDog-v0", scenario="corridor")
    yield e
    e.close()


def test_gymnasium_check_env(env):
    gym_check_env(env.unwrapped, skip_render_check=True)


@pytest.mark.parametrize("obs_mode", ["dict", "flat"])
def test_sb3_check_env(obs_mode):
    e = gym.make("GuideDog-v0", scenario="corridor", obs_mode=obs_mode)
    try:
        sb3_check_env(e.unwrapped, warn=False)
    finally:
        e.close()


def _rollout(env, seed, n=60):
    obs, _ = env.reset(seed=seed)
    rng = np.random.default_rng(seed)
    out = [obs]
    for _ in range(n):
        obs, r, *_ = env.step(rng.uniform(-1, 1, 4).astype(np.float32))
        out.append({**obs, "reward": np.array([r])})
    return out


def test_same_seed_same_episode(env):
    a, b = _rollout(env, 3), _rollout(env, 3)
    for x, y in zip(a, b):
        for k in x:
            np.testing.assert_array_equal(x[k], y[k])
    c = _rollout(env, 4)
    assert not np.allclose(a[-1]["force"], c[-1]["force"]) or not np.allclose(a[-1]["lidar"], c[-1]["lidar"])


def test_same_seed_gives_every_traction_mode_the_same_human():
    people = []
    for traction in ("fcd", "elastic", "inelastic"):
        e = gym.make("GuideDog-v0", scenario="corridor", traction=traction)
        people.append(e.reset(seed=11)[1]["truth"]["human_params"])
        e.close()
    assert people[0] == people[1] == people[2]


@pytest.mark.parametrize("bad", [[np.nan, 0, 0, 0], [0, np.inf, 0, 0]])
def test_non_finite_actions_raise_a_clear_error(env, bad):
    env.reset(seed=0)
    with pytest.raises(ValueError, match="finite"):
        env.step(np.array(bad, dtype=np.float32))


def test_bad_config_key_names_the_key():
    with pytest.raises(ConfigError, match="rope.stifness"):
        gym.make("GuideDog-v0", rope={"stifness": 100})
    with pytest.raises(ConfigError, match="traction"):
        gym.make("GuideDog-v0", traction="bungee")


def test_bad_map_file_says_why(tmp_path):
    (tmp_path / "s.yaml").write_text(yaml.safe_dump({"map": "nope.yaml", "human_start": [0, 0, 0], "goal": [1, 1]}))
    e = gym.make("GuideDog-v0", scenario=str(tmp_path / "s.yaml"))
    with pytest.raises(MapError, match="not found"):
        e.reset(seed=0)
    e.close()


def _episode(scenario, traction="fcd", seed=0, controller=None):
    e = gym.make("GuideDog-v0", scenario=scenario, traction=traction)
    obs, info = e.reset(seed=seed)
    ctrl = controller or PathFollower()
    ctrl.reset(info["scenario"])
    terms = {}
    while True:
        obs, r, terminated, truncated, step_info = e.step(ctrl.act(obs))
        for k, v in step_info["reward_terms"].items():
            terms[k] = terms.get(k, 0.0) + v
        if terminated or truncated:
            break
    log = e.unwrapped.episode_log
    e.close()
    return step_info["metrics"], terms, log


def test_baseline_succeeds_on_corridor_with_design_metrics():
    metrics, terms, _ = _episode("corridor")
    keys = {"F_dot_rms", "theta_dot_rms", "t_over_Fmax", "n_state_changes", "success", "human_collisions",
            "robot_collisions", "rope_contacts", "time_to_goal"}
    assert keys <= set(metrics)
    assert metrics["success"] and metrics["human_collisions"] == 0 and metrics["robot_collisions"] == 0
    assert terms["progress"] == pytest.approx(1.0, abs=0.1)
    for k, v in terms.items():
        assert abs(v) < 10, f"reward term {k} = {v} is not of order 1"


def test_inelastic_leash_has_twice_the_force_rate_of_the_elastic_rope():
    """One scripted motion: the robot surges and brakes in the corridor."""

    class Surge:
        name = "surge"

        def reset(self, info):
            self.t = 0

        def act(self, obs):
            self.t += 1
            vx = 0.6 if (self.t // 20) % 2 == 0 else 0.1
            return np.array([vx / 0.8, 0.0, 0.0, 0.0], dtype=np.float32)

    rates = {}
    for traction in ("elastic", "inelastic"):
        e = gym.make("GuideDog-v0", scenario="corridor", traction=traction)
        obs, info = e.reset(seed=0)
        ctrl = Surge()
        ctrl.reset(info)
        for _ in range(200):
            obs, *_ = e.step(ctrl.act(obs))
        force = e.unwrapped.episode_log["force"]
        rates[traction] = np.sqrt(np.mean((np.diff(force) / e.unwrapped.dt) ** 2))
        e.close()
    assert rates["inelastic"] >= 2 * rates["elastic"]


def test_rgb_array_render_is_an_image():
    e = gym.make("GuideDog-v0", scenario="corridor", render_mode="rgb_array")
    e.reset(seed=0)
    img = e.render()
    e.close()
    assert img.shape == (480, 640, 3) and img.dtype == np.uint8 and img.std() > 0


def test_a_user_scenario_on_the_willow_slam_map_runs_to_the_goal():
    """A real SLAM map whose walls are mostly unknown cells: solid to robot, human and LiDAR."""
    metrics, _, _ = _episode(str(ROOT / "configs/scenarios/willow_lobby.yaml"))
    assert metrics["success"]
    assert metrics["human_collisions"] == 0 and metrics["robot_collisions"] == 0


def test_lidar_sees_willow_walls():
    e = gym.make("GuideDog-v0", scenario=str(ROOT / "configs/scenarios/willow_lobby.yaml"))
    obs, _ = e.reset(seed=0)
    e.close()
    assert obs["lidar"].min() < 2.0 and obs["lidar"].max() <= 8.0


def test_a_person_touching_a_wall_collides_and_one_a_centimetre_off_does_not(env):
    """PyBullet reports contact points up to 2 cm apart; only touching counts (docs/design.md)."""
    import pybullet as pb

    env.reset(seed=0)
    u = env.unwrapped
    c, body = u.client, u.human_body
    pos, orn = pb.getBasePositionAndOrientation(body, physicsClientId=c)

    def gap_at(y: float) -> float:
        pb.resetBasePositionAndOrientation(body, [pos[0], y, pos[2]], orn, physicsClientId=c)
        pb.performCollisionDetection(physicsClientId=c)
        near = [p[8] for w in u._wall_ids for p in pb.getClosestPoints(body, w, 0.5, physicsClientId=c)]
        return min(near) if near else np.inf

    y = pos[1]
    while gap_at(y) > 0.4:  # towards the nearest wall sideways
        y += 0.05
    for target, touching in ((0.01, False), (-0.005, True)):
        for _ in range(20):
            y += gap_at(y) - target
        assert abs(gap_at(y) - target) < 2e-3
        assert u._touches_wall(body) is touching


def test_the_time_limit_grows_with_the_reference_path():
    """A route twice as long gives a slow walker twice the walking time (episode.time_per_metre)."""
    limits = {}
    for scenario in ("doorway", "corridor"):
        env = gym.make("GuideDog-v0", scenario=scenario, episode={"time_limit": 0.5, "time_per_metre": 0.1})
        env.reset(seed=0)
        u = env.unwrapped
        limits[scenario] = u.time_limit
        assert u.time_limit == pytest.approx(0.5 + 0.1 * u.path.length)
        steps, truncated = 0, False
        while not truncated:
            _, _, terminated, truncated, _ = env.step(np.zeros(4, dtype=np.float32))
            assert not terminated
            steps += 1
        assert steps * u.dt == pytest.approx(u.time_limit, abs=u.dt)
        env.close()
    assert limits["corridor"] > limits["doorway"]
