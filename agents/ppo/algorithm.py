"""BC-regularised PPO: SB3's PPO whose every minibatch gradient also carries a behaviour-cloning term."""

from __future__ import annotations

import numpy as np
import torch
from gymnasium import spaces
from stable_baselines3 import PPO
from stable_baselines3.common.buffers import RolloutBufferSamples
from stable_baselines3.common.utils import explained_variance
from stable_baselines3.common.vec_env import VecEnv, VecNormalize

from agents.ppo.config import TrainConfig, ppo_kwargs


class BCRegularisedPPO(PPO):
    """PPO whose every minibatch gradient also carries lambda_t * grad(BC NLL) on a demo batch.

    lambda_t = bc_coef * max(0, 1 - t / bc_decay_steps): the cloned behaviour anchors the
    first updates and the env reward takes over. ``train`` is SB3's (2.9) update with the BC
    loss backpropagated after the PPO loss's gradient is clipped to max_grad_norm; the sum is
    clipped again. Without demos, or once lambda is 0, it is SB3's update exactly.
    """

    bc_coef: float = 0.0
    bc_decay_steps: int = 1
    bc_batch_size: int = 256

    def set_demos(self, obs: np.ndarray, actions: np.ndarray, coef: float, decay_steps: int, batch_size: int) -> None:
        """Normalised demo observations and their expert actions (not saved with the model)."""
        self._demo_obs = torch.as_tensor(obs, dtype=torch.float32, device=self.device)
        self._demo_act = torch.as_tensor(actions, dtype=torch.float32, device=self.device)
        self.bc_coef, self.bc_decay_steps, self.bc_batch_size = float(coef), max(1, int(decay_steps)), int(batch_size)

    def bc_lambda(self) -> float:
        return self.bc_coef * max(0.0, 1.0 - self.num_timesteps / self.bc_decay_steps)

    def _excluded_save_params(self) -> list[str]:
        return [*super()._excluded_save_params(), "_demo_obs", "_demo_act"]

    def _bc_nll(self, gen: torch.Generator) -> torch.Tensor:
        """Mean negative log-likelihood of a random batch of expert actions under the policy."""
        idx = torch.randint(len(self._demo_obs), (self.bc_batch_size,), generator=gen)
        _, log_prob, _ = self.policy.evaluate_actions(self._demo_obs[idx], self._demo_act[idx])
        return -log_prob.mean()

    def _ppo_loss(self, batch: RolloutBufferSamples, clip_range: float, clip_range_vf: float | None,
                  logs: dict[str, list[float]]) -> tuple[torch.Tensor, np.ndarray]:
        """SB3's clipped-surrogate + value + entropy loss of one minibatch, and its approximate KL."""
        actions = batch.actions
        if isinstance(self.action_space, spaces.Discrete):
            actions = batch.actions.long().flatten()
        values, log_prob, entropy = self.policy.evaluate_actions(batch.observations, actions)
        values = values.flatten()
        advantages = batch.advantages
        if self.normalize_advantage and len(advantages) > 1:  # not for a minibatch of one (SB3 #325)
            advantages = (advantages - advantages.mean()) / (advantages.std() + 1e-8)
        ratio = torch.exp(log_prob - batch.old_log_prob)
        policy_loss_1 = advantages * ratio
        policy_loss_2 = advantages * torch.clamp(ratio, 1 - clip_range, 1 + clip_range)
        policy_loss = -torch.min(policy_loss_1, policy_loss_2).mean()
        logs["policy_gradient_loss"].append(policy_loss.item())
        logs["clip_fraction"].append(torch.mean((torch.abs(ratio - 1) > clip_range).float()).item())
        if clip_range_vf is None:
            values_pred = values
        else:
            values_pred = batch.old_values + torch.clamp(values - batch.old_values, -clip_range_vf, clip_range_vf)
        value_loss = torch.nn.functional.mse_loss(batch.returns, values_pred)
        logs["value_loss"].append(value_loss.item())
        entropy_loss = -torch.mean(-log_prob) if entropy is None else -torch.mean(entropy)
        logs["entropy_loss"].append(entropy_loss.item())
        loss = policy_loss + self.ent_coef * entropy_loss + self.vf_coef * value_loss
        with torch.no_grad():
            log_ratio = log_prob - batch.old_log_prob
            approx_kl = torch.mean((torch.exp(log_ratio) - 1) - log_ratio).cpu().numpy()
        return loss, approx_kl

    def train(self) -> None:
        """One PPO update over the rollout buffer, the BC term in each minibatch's gradient."""
        lam = self.bc_lambda()
        with_bc = lam > 0.0 and getattr(self, "_demo_obs", None) is not None
        self.logger.record("train/bc_lambda", lam)
        self.policy.set_training_mode(True)
        self._update_learning_rate(self.policy.optimizer)
        progress = self._current_progress_remaining
        clip_range = self.clip_range(progress)  # type: ignore[operator]
        clip_range_vf = None if self.clip_range_vf is None else self.clip_range_vf(progress)  # type: ignore[operator]
        gen = torch.Generator().manual_seed(int(self.num_timesteps))
        logs: dict[str, list[float]] = {k: [] for k in ("entropy_loss", "policy_gradient_loss", "value_loss",
                                                         "clip_fraction", "bc_nll")}
        approx_kl_divs: list[np.ndarray] = []
        continue_training = True
        for epoch in range(self.n_epochs):
            approx_kl_divs = []
            for batch in self.rollout_buffer.get(self.batch_size):
                loss, approx_kl = self._ppo_loss(batch, clip_range, clip_range_vf, logs)
                approx_kl_divs.append(approx_kl)
                if self.target_kl is not None and approx_kl > 1.5 * self.target_kl:
                    continue_training = False
                    if self.verbose >= 1:
                        print(f"Early stopping at step {epoch} due to reaching max kl: {approx_kl:.2f}")
                    break
                self.policy.optimizer.zero_grad()
                loss.backward()
                torch.nn.utils.clip_grad_norm_(self.policy.parameters(), self.max_grad_norm)
                if with_bc:
                    nll = self._bc_nll(gen)
                    (lam * nll).backward()
                    torch.nn.utils.clip_grad_norm_(self.policy.parameters(), self.max_grad_norm)
                    logs["bc_nll"].append(nll.item())
                self.policy.optimizer.step()
            self._n_updates += 1
            if not continue_training:
                break
        self._record(logs, approx_kl_divs, loss, clip_range, clip_range_vf, with_bc)

    def _record(self, logs: dict[str, list[float]], approx_kl_divs: list[np.ndarray], loss: torch.Tensor,
                clip_range: float, clip_range_vf: float | None, with_bc: bool) -> None:
        """SB3's ``train/*`` records of an update, and ``train/bc_nll`` when the BC term was on."""
        record = self.logger.record
        for key in ("entropy_loss", "policy_gradient_loss", "value_loss"):
            record(f"train/{key}", np.mean(logs[key]))
        record("train/approx_kl", np.mean(approx_kl_divs))
        record("train/clip_fraction", np.mean(logs["clip_fraction"]))
        record("train/loss", loss.item())
        record("train/explained_variance",
               explained_variance(self.rollout_buffer.values.flatten(), self.rollout_buffer.returns.flatten()))
        if hasattr(self.policy, "log_std"):
            record("train/std", torch.exp(self.policy.log_std).mean().item())
        record("train/n_updates", self._n_updates, exclude="tensorboard")
        record("train/clip_range", clip_range)
        if clip_range_vf is not None:
            record("train/clip_range_vf", clip_range_vf)
        if with_bc:
            record("train/bc_nll", float(np.mean(logs["bc_nll"])) if logs["bc_nll"] else float("nan"))


def build_model(cfg: TrainConfig, venv: VecEnv, tensorboard_log: str | None = None) -> BCRegularisedPPO:
    """A new BCRegularisedPPO of the config's zoo section on ``venv`` (CPU)."""
    return BCRegularisedPPO(cfg.ppo.policy, venv, seed=cfg.training.seed, device="cpu",
                            tensorboard_log=tensorboard_log, verbose=0, **ppo_kwargs(cfg.ppo))


def set_obs_stats(vn: VecNormalize, obs: np.ndarray) -> None:
    """Observation statistics from a sample (the demonstrations), as if VecNormalize had seen it."""
    vn.obs_rms.mean = obs.mean(axis=0).astype(np.float64)
    vn.obs_rms.var = obs.var(axis=0).astype(np.float64)
    vn.obs_rms.count = float(len(obs))
