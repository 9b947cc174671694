"""The training config (``configs/ppo.yaml``): the zoo-style ``GuideDog-v0`` section and the stages'.

The values live in ``configs/ppo.yaml`` alone: these dataclasses declare each key's type and
range, no defaults (but the SB3 keys of the ``GuideDog-v0`` section, where None is "SB3's
default"). A user's file is merged onto the shipped one, every key optional. Every section goes
through ``guide_env.loader.build``, the project's one loader: an unknown key, a value of the
wrong type or outside its declared range is a ``ConfigError`` naming the dotted key
(``GuideDog-v0.n_steps: must be a number, got 'abc'``), and so is malformed YAML.
"""

from __future__ import annotations

import inspect
import math
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import torch
from stable_baselines3.common.policies import ActorCriticPolicy

from guide_env.config import CONFIG_DIR, load_env_config
from guide_env.loader import ConfigError, build, merge, param, read_yaml

ENV_ID = "GuideDog-v0"
HELD_OUT = ("paper_route", "paper_route_v2")
ACTIVATIONS = {"tanh": torch.nn.Tanh, "relu": torch.nn.ReLU, "elu": torch.nn.ELU}
# What ActorCriticPolicy takes besides the spaces and the schedule SB3 passes itself.
POLICY_KEYS = frozenset(inspect.signature(ActorCriticPolicy.__init__).parameters) - {
    "self", "observation_space", "action_space", "lr_schedule"}
NORMALIZE_FLAGS, NORMALIZE_NUMBERS = ("norm_obs", "norm_reward"), ("clip_obs", "clip_reward", "gamma", "epsilon")
SCHEDULE = "a number > 0 or lin_NUMBER (rl-zoo's schedule from NUMBER down to 0)"


# -------------------------------------------------------------------------------- checks
def _controller_problem(name: Any) -> str | None:
    from agents.registry import REGISTRY

    base = name.partition(":")[0] if isinstance(name, str) else name
    return None if base in REGISTRY else f"must be a controller of agents/registry.py ({', '.join(REGISTRY)})"


def _controllers_problem(names: list[str]) -> str | None:
    return next((p for p in map(_controller_problem, names) if p), None)


def _nonempty(items: list[Any]) -> str | None:
    return None if items else "must name at least one"


def _mapping(value: Any) -> str | None:
    return None if isinstance(value, Mapping) else "must be a mapping"


def _policy_kwargs_problem(value: Any) -> str | None:
    if not isinstance(value, Mapping):
        return "must be a mapping"
    unknown = set(value) - POLICY_KEYS
    if unknown:
        return f"has unknown keys {sorted(unknown)}; ActorCriticPolicy takes {sorted(POLICY_KEYS)}"
    if "activation_fn" in value and value["activation_fn"] not in ACTIVATIONS:
        return f"activation_fn must be one of {sorted(ACTIVATIONS)}"
    return None


def _normalize_problem(value: Any) -> str | None:
    if isinstance(value, bool):
        return None
    if not isinstance(value, Mapping):
        return "must be true, false or a mapping of VecNormalize's arguments"
    unknown = set(value) - {*NORMALIZE_FLAGS, *NORMALIZE_NUMBERS}
    if unknown:
        return f"has unknown keys {sorted(unknown)}; allowed: {sorted({*NORMALIZE_FLAGS, *NORMALIZE_NUMBERS})}"
    for k, v in value.items():
        if k in NORMALIZE_FLAGS and not isinstance(v, bool):
            return f"{k} must be true or false"
        if k in NORMALIZE_NUMBERS and (isinstance(v, bool) or not isinstance(v, (int, float)) or not v > 0):
            return f"{k} must be a number > 0"
    return None


def _schedule_problem(value: Any) -> str | None:
    if value is None:
        return None
    try:
        schedule(value)
    except ConfigError as e:
        return str(e)
    return None


@dataclass(frozen=True)
class _Linear:
    """rl-zoo's ``lin_X``: X times the remaining progress (1 at the start, 0 at the end)."""

    start: float

    def __call__(self, progress_remaining: float) -> float:
        return progress_remaining * self.start


