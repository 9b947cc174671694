"""Learned controllers behind the guide_env protocol: an SB3 policy plus its own normalisation.

A *policy folder* holds ``model.zip`` (a stable-baselines3 PPO save) and ``vecnormalize.pkl``
(the VecNormalize statistics it was trained with). :class:`PolicyController` flattens the Dict
observation exactly as ``obs_mode="flat"`` does, normalises it with those statistics, runs the
actor's mean (deterministic) and clips to [-1, 1], so the same object runs in ``evaluate.py``
and ``deploy.py`` without any env wrapper. Its velocity command then passes the
:class:`~agents.shield.BrakingShield` (map and localization, as the MPC's obstacle rows use).
"""

from __future__ import annotations

import pickle
from pathlib import Path

import numpy as np
import torch
from gymnasium import spaces

from agents.shield import BrakingShield
from guide_env.config import EnvConfig, load_env_config
from guide_env.controller import ScenarioInfo
from guide_env.observation import FLAT_KEYS, observation_space

REPO = Path(__file__).resolve().parents[1]
PRETRAINED = REPO / "agents" / "pretrained" / "ppo_guidedog"
MODEL_FILE, NORM_FILE = "model.zip", "vecnormalize.pkl"


def flat_space(cfg: EnvConfig | None = None) -> spaces.Dict:
    """The Dict the env flattens in flat mode (gymnasium orders its keys)."""
    full = observation_space(cfg or load_env_config())
    return spaces.Dict({k: full[k] for k in FLAT_KEYS})


def flatten_observation(obs: dict[str, np.ndarray], space: spaces.Dict) -> np.ndarray:
    """The flat-mode observation of a Dict observation (the env's own ``_format``)."""
    return np.asarray(spaces.flatten(space, {k: obs[k] for k in FLAT_KEYS}), dtype=np.float32)


class ObsNormaliser:
    """VecNormalize's observation transform, read from its pickled statistics."""

    def __init__(self, mean: np.ndarray, var: np.ndarray, clip: float, epsilon: float) -> None:
        self.mean = np.asarray(mean, dtype=np.float32)
        self.inv_std = (1.0 / np.sqrt(np.asarray(var, dtype=np.float64) + epsilon)).astype(np.float32)
        self.clip = float(clip)

    @staticmethod
    def load(path: Path) -> ObsNormaliser:
        with open(path, "rb") as f:
            vn = pickle.load(f)
        if not getattr(vn, "norm_obs", False):
            return ObsNormaliser(np.zeros_like(vn.obs_rms.mean), np.ones_like(vn.obs_rms.var), np.inf, 0.0)
        return ObsNormaliser(vn.obs_rms.mean, vn.obs_rms.var, vn.clip_obs, vn.epsilon)

    def __call__(self, x: np.ndarray) -> np.ndarray:
        return np.clip((x - self.mean) * self.inv_std, -self.clip, self.clip)


def load_policy(folder: str | Path):
    """(SB3 ActorCriticPolicy on CPU in eval mode, ObsNormaliser) of a policy folder."""
    from stable_baselines3 import PPO

    folder = Path(folder)
    for f in (MODEL_FILE, NORM_FILE):
        if not (folder / f).exists():
            raise FileNotFoundError(
                f"policy folder {folder} lacks {f}; train one with `python train.py --config configs/ppo.yaml --out runs/NAME` "
                "and pass its policy folder (e.g. runs/NAME/ppo/final)"
            )
    model = PPO.load(folder / MODEL_FILE, device="cpu")
    policy = model.policy
    policy.set_training_mode(False)
    return policy, ObsNormaliser.load(folder / NORM_FILE)


class PolicyController:
    """A trained SB3 actor as a guide_env Controller: normalisation, deterministic actor, shield.

    ``shield=False`` sends the actor's actions as they are (the ablation).
    """

    name = "ppo"

    def __init__(self, folder: str | Path = PRETRAINED, shield: bool = True) -> None:
        self.folder = Path(folder)
        self.policy, self.normalise = load_policy(self.folder)
        self.space = flat_space()
        self.use_shield = shield
        self.shield: BrakingShield | None = None

    def reset(self, info: ScenarioInfo) -> None:
        self.space = flat_space(info.config)
        self.shield = BrakingShield(info) if self.use_shield else None

    @property
    def stats(self) -> dict[str, int]:
        return {"shield_interventions": self.shield.interventions if self.shield else 0}

    @torch.inference_mode()
    def act(self, observation: dict[str, np.ndarray]) -> np.ndarray:
        action = self.act_flat(flatten_observation(observation, self.space))
        return action if self.shield is None else self.shield(action, observation)

    @torch.inference_mode()
    def act_flat(self, flat: np.ndarray) -> np.ndarray:
        """The actor's action of an already flattened (not yet normalised) observation, unshielded."""
        x = torch.from_numpy(self.normalise(np.asarray(flat, dtype=np.float32)))[None]
        p = self.policy
        mean = p.action_net(p.mlp_extractor.forward_actor(p.extract_features(x, p.pi_features_extractor)))
        return np.clip(mean[0].numpy(), -1.0, 1.0).astype(np.float32)
