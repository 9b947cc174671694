"""PPO's training callback (progress, comfort metrics in TensorBoard, checkpoints, Ctrl-C) and the MPC's level."""

from __future__ import annotations

import shutil
from collections import deque
from pathlib import Path
from typing import Any

import numpy as np
from stable_baselines3.common.callbacks import BaseCallback

from agents.ppo.saving import checkpoint_dirs, save_policy
from guide_env import metrics as M

METRIC_KEYS = ("F_dot_rms", "theta_dot_rms", "t_over_Fmax", "n_state_changes")


class TrainingCallback(BaseCallback):
    """Progress bar, per-episode comfort metrics in TensorBoard, atomic checkpoints, Ctrl-C state.

    ``consistent_steps`` is the step count at the last rollout start, where the weights are
    those of every update so far: an interrupted run is saved under that count, so a resume
    recollects the torn rollout instead of skipping it.
    """

    def __init__(self, ckpt_root: Path, every: int, keep: int, total: int, mpc_reference: dict[str, float] | None,
                 window: int = 50) -> None:
        super().__init__()
        self.ckpt_root, self.every, self.keep, self.total = Path(ckpt_root), int(every), int(keep), int(total)
        self.mpc_reference = mpc_reference
        self.episodes: deque[dict[str, Any]] = deque(maxlen=window)
        self.consistent_steps = 0
        self.last_ckpt = 0
        self.bar = None

    def _on_training_start(self) -> None:
        from tqdm import tqdm

        self.consistent_steps = self.last_ckpt = self.model.num_timesteps
        self.bar = tqdm(total=self.total, initial=self.model.num_timesteps, unit="step", desc="ppo", dynamic_ncols=True)

    def _on_rollout_start(self) -> None:
        self.consistent_steps = self.model.num_timesteps
        if self.model.num_timesteps - self.last_ckpt >= self.every:
            self.checkpoint()

    def _on_step(self) -> bool:
        self.bar.update(self.training_env.num_envs)
        for info in self.locals["infos"]:
            if "metrics" in info:
                self.episodes.append({**info["metrics"], "scenario": info.get("scenario_name", "")})
        return True

    def _on_rollout_end(self) -> None:
        if not self.episodes:
            return
        eps = list(self.episodes)
        ok = [e for e in eps if e["success"]]
        log = self.logger.record
        log("episode/success", float(np.mean([e["success"] for e in eps])))
        for name in sorted({e["scenario"] for e in eps}):
            log(f"episode/success_{name}", float(np.mean([e["success"] for e in eps if e["scenario"] == name])))
        for k in ("human_collisions", "robot_collisions", "rope_contacts"):
            log(f"episode/{k}", float(np.mean([e[k] for e in eps])))
        if ok:
            row = np.array([np.mean([e[k] for e in ok]) for k in METRIC_KEYS])
            for k, v in zip(METRIC_KEYS, row):
                log(f"episode/{k}", float(v))
            log("episode/time_to_goal", float(np.mean([e["time_to_goal"] for e in ok])))
            ref = self.mpc_reference
            if ref:
                # TOPSIS of this window's means against the MPC's demo means (1: better on all four).
                mpc_row = np.array([ref[k] for k in METRIC_KEYS])
                log("episode/rci_vs_mpc", float(M.topsis(np.vstack([mpc_row, row]))[1]))
        for k, v in (self.mpc_reference or {}).items():
            log(f"ref/mpc_{k}", float(v))

    def checkpoint(self) -> Path:
        steps = self.model.num_timesteps
        folder = save_policy(self.ckpt_root / f"step_{steps:09d}", self.model, self.model.get_vec_normalize_env())
        self.last_ckpt = steps
        for old in checkpoint_dirs(self.ckpt_root)[: -self.keep]:
            shutil.rmtree(old, ignore_errors=True)
        return folder

    def save_interrupted(self) -> Path:
        self._on_training_end()
        self.model.num_timesteps = self.consistent_steps
        return self.checkpoint()

    def _on_training_end(self) -> None:
        if self.bar is not None:
            self.bar.close()


def mpc_reference(meta: list[dict[str, Any]]) -> dict[str, float] | None:
    """The expert's mean comfort metrics over its successful demo episodes, and its success rate."""
    expert_eps = [m for m in meta if m.get("driver") == "expert"]
    ok = [m["metrics"] for m in expert_eps if m["success"]]
    if not ok:
        return None
    ref = {k: float(np.mean([m[k] for m in ok])) for k in METRIC_KEYS}
    ref["success"] = float(np.mean([m["success"] for m in expert_eps]))
    return ref

