"""PPO on GuideDog-v0: the training config, the scenario-mixing env, BC-regularised PPO, callbacks.

Training never sees ``paper_route`` or the evaluation seeds: every episode draws a scenario
from ``training.scenarios`` and an episode seed from ``training.train_seeds`` ([lo, hi)),
while evaluation uses seeds from ``training.eval_seed`` (1_000_000 by default) upward.
"""

from __future__ import annotations

import pickle
import shutil
import signal
from collections import deque
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch
import yaml
from stable_baselines3 import PPO
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.vec_env import (
    DummyVecEnv,
    SubprocVecEnv,
    VecEnv,
    VecNormalize,
)

import guide_env  # noqa: F401  (registers GuideDog-v0)
from agents.learned import MODEL_FILE, NORM_FILE, flat_space, flatten_observation
from agents.shield import BrakingShield
from guide_env import metrics as M
from guide_env.config import build, load_env_config
from guide_env.fileio import atomic_write
from guide_env.maps import MapError
from guide_env.planning import PlanningError

ENV_ID = "GuideDog-v0"
HELD_OUT = ("paper_route",)
METRIC_KEYS = ("F_dot_rms", "theta_dot_rms", "t_over_Fmax", "n_state_changes")
MAX_DRAWS = 50
ACTIVATIONS = {"tanh": torch.nn.Tanh, "relu": torch.nn.ReLU, "elu": torch.nn.ELU}


# ----------------------------------------------------------------------------------- config
@dataclass
class TrainingConfig:
    scenarios: list[str] = field(default_factory=lambda: ["corridor", "l_turn", "doorway", "random_office"])
    train_seeds: tuple[int, int] = (0, 100_000)
    office_pool: int = 8  # random_office maps per training env (generating one costs seconds)
    shield: bool = True  # PPO's actions pass the learned controllers' braking shield
    eval_seed: int = 1_000_000
    eval_scenarios: list[str] = field(default_factory=lambda: ["corridor", "l_turn", "doorway", "random_office"])
    eval_episodes: int = 4
    eval_controllers: list[str] = field(default_factory=lambda: ["mpc", "elastic", "inelastic"])
    seed: int = 0
    checkpoint_every: int = 20_000
    keep_checkpoints: int = 2
    workers: int = 2


@dataclass
class DemoConfig:
    expert: str = "mpc"
    episodes: int = 40
    episodes_per_shard: int = 1
    scenarios: list[str] | None = None  # default: training.scenarios (the MPC is slow on random_office)


@dataclass
class BCConfig:
    epochs: int = 30
    batch_size: int = 256
    learning_rate: float = 1e-3
    vf_coef: float = 0.5
    holdout: float = 0.1
    min_log_std: float = -1.6  # keep some exploration noise for PPO fine-tuning


@dataclass
class DaggerConfig:
    rounds: int = 2
    episodes: int = 12
    beta: float = 0.0  # probability that the expert's action is applied in round 1 ...
    beta_decay: float = 0.5  # ... times this per further round
    epochs: int = 15
    time_limit: float = 60.0  # s: a policy that stalls must not cost the expert minutes of labelling


@dataclass
class FinetuneConfig:
    bc_coef: float = 1.0  # lambda at step 0 of PPO, decaying linearly ...
    bc_decay_steps: int = 100_000  # ... to 0 here
    bc_batch_size: int = 256


@dataclass
class TrainConfig:
    ppo: dict[str, Any]
    training: TrainingConfig
    demos: DemoConfig
    bc: BCConfig
    dagger: DaggerConfig
    finetune: FinetuneConfig

    @property
    def env_kwargs(self) -> dict[str, Any]:
        return dict(self.ppo.get("env_kwargs") or {})


PPO_KEYS = {
    "n_envs", "n_timesteps", "policy", "n_steps", "batch_size", "n_epochs", "gamma", "gae_lambda", "learning_rate",
    "clip_range", "ent_coef", "vf_coef", "max_grad_norm", "target_kl", "policy_kwargs", "normalize", "env_kwargs",
}


def load_train_config(path: str | Path) -> TrainConfig:
    """Parse ``configs/ppo.yaml``: the zoo-style ``GuideDog-v0`` section plus the stage sections."""
    data = yaml.safe_load(Path(path).read_text())
    if not isinstance(data, dict) or ENV_ID not in data:
        raise ValueError(f"{path}: expected a mapping with a {ENV_ID!r} section (rl-baselines3-zoo shape)")
    unknown = set(data) - {ENV_ID, "training", "demos", "bc", "dagger", "finetune"}
    if unknown:
        raise ValueError(f"{path}: unknown sections {sorted(unknown)}")
    ppo = dict(data[ENV_ID])
    bad = set(ppo) - PPO_KEYS
    if bad:
        raise ValueError(f"{path}: unknown {ENV_ID} keys {sorted(bad)}; allowed: {sorted(PPO_KEYS)}")
    cfg = TrainConfig(ppo, build(TrainingConfig, data.get("training"), "training."), build(DemoConfig, data.get("demos"), "demos."),
                      build(BCConfig, data.get("bc"), "bc."), build(DaggerConfig, data.get("dagger"), "dagger."),
                      build(FinetuneConfig, data.get("finetune"), "finetune."))
    leaked = set(cfg.training.scenarios) & set(HELD_OUT)
    if leaked:
        raise ValueError(f"training.scenarios must not include the held-out {sorted(leaked)}")
    lo, hi = cfg.training.train_seeds
    if not 0 <= lo < hi <= cfg.training.eval_seed:
        raise ValueError(f"training.train_seeds {lo, hi} must be a range below training.eval_seed {cfg.training.eval_seed}")
    return cfg


