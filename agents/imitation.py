"""Behaviour cloning into an SB3 actor-critic, and the DAgger aggregation step.

BC maximises the log-likelihood of the expert's actions under the policy's own Gaussian
(``policy.evaluate_actions``), so the cloned actor is exactly what PPO then fine-tunes; the
value head is pretrained on the demos' discounted Monte-Carlo returns of the env reward, so
the first PPO advantages are not noise. Observations are normalised before they get here.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import torch
from stable_baselines3.common.policies import ActorCriticPolicy

from agents.demos import Demos


@dataclass
class BCResult:
    nll: float  # last epoch's mean negative log-likelihood (training set)
    value_mse: float
    r2_train: float
    r2_holdout: float  # nan without a held-out set
    steps_train: int
    steps_holdout: int


def r2_score(y: np.ndarray, y_hat: np.ndarray) -> float:
    """Coefficient of determination pooled over action dimensions (1 - SSE / SST)."""
    sst = float(((y - y.mean(axis=0)) ** 2).sum())
    return 1.0 - float(((y - y_hat) ** 2).sum()) / max(sst, 1e-12)


@torch.inference_mode()
def predict_mean(policy: ActorCriticPolicy, obs_norm: np.ndarray) -> np.ndarray:
    """The deterministic actions (clipped means) of normalised observations."""
    x = torch.as_tensor(obs_norm, dtype=torch.float32)
    mean = policy.action_net(policy.mlp_extractor.forward_actor(policy.extract_features(x, policy.pi_features_extractor)))
    return np.clip(mean.numpy(), -1.0, 1.0)


def behaviour_clone(
    policy: ActorCriticPolicy,
    train: Demos,
    holdout: Demos | None,
    normalise: Callable[[np.ndarray], np.ndarray],
    gamma: float,
    epochs: int,
    batch_size: int,
    learning_rate: float,
    vf_coef: float,
    min_log_std: float,
    seed: int,
    log: Callable[[str, float, int], None] | None = None,
) -> BCResult:
    """Fit ``policy`` (in place) to ``train``: NLL of expert actions + vf_coef * value MSE."""
    if epochs < 1 or batch_size < 1:
        raise ValueError(f"epochs and batch_size must be >= 1, got {epochs}, {batch_size}")
    if len(train) == 0:
        raise ValueError("no training demonstrations; generate demos first")
    obs = torch.as_tensor(normalise(train.obs), dtype=torch.float32)
    act = torch.as_tensor(train.actions, dtype=torch.float32)
    ret = torch.as_tensor(train.returns(gamma), dtype=torch.float32)
    optimiser = torch.optim.Adam(policy.parameters(), lr=learning_rate)
    gen = torch.Generator().manual_seed(seed)
    policy.set_training_mode(True)
    nll_epoch = mse_epoch = float("nan")
    for epoch in range(epochs):
        order = torch.randperm(len(obs), generator=gen)
        nlls, mses = [], []
        for start in range(0, len(obs), batch_size):
            idx = order[start:start + batch_size]
            values, log_prob, _ = policy.evaluate_actions(obs[idx], act[idx])
            nll = -log_prob.mean()
            mse = torch.nn.functional.mse_loss(values.flatten(), ret[idx])
            optimiser.zero_grad()
            (nll + vf_coef * mse).backward()
            optimiser.step()
            nlls.append(nll.item()), mses.append(mse.item())
        if hasattr(policy, "log_std"):
            with torch.no_grad():
                policy.log_std.clamp_(min=min_log_std)
        nll_epoch, mse_epoch = float(np.mean(nlls)), float(np.mean(mses))
        if log:
            log("bc/nll", nll_epoch, epoch)
            log("bc/value_mse", mse_epoch, epoch)
    policy.set_training_mode(False)
    r2_train = r2_score(train.actions, predict_mean(policy, normalise(train.obs)))
    r2_out = float("nan")
    if holdout is not None and len(holdout):
        r2_out = r2_score(holdout.actions, predict_mean(policy, normalise(holdout.obs)))
    if log:
        log("bc/r2_train", r2_train, epochs)
        log("bc/r2_holdout", r2_out, epochs)
    return BCResult(nll_epoch, mse_epoch, r2_train, r2_out, len(train), 0 if holdout is None else len(holdout))


def dagger_beta(beta: float, decay: float, round_index: int) -> float:
    """Probability that the expert's action is applied in DAgger round ``round_index`` (1-based)."""
    if not 0.0 <= beta <= 1.0 or not 0.0 <= decay <= 1.0:
        raise ValueError(f"dagger beta and beta_decay must be in [0, 1], got {beta}, {decay}")
    return beta * decay ** (round_index - 1)
