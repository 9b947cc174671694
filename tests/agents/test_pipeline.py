"""train.py end to end on a tiny budget: every stage, save, load, and --resume continuing the count."""

from __future__ import annotations

import os
import signal
import textwrap

import gymnasium as gym
import numpy as np
import pytest

import guide_env  # noqa: F401
import train
from agents.learned import PolicyController
from agents.ppo.algorithm import BCRegularisedPPO
from agents.ppo.callbacks import TrainingCallback
from agents.ppo.saving import checkpoint_dirs
from agents.registry import make_controller

TINY = textwrap.dedent("""
    GuideDog-v0:
      n_envs: 1
      n_timesteps: 128
      policy: MlpPolicy
      n_steps: 64
      batch_size: 32
      n_epochs: 1
      learning_rate: lin_3e-4
      policy_kwargs: {net_arch: {pi: [16], vf: [16]}, activation_fn: tanh}
      normalize: {norm_obs: true, norm_reward: false}
      env_kwargs: {episode: {time_limit: 1.5, time_per_metre: 0.0}}
    training: {scenarios: [corridor, l_turn], checkpoint_every: 64, workers: 1}
    demos: {expert: baseline, episodes: 2, scenarios: [corridor]}
    bc: {epochs: 2}
    dagger: {rounds: 1, episodes: 1, epochs: 1, time_limit: 1.5}
    finetune: {bc_decay_steps: 1000}
""")


def _steps(folder) -> int:
    return BCRegularisedPPO.load(folder / "model.zip", device="cpu").num_timesteps


def test_every_stage_then_resume(tmp_path):
    cfg = tmp_path / "tiny.yaml"
    cfg.write_text(TINY)
    out = tmp_path / "run"
    base = ["--config", str(cfg), "--out", str(out)]
    for stage in ("demos", "bc", "dagger", "ppo"):
        assert train.main([*base, "--stage", stage]) == 0, stage
    assert len(list((out / "demos").glob("shard_*.npz"))) == 2
    assert (out / "bc" / "model.zip").exists() and (out / "dagger" / "final" / "model.zip").exists()
    final = out / "ppo" / "final"
    assert _steps(final) == 128
    assert [p.name for p in checkpoint_dirs(out / "ppo" / "checkpoints")] == ["step_000000064"]
    assert (out / "tb").is_dir()

    # Without --resume a finished stage is skipped; with it and a larger budget, the count continues.
    assert train.main([*base, "--stage", "ppo"]) == 0
    assert train.main([*base, "--stage", "ppo", "--resume", "--timesteps", "256"]) == 0
    assert _steps(final) == 256

    assert train.main([*base, "--stage", "ppo", "--from-scratch"]) == 0
    scratch = out / "ppo_scratch" / "final"
    assert _steps(scratch) == 128  # the same PPO budget, without the clone

    for name in (f"ppo:{final}", f"bc:{out / 'dagger' / 'final'}", f"ppo_scratch:{scratch}"):
        controller, overrides = make_controller(name)
        env = gym.make("GuideDog-v0", scenario="corridor", **overrides)
        obs, info = env.reset(seed=1_000_000)
        controller.reset(info["scenario"])
        a1, a2 = controller.act(obs), controller.act(obs)
        env.close()
        assert a1.shape == (4,) and np.all(np.abs(a1) <= 1) and np.array_equal(a1, a2)


def test_ctrl_c_saves_and_resume_continues(tmp_path, monkeypatch):
    """SIGINT mid-rollout saves under the last consistent step count; --resume goes on from it.

    With one env (TINY's n_envs) the env runs in the trainer's process: its factory once set
    SIGINT to ignored there, and Ctrl-C was ignored to the end of training.
    """
    cfg = tmp_path / "tiny.yaml"
    cfg.write_text(TINY.replace("rounds: 1", "rounds: 0"))
    out = tmp_path / "run"
    base = ["--config", str(cfg), "--out", str(out)]
    for stage in ("demos", "bc"):
        assert train.main([*base, "--stage", stage]) == 0
    plain = TrainingCallback._on_step

    def interrupt(self):
        if self.model.num_timesteps >= 100:
            os.kill(os.getpid(), signal.SIGINT)  # Ctrl-C, as the terminal sends it
        return plain(self)

    monkeypatch.setattr(TrainingCallback, "_on_step", interrupt)
    assert train.main([*base, "--stage", "ppo"]) == 130
    saved = checkpoint_dirs(out / "ppo" / "checkpoints")
    assert [p.name for p in saved] == ["step_000000064"] and _steps(saved[-1]) == 64
    monkeypatch.setattr(TrainingCallback, "_on_step", plain)
    with pytest.raises(SystemExit, match="--resume"):
        train.main([*base, "--stage", "ppo"])
    assert train.main([*base, "--stage", "ppo", "--resume"]) == 0
    final = out / "ppo" / "final"
    assert _steps(final) == 128
    assert PolicyController(final).act_flat(np.zeros(67, np.float32)).shape == (4,)
