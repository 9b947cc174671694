"""Learned controllers behind the guide_env protocol: an SB3 policy plus its own normalisation.

A *policy folder* holds ``model.zip`` (a stable-baselines3 PPO save) and ``vecnormalize.pkl``
(the VecNormalize statistics it was trained with). :class:`PolicyController` flattens the Dict
observation exactly as ``obs_mode="flat"`` does, normalises it with those statistics, runs the
actor's mean (deterministic) and clips to [-1, 1], so the same object runs in ``evaluate.py``
and ``deploy.py`` without any env wrapper. Its velocity command then passes the
:class:`~agents.shield.BrakingShield` (map and localization, as the MPC's obstacle rows use).

Torch only loads the policy: the actor runs in NumPy float32 on weights read once
(:class:`MlpActor`), since one observation through torch's modules costs more in dispatch
than in arithmetic.
"""

from __future__ import annotations

import pickle
from collections.abc import Callable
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
    """The flat-mode observation of a Dict observation (the env's own ``_format``): ``spaces.flatten``
    of its float32 Boxes, which ravels them in the space's key order."""
    return np.concatenate([obs[k] for k in space.spaces], axis=None, dtype=np.float32)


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
        # np.clip's own definition, without its wrapper's per-call checks
        return np.minimum(np.maximum((x - self.mean) * self.inv_std, -self.clip), self.clip)


def _linear(layer: torch.nn.Linear) -> Callable[[np.ndarray], np.ndarray]:
    """``layer`` as x -> W x + b on float32 copies of its weights."""
    w, b = (np.array(t.detach().cpu().numpy(), dtype=np.float32, order="C") for t in (layer.weight, layer.bias))
    return lambda x: np.dot(w, x) + b


def _activation(module: torch.nn.Module) -> Callable[[np.ndarray], np.ndarray]:
    """The float32 NumPy function of an activation SB3 may build (agents/ppo/config.py ACTIVATIONS)."""
    if isinstance(module, torch.nn.Tanh):
        return np.tanh
    if isinstance(module, torch.nn.ReLU):
        return lambda x: np.maximum(x, 0.0)
    if isinstance(module, torch.nn.ELU):
        alpha = float(module.alpha)
        return lambda x: np.where(x > 0.0, x, alpha * np.expm1(x))
    raise ValueError(f"no NumPy form of the actor's layer {module}")


class MlpActor:
    """The deterministic actor mean of an SB3 ``MlpPolicy`` in NumPy float32: ``policy_net``'s
    Linear and activation layers, then ``action_net``, on one flat observation."""

    def __init__(self, layers: list[Callable[[np.ndarray], np.ndarray]]) -> None:
        self.layers = layers

    @staticmethod
    def from_policy(policy: torch.nn.Module) -> MlpActor:
        """The actor of an SB3 ActorCriticPolicy whose features extractor only flattens (MlpPolicy)."""
        from stable_baselines3.common.torch_layers import FlattenExtractor

        if not isinstance(policy.pi_features_extractor, FlattenExtractor) or len(policy.observation_space.shape) != 1:
            raise ValueError(f"only an MlpPolicy on a flat Box runs in NumPy, not {type(policy).__name__}")
        modules = [*policy.mlp_extractor.policy_net, policy.action_net]
        return MlpActor([_linear(m) if isinstance(m, torch.nn.Linear) else _activation(m) for m in modules])

    def __call__(self, x: np.ndarray) -> np.ndarray:
        for layer in self.layers:
            x = layer(x)
        return x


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
        policy, self.normalise = load_policy(self.folder)
        self.actor = MlpActor.from_policy(policy)
        self.space = flat_space()
        self.use_shield = shield
        self.shield: BrakingShield | None = None

    def reset(self, info: ScenarioInfo) -> None:
        self.space = flat_space(info.config)
        self.shield = BrakingShield(info) if self.use_shield else None

    @property
    def stats(self) -> dict[str, int]:
        return {"shield_interventions": self.shield.interventions if self.shield else 0}

    def act(self, observation: dict[str, np.ndarray]) -> np.ndarray:
        action = self.act_flat(flatten_observation(observation, self.space))
        return action if self.shield is None else self.shield(action, observation)

    def act_flat(self, flat: np.ndarray) -> np.ndarray:
        """The actor's action (float32) of an already flattened (not yet normalised) observation, unshielded."""
        return np.minimum(np.maximum(self.actor(self.normalise(np.asarray(flat, dtype=np.float32))), -1.0), 1.0)
