"""PPO on GuideDog-v0, one module a concern.

``config`` the training config (``configs/ppo.yaml``); ``scenario_mix`` the training env drawing
scenarios and seeds; ``algorithm`` BC-regularised PPO; ``saving`` policy folders and
checkpoints; ``callbacks`` TensorBoard, checkpoints and Ctrl-C during training.
"""

from agents.ppo.algorithm import BCRegularisedPPO, build_model, set_obs_stats
from agents.ppo.callbacks import METRIC_KEYS, TrainingCallback, mpc_reference
from agents.ppo.config import (
    ENV_ID,
    HELD_OUT,
    TrainConfig,
    _Linear,  # noqa: F401  (the shipped models' pickled schedules name agents.ppo._Linear)
    load_train_config,
    normalize_kwargs,
    ppo_kwargs,
)
from agents.ppo.saving import checkpoint_dirs, save_policy
from agents.ppo.scenario_mix import ScenarioMixEnv, make_vec_env

__all__ = [
    "ENV_ID", "HELD_OUT", "METRIC_KEYS", "BCRegularisedPPO", "ScenarioMixEnv", "TrainConfig", "TrainingCallback",
    "build_model", "checkpoint_dirs", "load_train_config", "make_vec_env", "mpc_reference", "normalize_kwargs",
    "ppo_kwargs", "save_policy", "set_obs_stats",
]