def schedule(value: float | str) -> float | _Linear:
    """A learning rate or clip range of the config: a number, or ``lin_X`` (rl-zoo's linear schedule)."""
    linear = isinstance(value, str) and value.startswith("lin_")
    try:
        start = float(value[4:] if linear else value)  # type: ignore[index]
    except (TypeError, ValueError):
        raise ConfigError(f"must be {SCHEDULE}") from None
    if isinstance(value, bool) or not (math.isfinite(start) and start > 0):
        raise ConfigError(f"must be {SCHEDULE}")
    return _Linear(start) if linear else start


# ------------------------------------------------------------------------------ sections
@dataclass
class PPOSection:
    """The ``GuideDog-v0`` section (rl-baselines3-zoo's shape); a PPO key (``SB3_KEYS``) left out,
    or null, keeps SB3's default."""

    n_timesteps: int = param(ge=1)
    n_envs: int = param(ge=1)
    policy: str = param(choices=("MlpPolicy",))  # the observation is flat
    policy_kwargs: dict[str, Any] = param(check=_policy_kwargs_problem)
    normalize: Any = param(check=_normalize_problem)
    env_kwargs: dict[str, Any] = param(check=_mapping)
    n_steps: int | None = param(None, ge=2)
    batch_size: int | None = param(None, ge=2)
    n_epochs: int | None = param(None, ge=1)
    gamma: float | None = param(None, gt=0, le=1)
    gae_lambda: float | None = param(None, ge=0, le=1)
    learning_rate: Any = param(None, check=_schedule_problem)
    clip_range: Any = param(None, check=_schedule_problem)
    ent_coef: float | None = param(None, ge=0)
    vf_coef: float | None = param(None, ge=0)
    max_grad_norm: float | None = param(None, gt=0)
    target_kl: float | None = param(None, gt=0)


SB3_KEYS = ("n_steps", "batch_size", "n_epochs", "gamma", "gae_lambda", "learning_rate", "clip_range", "ent_coef",
            "vf_coef", "max_grad_norm", "target_kl")


@dataclass
class TrainingConfig:
    scenarios: list[str] = param(check=_nonempty)
    train_seeds: tuple[int, int]
    office_pool: int = param(ge=1)  # random_office maps per training env (generating one costs seconds)
    shield: bool  # PPO's actions pass the learned controllers' braking shield
    # single: n_envs GuideDog-v0 processes; vector: one batched env of n_envs (guide_env/vector_env.py)
    backend: str = param(choices=("single", "vector"))
    eval_seed: int = param(ge=0)
    eval_scenarios: list[str] = param(check=_nonempty)
    eval_episodes: int = param(ge=1)
    eval_controllers: list[str] = param(check=_controllers_problem)
    seed: int
    checkpoint_every: int = param(ge=1)
    keep_checkpoints: int = param(ge=1)
    workers: int = param(ge=1)


@dataclass
class DemoConfig:
    expert: str = param(check=_controller_problem)
    episodes: int = param(ge=1)
    episodes_per_shard: int = param(ge=1)
    scenarios: list[str] | None  # null: training.scenarios (the MPC is slow on random_office)


@dataclass
class BCConfig:
    epochs: int = param(ge=1)
    batch_size: int = param(ge=1)
    learning_rate: float = param(gt=0)
    vf_coef: float = param(ge=0)
    holdout: float = param(ge=0, lt=1)
    min_log_std: float  # keep some exploration noise for PPO fine-tuning


@dataclass
class DaggerConfig:
    rounds: int = param(ge=0)
    episodes: int = param(ge=1)
    beta: float = param(ge=0, le=1)  # probability that the expert's action is applied in round 1 ...
    beta_decay: float = param(ge=0, le=1)  # ... times this per further round
    epochs: int = param(ge=1)
    time_limit: float = param(gt=0)  # s: a policy that stalls must not cost the expert minutes of labelling


