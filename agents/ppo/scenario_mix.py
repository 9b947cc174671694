"""The training env: GuideDog-v0 drawing a training scenario and episode seed at every reset.

Training never sees ``paper_route`` or the evaluation seeds: every episode draws a scenario
from ``training.scenarios`` and an episode seed from ``training.train_seeds`` ([lo, hi)),
while evaluation uses seeds from ``training.eval_seed`` (1_000_000 by default) upward.
"""

from __future__ import annotations

import signal
from collections.abc import Callable
from typing import Any

import gymnasium as gym
import numpy as np
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv, VecEnv

import guide_env  # noqa: F401  (registers GuideDog-v0)
from agents.learned import flat_space, flatten_observation
from agents.ppo.config import ENV_ID, TrainConfig
from agents.shield import BrakingShield
from guide_env.config import load_env_config
from guide_env.maps import MapError
from guide_env.planning import PlanningError

MAX_DRAWS = 50


class ScenarioMixEnv(gym.Env):
    """GuideDog-v0 (flat) drawing a training scenario and episode seed at every reset.

    One GuideEnv per map is kept, so built worlds are reused. ``random_office`` draws from a
    pool of ``office_pool`` offices (seeds from the training range, drawn by this env's
    stream): generating an office costs up to ~10 s, longer than most episodes. An office
    that fails to reset (a map or planning error) is replaced in the pool. With ``shield`` the actions
    pass the :class:`~agents.shield.BrakingShield`, as the learned controllers' do, so PPO
    learns in the loop it is deployed in.
    """

    def __init__(self, scenarios: list[str], seed_range: tuple[int, int], env_kwargs: dict[str, Any] | None,
                 *, office_pool: int, shield: bool) -> None:
        if not scenarios:
            raise ValueError("scenarios is empty; name at least one training scenario")
        if office_pool < 1:
            raise ValueError(f"office_pool must be >= 1, got {office_pool}")
        self.scenarios, self.seed_range, self.office_pool = list(scenarios), tuple(seed_range), int(office_pool)
        # dict observations inside: the shield needs the pose, the policy gets them flattened
        self.env_kwargs = {**(env_kwargs or {}), "obs_mode": "dict"}
        self.envs: dict[str, gym.Env] = {}
        self.offices: list[str] = []
        self.space = flat_space(load_env_config(None, **self.env_kwargs))
        self.observation_space = gym.spaces.flatten_space(self.space)
        self.use_shield = shield
        self.shield: BrakingShield | None = None
        self.last_obs: dict[str, np.ndarray] = {}
        self.action_space = gym.spaces.Box(-1.0, 1.0, (4,), dtype=np.float32)
        self.current: gym.Env | None = None
        self.current_name = ""
        self.skipped = 0

    def _map(self, name: str, rng: np.random.Generator) -> str:
        if name != "random_office":
            return name
        while len(self.offices) < self.office_pool:
            self.offices.append(f"random_office:{int(rng.integers(*self.seed_range))}")
        return self.offices[int(rng.integers(len(self.offices)))]

    def _env(self, key: str) -> gym.Env:
        if key not in self.envs:
            self.envs[key] = gym.make(ENV_ID, **{**self.env_kwargs, "scenario": key}).unwrapped
        return self.envs[key]

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        for _ in range(MAX_DRAWS):
            name = self.scenarios[int(self.np_random.integers(len(self.scenarios)))]
            key = self._map(name, self.np_random)
            episode_seed = int(self.np_random.integers(*self.seed_range))
            try:
                self.current, self.current_name = self._env(key), name
                self.last_obs, info = self.current.reset(seed=episode_seed)
            except (PlanningError, MapError):
                # An office that cannot be an episode: replace it in the pool.
                self.skipped += 1
                if key in self.offices:
                    self.offices.remove(key)
                    env = self.envs.pop(key, None)
                    if env is not None:
                        env.close()
                continue
            self.shield = BrakingShield(info["scenario"]) if self.use_shield else None
            return self._flat(), {**info, "scenario_name": name, "map": key, "skipped_seeds": self.skipped}
        raise RuntimeError(f"{MAX_DRAWS} scenario draws in a row had no feasible reference path; check training.scenarios")

    def step(self, action):
        if self.shield is not None:
            action = self.shield(action, self.last_obs)  # its ActionScale clips to the box
        self.last_obs, reward, terminated, truncated, info = self.current.step(action)
        if terminated or truncated:
            info["scenario_name"] = self.current_name
            info["shield_interventions"] = self.shield.interventions if self.shield else 0
        return self._flat(), reward, terminated, truncated, info

    def _flat(self) -> np.ndarray:
        return flatten_observation(self.last_obs, self.space)

    def close(self) -> None:
        for env in self.envs.values():
            env.close()


def _env_thunk(scenarios: list[str], seed_range: tuple[int, int], env_kwargs: dict[str, Any], office_pool: int,
               shield: bool, worker: bool) -> Callable[[], gym.Env]:
    def make() -> gym.Env:
        if worker:
            # Ctrl-C is the trainer's to handle (it saves); a worker dying first would break the
            # pipes. A single env runs in the trainer itself, where the signal must stay the trainer's.
            signal.signal(signal.SIGINT, signal.SIG_IGN)
        return Monitor(ScenarioMixEnv(scenarios, seed_range, env_kwargs, office_pool=office_pool, shield=shield))

    return make


def make_vec_env(cfg: TrainConfig, n_envs: int) -> VecEnv:
    """n_envs training envs (``training.backend`` single: subprocesses when more than one;
    vector: one batched env, its offices and seeds from the training range); not normalised."""
    if n_envs < 1:
        raise ValueError(f"n_envs must be >= 1, got {n_envs}")
    t, worker = cfg.training, n_envs > 1
    if t.backend == "vector":
        from agents.ppo.vector_backend import GuideDogSB3VecEnv

        return GuideDogSB3VecEnv(n_envs, scenarios=t.scenarios, office_pool=t.office_pool, office_seed=t.train_seeds[0],
                                 seed_range=t.train_seeds, **cfg.env_kwargs)
    thunks = [_env_thunk(t.scenarios, t.train_seeds, cfg.env_kwargs, t.office_pool, t.shield, worker) for _ in range(n_envs)]
    return SubprocVecEnv(thunks, start_method="spawn") if worker else DummyVecEnv(thunks)
