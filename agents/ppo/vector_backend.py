"""SB3's VecEnv over the batched GuideDog (guide_env/vector_env.py), for PPO at thousands of envs.

SB3 expects what its own vectorised envs do: an env that ends is reset on the same step, its
last observation in ``info["terminal_observation"]`` and ``info["TimeLimit.truncated"]`` set
where the time limit, not a termination, ended it. GuideDogVecEnv's same-step autoreset gives
exactly that; this adapter only moves its masked ``final_obs`` and ``final_info`` into SB3's
per-env info dicts (with ``episode`` = return and length, as SB3's Monitor writes them).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from stable_baselines3.common.vec_env.base_vec_env import VecEnv, VecEnvStepReturn

from guide_env.vector_env import GuideDogVecEnv


class GuideDogSB3VecEnv(VecEnv):
    """``num_envs`` GuideDog envs in one batched env; keyword arguments go to GuideDogVecEnv."""

    def __init__(self, num_envs: int, **kwargs: Any) -> None:
        self.env = GuideDogVecEnv(num_envs, **kwargs)
        super().__init__(num_envs, self.env.single_observation_space, self.env.single_action_space)
        self._actions: np.ndarray | None = None
        self._returns = np.zeros(num_envs)
        self._lengths = np.zeros(num_envs, dtype=np.int64)

    def reset(self) -> np.ndarray:
        seeds = self._seeds if any(s is not None for s in self._seeds) else None
        obs, _ = self.env.reset(seed=seeds)
        self._reset_seeds()
        self._returns[:] = 0.0
        self._lengths[:] = 0
        return obs

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = np.asarray(actions)

    def step_wait(self) -> VecEnvStepReturn:
        if self._actions is None:
            raise RuntimeError("step_async() must come before step_wait()")
        obs, reward, terminated, truncated, info = self.env.step(self._actions)
        self._actions = None
        self._returns += reward
        self._lengths += 1
        dones = terminated | truncated
        infos: list[dict[str, Any]] = [{} for _ in range(self.num_envs)]
        if dones.any():
            final = info["final_info"]
            for i in np.flatnonzero(dones).tolist():
                infos[i] = {
                    "terminal_observation": info["final_obs"][i],
                    "TimeLimit.truncated": bool(truncated[i] and not terminated[i]),
                    "metrics": {k: v[i].item() for k, v in final["metrics"].items()},
                    "episode_seed": int(final["episode_seed"][i]),
                    # the training scenario, as ScenarioMixEnv names it: every office is random_office
                    "scenario_name": str(final["scenario"][i]).partition(":")[0],
                    "map": str(final["scenario"][i]),
                    "episode": {"r": float(self._returns[i]), "l": int(self._lengths[i])},
                }
            self._returns[dones] = 0.0
            self._lengths[dones] = 0
        return obs, reward.astype(np.float32), dones, infos

    def close(self) -> None:
        self.env.close()

    def get_attr(self, attr_name: str, indices: Sequence[int] | int | None = None) -> list[Any]:
        """The batched env's attribute, once per selected env."""
        return [getattr(self.env, attr_name)] * len(self._get_indices(indices))

    def set_attr(self, attr_name: str, value: Any, indices: Sequence[int] | int | None = None) -> None:
        raise AttributeError(f"the batched GuideDog env shares its attributes across envs; cannot set {attr_name!r} per env")

    def env_method(self, method_name: str, *method_args: Any, indices: Sequence[int] | int | None = None,
                   **method_kwargs: Any) -> list[Any]:
        raise AttributeError(f"the batched GuideDog env has no per-env methods; cannot call {method_name!r}")

    def env_is_wrapped(self, wrapper_class: type, indices: Sequence[int] | int | None = None) -> list[bool]:
        """No sub-env is wrapped: the batched env records episodes itself."""
        return [False] * len(self._get_indices(indices))