@dataclass
class FinetuneConfig:
    bc_coef: float = param(ge=0)  # lambda at step 0 of PPO, decaying linearly ...
    bc_decay_steps: int = param(ge=1)  # ... to 0 here
    bc_batch_size: int = param(ge=1)


@dataclass
class TrainConfig:
    ppo: PPOSection
    training: TrainingConfig
    demos: DemoConfig
    bc: BCConfig
    dagger: DaggerConfig
    finetune: FinetuneConfig

    @property
    def env_kwargs(self) -> dict[str, Any]:
        return dict(self.ppo.env_kwargs)


SECTIONS = {"training": TrainingConfig, "demos": DemoConfig, "bc": BCConfig, "dagger": DaggerConfig,
            "finetune": FinetuneConfig}


DEFAULT_CONFIG = CONFIG_DIR / "ppo.yaml"


def load_train_config(path: str | Path | None = None) -> TrainConfig:
    """``configs/ppo.yaml``, the file ``path`` (every key optional) merged onto it; a
    ``ConfigError`` names what is wrong. A fresh, mutable config on every call."""
    data = read_yaml(DEFAULT_CONFIG, "training config")
    if path:
        user = read_yaml(path, "training config")
        unknown = set(user) - {ENV_ID, *SECTIONS}
        if unknown:
            raise ConfigError(f"training config {path}: unknown sections {sorted(unknown)}; allowed: {[ENV_ID, *SECTIONS]}")
        data = merge(data, user)
    cfg = TrainConfig(build(PPOSection, data.get(ENV_ID), f"{ENV_ID}."),
                      *(build(cls, data.get(key), f"{key}.") for key, cls in SECTIONS.items()))
    t = cfg.training
    leaked = set(t.scenarios) & set(HELD_OUT)
    if leaked:
        raise ConfigError(f"training.scenarios must not include the held-out {sorted(leaked)}")
    lo, hi = t.train_seeds
    if not 0 <= lo < hi <= t.eval_seed:
        raise ConfigError(f"training.train_seeds {lo, hi} must be a range below training.eval_seed {t.eval_seed}")
    if t.backend == "vector" and t.shield:
        raise ConfigError("training.shield: the braking shield runs per env on GuideDog-v0; with training.backend "
                          "vector set training.shield: false")
    _check_env_kwargs(cfg)
    return cfg


def _check_env_kwargs(cfg: TrainConfig) -> None:
    """The env settings and every scenario named, as GuideDog-v0 will read them."""
    named = {"training.scenarios": cfg.training.scenarios, "training.eval_scenarios": cfg.training.eval_scenarios,
             "demos.scenarios": cfg.demos.scenarios or []}
    try:
        load_env_config(None, **cfg.env_kwargs)
    except ConfigError as e:
        raise ConfigError(f"{ENV_ID}.env_kwargs.{e}") from None
    for key, scenarios in named.items():
        for i, name in enumerate(scenarios):
            try:
                load_env_config(None, **{**cfg.env_kwargs, "scenario": name})
            except ConfigError as e:
                raise ConfigError(f"{key}[{i}] {name!r}: {e}") from None


def ppo_kwargs(ppo: PPOSection) -> dict[str, Any]:
    """PPO(...) keyword arguments of the zoo section (only the keys it gives, schedules built)."""
    kw = {k: getattr(ppo, k) for k in SB3_KEYS if getattr(ppo, k) is not None}
    for k in ("learning_rate", "clip_range"):
        if k in kw:
            kw[k] = schedule(kw[k])
    pk = dict(ppo.policy_kwargs)
    if "activation_fn" in pk:
        pk["activation_fn"] = ACTIVATIONS[pk["activation_fn"]]
    kw["policy_kwargs"] = pk
    return kw


def normalize_kwargs(cfg: TrainConfig) -> dict[str, Any]:
    """VecNormalize(...) keyword arguments of ``normalize`` (true/false: observations and rewards both)."""
    norm = cfg.ppo.normalize
    return dict(norm) if isinstance(norm, Mapping) else {"norm_obs": bool(norm), "norm_reward": bool(norm)}
