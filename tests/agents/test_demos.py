"""Demonstration files: round trip, resumable generation, the policy's view, and Ray workers."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import guide_env  # noqa: F401
from agents.demos import (
    Demos,
    Job,
    concat,
    generate,
    load_demos,
    load_shard,
    plan_jobs,
    run_episode,
    save_shard,
)
from agents.learned import flat_space, flatten_observation

SHORT = {"episode": {"time_limit": 1.0, "time_per_metre": 0.0}}


def _demos(n_steps: tuple[int, ...]) -> Demos:
    rng = np.random.default_rng(0)
    ep = np.concatenate([np.full(n, i, dtype=np.int32) for i, n in enumerate(n_steps)])
    n = len(ep)
    meta = [{"episode": i, "scenario": "corridor", "seed": i, "success": bool(i % 2), "metrics": {"F_dot_rms": 1.5}}
            for i in range(len(n_steps))]
    return Demos(rng.normal(size=(n, 7)).astype(np.float32), rng.uniform(-1, 1, (n, 4)).astype(np.float32),
                 rng.normal(size=n).astype(np.float32), ep, meta)


def test_shard_round_trip(tmp_path):
    d = _demos((3, 5))
    save_shard(tmp_path / "shard_00000.npz", d)
    back = load_shard(tmp_path / "shard_00000.npz")
    for k in ("obs", "actions", "rewards", "episode"):
        np.testing.assert_array_equal(getattr(back, k), getattr(d, k))
        assert getattr(back, k).dtype == getattr(d, k).dtype
    assert back.meta == d.meta


def test_concat_renumbers_and_returns_stay_within_episodes():
    both = concat([_demos((2, 3)), _demos((4,))])
    assert sorted(set(both.episode.tolist())) == [0, 1, 2]
    assert [m["episode"] for m in both.meta] == [0, 1, 2]
    d = Demos(np.zeros((4, 1), np.float32), np.zeros((4, 4), np.float32), np.array([1, 1, 1, 1], np.float32),
              np.array([0, 0, 1, 1], np.int32), [])
    np.testing.assert_allclose(d.returns(0.5), [1.5, 1.0, 1.5, 1.0])


def test_episode_records_the_flat_view_of_the_dict_state():
    d = run_episode(Job("corridor", 3, expert="baseline", env_kwargs=tuple(SHORT.items())))
    env = gym.make("GuideDog-v0", scenario="corridor", obs_mode="flat", **SHORT)
    obs, _ = env.reset(seed=3)
    env.close()
    assert d.obs.shape == (20, env.observation_space.shape[0])
    np.testing.assert_array_equal(d.obs[0], obs)  # the same function flattens both
    assert np.all(np.abs(d.actions) <= 1.0)
    assert d.meta[0]["scenario"] == "corridor" and d.meta[0]["seed"] == 3 and "F_dot_rms" in d.meta[0]["metrics"]
    space = flat_space()
    dict_env = gym.make("GuideDog-v0", scenario="corridor")
    dict_obs, _ = dict_env.reset(seed=3)
    dict_env.close()
    np.testing.assert_array_equal(flatten_observation(dict_obs, space), obs)


def test_generation_resumes_by_shard(tmp_path):
    jobs = plan_jobs(["corridor"], 2, (0, 100), np.random.default_rng(0), expert="baseline", env_kwargs=SHORT)
    assert len({j.seed for j in jobs}) == 2 and all(0 <= j.seed < 100 for j in jobs)
    paths = generate(tmp_path, jobs[:1], workers=1)
    first = paths[0].stat().st_mtime_ns
    paths = generate(tmp_path, jobs, workers=1)
    assert paths[0].stat().st_mtime_ns == first  # finished shards are not redone
    assert len(load_demos(tmp_path).meta) == 2


def test_bad_arguments_are_named():
    with pytest.raises(ValueError, match="episodes"):
        plan_jobs(["corridor"], 0, (0, 10), np.random.default_rng(0))
    with pytest.raises(ValueError, match="workers"):
        generate("unused", [], workers=0)
    with pytest.raises(FileNotFoundError, match="stage demos"):
        load_demos("/nonexistent")