def _schedule(value: Any) -> Any:
    """rl-zoo's ``lin_X``: X times the remaining progress (1 at the start, 0 at the end)."""
    if isinstance(value, str) and value.startswith("lin_"):
        start = float(value[4:])
        return _Linear(start)
    return float(value)


@dataclass(frozen=True)
class _Linear:
    start: float

    def __call__(self, progress_remaining: float) -> float:
        return progress_remaining * self.start


def ppo_kwargs(ppo: dict[str, Any]) -> dict[str, Any]:
    """PPO(...) keyword arguments of the zoo section."""
    skip = {"n_envs", "n_timesteps", "policy", "normalize", "env_kwargs", "policy_kwargs"}
    kw = {k: v for k, v in ppo.items() if k not in skip}
    for k in ("learning_rate", "clip_range"):
        if k in kw:
            kw[k] = _schedule(kw[k])
    pk = dict(ppo.get("policy_kwargs") or {})
    if "activation_fn" in pk:
        name = pk["activation_fn"]
        if name not in ACTIVATIONS:
            raise ValueError(f"policy_kwargs.activation_fn must be one of {sorted(ACTIVATIONS)}, got {name!r}")
        pk["activation_fn"] = ACTIVATIONS[name]
    kw["policy_kwargs"] = pk
    return kw


# ------------------------------------------------------------------------------ environments
class ScenarioMixEnv(gym.Env):
    """GuideDog-v0 (flat) drawing a training scenario and episode seed at every reset.

    One GuideEnv per map is kept, so built worlds are reused. ``random_office`` draws from a
    pool of ``office_pool`` offices (seeds from the training range, drawn by this env's
    stream): generating an office costs up to ~10 s, longer than most episodes. An office
    without a feasible reference path is replaced in the pool. With ``shield`` the actions
    pass the :class:`~agents.shield.BrakingShield`, as the learned controllers' do, so PPO
    learns in the loop it is deployed in.
    """

    def __init__(self, scenarios: list[str], seed_range: tuple[int, int], env_kwargs: dict[str, Any] | None = None,
                 office_pool: int = 8, shield: bool = False) -> None:
        if not scenarios:
            raise ValueError("scenarios is empty; name at least one training scenario")
        if office_pool < 1:
            raise ValueError(f"office_pool must be >= 1, got {office_pool}")
        self.scenarios, self.seed_range, self.office_pool = list(scenarios), tuple(seed_range), int(office_pool)
        # dict observations inside: the shield needs the pose, the policy gets them flattened
        self.env_kwargs = {**(env_kwargs or {}), "obs_mode": "dict"}
        self.envs: dict[str, gym.Env] = {}
        self.offices: list[str] = []
        self.space = flat_space(load_env_config(None, **self.env_kwargs))
        self.observation_space = gym.spaces.flatten_space(self.space)
        self.use_shield = shield
        self.shield: BrakingShield | None = None
        self.last_obs: dict[str, np.ndarray] = {}
        self.action_space = gym.spaces.Box(-1.0, 1.0, (4,), dtype=np.float32)
        self.current: gym.Env | None = None
        self.current_name = ""
        self.skipped = 0

    def _map(self, name: str, rng: np.random.Generator) -> str:
        if name != "random_office":
            return name
        while len(self.offices) < self.office_pool:
            self.offices.append(f"random_office:{int(rng.integers(*self.seed_range))}")
        return self.offices[int(rng.integers(len(self.offices)))]

    def _env(self, key: str) -> gym.Env:
        if key not in self.envs:
            self.envs[key] = gym.make(ENV_ID, **{**self.env_kwargs, "scenario": key}).unwrapped
        return self.envs[key]

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        for _ in range(MAX_DRAWS):
            name = self.scenarios[int(self.np_random.integers(len(self.scenarios)))]
            key = self._map(name, self.np_random)
            episode_seed = int(self.np_random.integers(*self.seed_range))
            try:
                self.current, self.current_name = self._env(key), name
                self.last_obs, info = self.current.reset(seed=episode_seed)
            except (PlanningError, MapError):
                # An office with no reference path the robot can follow: replace it in the pool.
                self.skipped += 1
                if key in self.offices:
                    self.offices.remove(key)
                    env = self.envs.pop(key, None)
                    if env is not None:
                        env.close()
                continue
            self.shield = BrakingShield(info["scenario"]) if self.use_shield else None
            return self._flat(), {**info, "scenario_name": name, "map": key, "skipped_seeds": self.skipped}
        raise RuntimeError(f"{MAX_DRAWS} scenario draws in a row had no feasible reference path; check training.scenarios")

    def step(self, action):
        if self.shield is not None:
            action = self.shield(action, self.last_obs)  # its ActionScale clips to the box
        self.last_obs, reward, terminated, truncated, info = self.current.step(action)
        if terminated or truncated:
            info["scenario_name"] = self.current_name
            info["shield_interventions"] = self.shield.interventions if self.shield else 0
        return self._flat(), reward, terminated, truncated, info

    def _flat(self) -> np.ndarray:
        return flatten_observation(self.last_obs, self.space)

    def close(self) -> None:
        for env in self.envs.values():
            env.close()


