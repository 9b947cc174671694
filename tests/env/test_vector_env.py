"""The batched GuideDog: Gymnasium's vector API, seeds, same-step autoreset, SB3's adapter."""

import gymnasium as gym
import numpy as np
import pytest

import guide_env  # noqa: F401
from agents.learned import flat_space
from agents.ppo.vector_backend import GuideDogSB3VecEnv
from guide_env.config import load_env_config
from guide_env.noise import NoiseBank
from guide_env.path_batch import PathBatch
from guide_env.planning import env_planner_params, episode_reference_path
from guide_env.scenarios import load_scenario
from guide_env.vector_env import GuideDogVecEnv

FORWARD = np.array([0.6, 0.0, 0.0, -0.2], dtype=np.float32)


@pytest.fixture(scope="module")
def corridor4() -> GuideDogVecEnv:
    return GuideDogVecEnv(4, scenario="corridor")


def test_make_vec_gives_the_single_envs_flat_spaces():
    env = gym.make_vec("GuideDog-v0", num_envs=3, vectorization_mode="vector_entry_point", scenario="corridor")
    single = gym.make("GuideDog-v0", scenario="corridor", obs_mode="flat")
    assert isinstance(env.unwrapped, GuideDogVecEnv)
    assert env.single_observation_space == single.observation_space
    assert env.single_action_space == single.action_space
    assert env.observation_space.shape == (3, *single.observation_space.shape)
    single.close()


def test_the_first_observation_is_the_single_envs_up_to_sensor_noise(corridor4):
    """Keys without noise agree exactly, the rest within a few sigmas."""
    single = gym.make("GuideDog-v0", scenario="corridor", obs_mode="flat").unwrapped
    first, _ = single.reset(seed=7)
    obs, info = corridor4.reset(seed=[7, 8, 9, 10])
    assert info["episode_seed"].tolist() == [7, 8, 9, 10]
    space, at, row = flat_space(load_env_config()), 0, obs[0]
    for key, sub in space.spaces.items():
        n = int(np.prod(sub.shape))
        tolerance = {"lidar": 0.06, "waypoints": 0.1, "goal": 0.2, "human_position": 0.3}.get(key, 1e-6)
        np.testing.assert_allclose(row[at:at + n], first[at:at + n], atol=tolerance, err_msg=key)
        at += n
    single.close()


def test_an_env_with_a_seed_plays_the_same_episode_wherever_it_sits_in_the_batch():
    a, b = GuideDogVecEnv(2, scenario="corridor"), GuideDogVecEnv(3, scenario="corridor")
    oa, _ = a.reset(seed=[5, 11])
    ob, _ = b.reset(seed=[2, 11, 3])
    np.testing.assert_array_equal(oa[1], ob[1])
    for _ in range(30):
        oa, ra, *_ = a.step(np.stack([FORWARD] * 2))
        ob, rb, *_ = b.step(np.stack([FORWARD] * 3))
    np.testing.assert_array_equal(oa[1], ob[1])
    assert ra[1] == rb[1]
    assert not np.array_equal(ob[0], ob[1])


def test_an_ending_env_restarts_on_the_same_step_with_its_last_observation_in_the_info():
    env = GuideDogVecEnv(2, scenario="corridor", episode={"time_limit": 1.0, "time_per_metre": 0.0})
    env.reset(seed=0)
    for k in range(1, 25):
        obs, reward, terminated, truncated, info = env.step(np.stack([FORWARD] * 2))
        if truncated.any() or terminated.any():
            break
    assert k == 20 and truncated.all() and not terminated.any()  # 1 s at 20 Hz
    assert info["_final_obs"].all()
    assert not np.array_equal(info["final_obs"], obs)
    metrics = info["final_info"]["metrics"]
    assert set(metrics) >= {"F_dot_rms", "theta_dot_rms", "t_over_Fmax", "n_state_changes", "success"}
    assert np.isfinite(metrics["F_dot_rms"]).all()
    assert (env.t == 0.0).all()  # the new episodes have begun
    assert info["final_info"]["episode_seed"].tolist() != env.episode_seed.tolist()


def test_sb3s_adapter_reports_the_time_limit_and_the_terminal_observation():
    env = GuideDogSB3VecEnv(2, scenario="corridor", episode={"time_limit": 1.0, "time_per_metre": 0.0})
    env.seed(3)
    env.reset()
    for _ in range(20):
        obs, reward, dones, infos = env.step(np.stack([FORWARD] * 2))
    assert dones.all()
    for info in infos:
        assert info["TimeLimit.truncated"] is True
        assert info["terminal_observation"].shape == obs.shape[1:]
        assert info["episode"]["l"] == 20
        assert info["metrics"]["success"] == 0.0


def test_bad_actions_and_a_dict_observation_are_refused(corridor4):
    corridor4.reset(seed=0)
    with pytest.raises(ValueError, match=r"shape \(4, 4\)"):
        corridor4.step(np.zeros((3, 4)))
    bad = np.zeros((4, 4))
    bad[2, 1] = np.nan
    with pytest.raises(ValueError, match=r"envs \[2\]"):
        corridor4.step(bad)
    with pytest.raises(ValueError, match="flat observation"):
        GuideDogVecEnv(1, scenario="corridor", obs_mode="dict")
    with pytest.raises(RuntimeError, match="reset"):
        GuideDogVecEnv(1, scenario="corridor").step(np.zeros((1, 4)))


def test_a_pool_of_worlds_gives_each_seed_its_world():
    env = GuideDogVecEnv(3, scenarios=["corridor", "l_turn"])
    env.reset(seed=[0, 1, 4])
    assert [env.scenarios[w].name for w in env.which] == ["corridor", "l_turn", "corridor"]


def test_the_noise_of_a_seed_does_not_depend_on_the_batch():
    layout = {"a": ("sensor", "normal", 3), "b": ("human", "uniform", 1)}
    one, two = NoiseBank(1, layout, block=4), NoiseBank(2, layout, block=4)
    one.reseed(np.array([0]), np.array([9]))
    two.reseed(np.array([0, 1]), np.array([1, 9]))
    for _ in range(9):  # across block refills
        x, y = one.take(np.array([0])), two.take(np.array([0, 1]))
        np.testing.assert_array_equal(x["a"][0], y["a"][1])
        np.testing.assert_array_equal(x["b"][0], y["b"][1])
    assert 0.0 <= y["b"].min() and y["b"].max() < 1.0


def test_batched_paths_project_and_interpolate_as_reference_paths_do():
    cfg, paths = load_env_config(), []
    for name in ("corridor", "paper_route", "l_turn"):
        sc = load_scenario(name)
        paths.append(episode_reference_path(sc.grid, sc.human_start, sc.goal, env_planner_params(cfg)))
    batch, rng = PathBatch(paths), np.random.default_rng(0)
    for _ in range(500):
        w = int(rng.integers(3))
        path = paths[w]
        s = rng.uniform(0.0, path.length)
        xy, hint = path.point_at(s) + rng.normal(0.0, 0.5, 2), s + rng.normal(0.0, 1.5)
        assert batch.project(np.array([w]), xy[None], np.array([hint]))[0] == path.project(xy, hint_s=hint)
        q = rng.uniform(-1.0, path.length + 1.0, 4)
        np.testing.assert_allclose(batch.point_at(np.array([w]), q[None])[0], path.point_at(q), atol=1e-12)
