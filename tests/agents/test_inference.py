"""The learned controller's inference path: flattening as gymnasium's, the NumPy actor as torch's."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
import torch
from gymnasium import spaces
from stable_baselines3.common.policies import ActorCriticPolicy

import guide_env  # noqa: F401
from agents.learned import (
    PRETRAINED,
    MlpActor,
    PolicyController,
    flat_space,
    flatten_observation,
    load_policy,
)
from guide_env.observation import FLAT_KEYS

shipped = pytest.mark.skipif(not (PRETRAINED / "model.zip").exists(), reason=f"no shipped model in {PRETRAINED}")


def _torch_mean(policy: ActorCriticPolicy, x: np.ndarray) -> np.ndarray:
    """SB3's deterministic actor mean of normalised observations x (n, d), in torch."""
    with torch.inference_mode():
        features = policy.extract_features(torch.from_numpy(x), policy.pi_features_extractor)
        return policy.action_net(policy.mlp_extractor.forward_actor(features)).numpy()


def _numpy_mean(actor: MlpActor, x: np.ndarray) -> np.ndarray:
    out = np.array([actor(row) for row in x])
    assert out.dtype == np.float32
    return out


def test_flattening_is_gymnasiums() -> None:
    """The env's Dict observations along an episode, and samples of the space in float32 and
    float64, flatten to ``spaces.flatten``'s float32 vector."""
    space = flat_space()
    env = gym.make("GuideDog-v0", scenario="corridor")
    observations = []
    obs, _ = env.reset(seed=0)
    for _ in range(30):
        observations.append(obs)
        obs, *_ = env.step(env.action_space.sample())
    env.close()
    space.seed(0)
    samples = [space.sample() for _ in range(20)]
    observations += samples + [{k: v.astype(np.float64) for k, v in s.items()} for s in samples]
    for obs in observations:
        flat = flatten_observation(obs, space)
        assert flat.dtype == np.float32
        np.testing.assert_array_equal(flat, np.asarray(spaces.flatten(space, {k: obs[k] for k in FLAT_KEYS}), np.float32))


@shipped
def test_the_shipped_actor_runs_in_numpy_as_in_torch() -> None:
    """On normalised observations far beyond the training data and on the env's own ones,
    ``act_flat`` is torch's actor mean (to float32 rounding) clipped to the action box."""
    controller = PolicyController(PRETRAINED, shield=False)
    policy, normalise = load_policy(PRETRAINED)
    rng = np.random.default_rng(0)
    x = rng.normal(0.0, 3.0, (500, policy.observation_space.shape[0])).astype(np.float32)
    np.testing.assert_allclose(_numpy_mean(controller.actor, x), _torch_mean(policy, x), rtol=1e-5, atol=1e-6)
    env = gym.make("GuideDog-v0", scenario="corridor", traction="fcd")
    obs, _ = env.reset(seed=1)
    flats = []
    for _ in range(50):
        flats.append(flatten_observation(obs, controller.space))
        obs, *_ = env.step(controller.act(obs))
    env.close()
    actions = np.array([controller.act_flat(f) for f in flats])
    assert actions.dtype == np.float32 and actions.shape == (50, 4)
    expected = np.clip(_torch_mean(policy, np.array([normalise(f) for f in flats])), -1.0, 1.0)
    np.testing.assert_allclose(actions, expected, rtol=0.0, atol=1e-6)


@pytest.mark.parametrize("activation", [torch.nn.Tanh, torch.nn.ReLU, torch.nn.ELU])
def test_every_configurable_activation_runs_in_numpy_as_in_torch(activation: type[torch.nn.Module]) -> None:
    torch.manual_seed(0)
    policy = ActorCriticPolicy(spaces.Box(-np.inf, np.inf, (67,), np.float32), spaces.Box(-1.0, 1.0, (4,), np.float32),
                               lambda _: 3e-4, net_arch={"pi": [64, 32], "vf": [16]}, activation_fn=activation)
    x = np.random.default_rng(1).normal(0.0, 3.0, (200, 67)).astype(np.float32)
    np.testing.assert_allclose(_numpy_mean(MlpActor.from_policy(policy), x), _torch_mean(policy, x), rtol=1e-5, atol=1e-6)


def test_an_actor_layer_without_a_numpy_form_is_refused() -> None:
    policy = ActorCriticPolicy(spaces.Box(-1.0, 1.0, (5,), np.float32), spaces.Box(-1.0, 1.0, (2,), np.float32),
                               lambda _: 3e-4, net_arch=[8], activation_fn=torch.nn.Sigmoid)
    with pytest.raises(ValueError, match="no NumPy form"):
        MlpActor.from_policy(policy)