def _env_thunk(scenarios: list[str], seed_range: tuple[int, int], env_kwargs: dict[str, Any], office_pool: int,
               shield: bool):
    def make() -> gym.Env:
        # Ctrl-C is the trainer's to handle (it saves); a worker dying first would break the pipes.
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        return Monitor(ScenarioMixEnv(scenarios, seed_range, env_kwargs, office_pool, shield))

    return make


def make_vec_env(cfg: TrainConfig, n_envs: int) -> VecEnv:
    """n_envs training envs (subprocesses when more than one); not normalised."""
    if n_envs < 1:
        raise ValueError(f"n_envs must be >= 1, got {n_envs}")
    t = cfg.training
    thunks = [_env_thunk(t.scenarios, t.train_seeds, cfg.env_kwargs, t.office_pool, t.shield) for _ in range(n_envs)]
    return SubprocVecEnv(thunks, start_method="spawn") if n_envs > 1 else DummyVecEnv(thunks)


def normalize_kwargs(cfg: TrainConfig) -> dict[str, Any]:
    norm = cfg.ppo.get("normalize", True)
    kw = dict(norm) if isinstance(norm, dict) else {"norm_obs": bool(norm), "norm_reward": bool(norm)}
    unknown = set(kw) - {"norm_obs", "norm_reward", "clip_obs", "clip_reward", "gamma", "epsilon"}
    if unknown:
        raise ValueError(f"normalize: unknown keys {sorted(unknown)}")
    return kw


def set_obs_stats(vn: VecNormalize, obs: np.ndarray) -> None:
    """Observation statistics from a sample (the demonstrations), as if VecNormalize had seen it."""
    vn.obs_rms.mean = obs.mean(axis=0).astype(np.float64)
    vn.obs_rms.var = obs.var(axis=0).astype(np.float64)
    vn.obs_rms.count = float(len(obs))


# ------------------------------------------------------------------------------- the algorithm
class BCRegularisedPPO(PPO):
    """PPO whose every minibatch gradient also carries lambda_t * grad(BC NLL) on a demo batch.

    lambda_t = bc_coef * max(0, 1 - t / bc_decay_steps): the cloned behaviour anchors the
    first updates and the env reward takes over. The sum is clipped to max_grad_norm again.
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

    def train(self) -> None:
        lam = self.bc_lambda()
        demo_obs = getattr(self, "_demo_obs", None)
        self.logger.record("train/bc_lambda", lam)
        if lam <= 0.0 or demo_obs is None:
            return super().train()
        opt, gen = self.policy.optimizer, torch.Generator().manual_seed(int(self.num_timesteps))
        plain_step, nll_log = opt.step, []

        def step(closure=None):
            idx = torch.randint(len(demo_obs), (self.bc_batch_size,), generator=gen)
            _, log_prob, _ = self.policy.evaluate_actions(demo_obs[idx], self._demo_act[idx])
            nll = -log_prob.mean()
            (lam * nll).backward()
            torch.nn.utils.clip_grad_norm_(self.policy.parameters(), self.max_grad_norm)
            nll_log.append(nll.item())
            return plain_step(closure)

        opt.step = step
        try:
            super().train()
        finally:
            del opt.step  # back to the class's method
        self.logger.record("train/bc_nll", float(np.mean(nll_log)) if nll_log else float("nan"))


def build_model(cfg: TrainConfig, venv: VecEnv, tensorboard_log: str | None = None) -> BCRegularisedPPO:
    return BCRegularisedPPO(cfg.ppo.get("policy", "MlpPolicy"), venv, seed=cfg.training.seed, device="cpu",
                            tensorboard_log=tensorboard_log, verbose=0, **ppo_kwargs(cfg.ppo))


# ------------------------------------------------------------------------------- saving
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

