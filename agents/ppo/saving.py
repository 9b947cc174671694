"""Policy folders on disk: what agents/learned.py loads, written atomically; the checkpoints of a run."""

from __future__ import annotations

import pickle
from pathlib import Path

from stable_baselines3 import PPO
from stable_baselines3.common.vec_env import VecNormalize

from agents.learned import MODEL_FILE, NORM_FILE
from guide_env.fileio import atomic_write


def save_policy(folder: str | Path, model: PPO, vn: VecNormalize) -> Path:
    """A policy folder (agents/learned.py reads it); the model last, so its presence means complete."""
    folder = Path(folder)
    atomic_write(folder / NORM_FILE, lambda f: pickle.dump(vn, f))
    atomic_write(folder / MODEL_FILE, lambda f: model.save(f))
    return folder


def checkpoint_dirs(root: str | Path) -> list[Path]:
    """Complete checkpoints under ``root``, oldest first."""
    root = Path(root)
    return sorted(p for p in root.glob("step_*") if (p / MODEL_FILE).exists() and (p / NORM_FILE).exists())
