"""Expert demonstrations: labelled episodes in compressed, resumable ``.npz`` shards.

One episode runs the env in Dict mode; the expert sees the Dict observation and the policy
(when one drives, as in DAgger) sees the same state flattened exactly as ``obs_mode="flat"``
does. Every step records the flat observation, the expert's normalised action (the label) and
the env reward. A shard ``shard_NNNNN.npz`` holds:

    obs (N, D) float32, actions (N, 4) float32, rewards (N,) float32, episode (N,) int32,
    meta: a JSON string, one entry per episode: scenario, seed, expert, steps, success,
          terminated, metrics, driver ("expert" or the policy folder) and beta

Shards are written atomically and a finished shard is never redone, so an interrupted
generation resumes by running the same call again. Workers are local spawn processes, or Ray
tasks (``use_ray=True``; ``ray_address`` joins a cluster).
"""

from __future__ import annotations

import dataclasses
import io
import json
import multiprocessing as mp
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from guide_env.fileio import atomic_write

SHARD_GLOB = "shard_*.npz"


@dataclass(frozen=True)
class Job:
    """One episode to run: where, on which seed, who labels and who drives."""

    scenario: str
    seed: int
    expert: str = "mpc"
    driver: str | None = None  # policy folder; None: the expert drives
    beta: float = 1.0  # probability that the expert's action is applied when a driver is set
    env_kwargs: tuple[tuple[str, Any], ...] = ()


@dataclass
class Demos:
    """Concatenated demonstrations (steps) and their per-episode metadata."""

    obs: np.ndarray
    actions: np.ndarray
    rewards: np.ndarray
    episode: np.ndarray
    meta: list[dict[str, Any]]

    def __len__(self) -> int:
        return len(self.actions)

    def returns(self, gamma: float) -> np.ndarray:
        """Discounted Monte-Carlo return of every step, within its episode."""
        out = np.zeros(len(self.rewards), dtype=np.float64)
        acc, prev = 0.0, None
        for i in range(len(self.rewards) - 1, -1, -1):
            if self.episode[i] != prev:
                acc, prev = 0.0, self.episode[i]
            acc = float(self.rewards[i]) + gamma * acc
            out[i] = acc
        return out.astype(np.float32)

    def split(self, holdout: float, rng: np.random.Generator) -> tuple[Demos, Demos]:
        """(train, held-out) by whole episodes; at least one episode on each side when there are two."""
        ids = np.unique(self.episode)
        n_out = min(len(ids) - 1, max(1, round(holdout * len(ids)))) if len(ids) > 1 else 0
        out_ids = set(rng.choice(ids, size=n_out, replace=False).tolist()) if n_out else set()
        mask = np.array([e in out_ids for e in self.episode], dtype=bool)
        return self._subset(~mask), self._subset(mask)

    def _subset(self, mask: np.ndarray) -> Demos:
        keep = set(np.unique(self.episode[mask]).tolist())
        return Demos(self.obs[mask], self.actions[mask], self.rewards[mask], self.episode[mask],
                     [m for m in self.meta if m["episode"] in keep])


def concat(parts: Iterable[Demos]) -> Demos:
    """One Demos of several, episode ids renumbered so they stay unique."""
    obs, act, rew, ep, meta, offset = [], [], [], [], [], 0
    for d in parts:
        if len(d) == 0:
            continue
        ids = {old: offset + i for i, old in enumerate(np.unique(d.episode).tolist())}
        obs.append(d.obs), act.append(d.actions), rew.append(d.rewards)
        ep.append(np.array([ids[e] for e in d.episode.tolist()], dtype=np.int32))
        meta += [{**m, "episode": ids[m["episode"]]} for m in d.meta if m["episode"] in ids]
        offset += len(ids)
    if not obs:
        raise ValueError("no demonstration steps to concatenate; generate demos first (train.py --stage demos)")
    return Demos(np.concatenate(obs), np.concatenate(act), np.concatenate(rew), np.concatenate(ep), meta)


# ------------------------------------------------------------------------ experts and episodes
def make_expert(name: str):
    """The labelling controller and its env overrides.

    ``mpc`` runs without its identification manoeuvre (prior alpha, beta): the demonstrations
    teach guidance, and the manoeuvre's actions depend on its own fit, which the observation
    does not show.
    """
    from agents.registry import REGISTRY, make_controller, parse_name

    base, _ = parse_name(name)
    if base == "mpc":
        from mpc_baseline.controller import MPCController

        mpc = MPCController()
        off = dataclasses.replace(mpc.config.identification, enabled=False)
        return MPCController(dataclasses.replace(mpc.config, identification=off)), dict(REGISTRY["mpc"].env_overrides)
    return make_controller(name)


def run_episode(job: Job) -> Demos:
    """Run one labelled episode (see the module docstring)."""
    import gymnasium as gym
    from gymnasium import spaces

    import guide_env  # noqa: F401  (registers GuideDog-v0)
    from guide_env.controller import ControllerStepper
    from guide_env.observation import FLAT_KEYS

    expert, overrides = make_expert(job.expert)
    env = gym.make("GuideDog-v0", **{**dict(job.env_kwargs), **overrides, "scenario": job.scenario, "obs_mode": "dict"})
    driver = None
    if job.driver:
        from agents.learned import PolicyController  # torch only where a policy drives

        driver = PolicyController(job.driver)
    rng = np.random.default_rng([job.seed, 7])
    obs_l, act_l, rew_l = [], [], []
    try:
        labeller = ControllerStepper.for_env(expert, env)  # the expert's identified human_params reach the UKF
        obs, info = env.reset(seed=job.seed)
        labeller.reset(info["scenario"])
        if driver is not None:
            driver.reset(info["scenario"])
        full = env.unwrapped.observation_space
        space = spaces.Dict({k: full[k] for k in FLAT_KEYS})  # what the env's flat mode flattens
        while True:
            flat = np.asarray(spaces.flatten(space, {k: obs[k] for k in FLAT_KEYS}), dtype=np.float32)
            label = np.asarray(labeller.act(obs), dtype=np.float32)
            use_expert = driver is None or rng.random() < job.beta
            action = label if use_expert else driver.act(obs)
            obs_l.append(flat), act_l.append(label)
            obs, reward, terminated, truncated, step_info = env.step(action)
            rew_l.append(reward)
            if terminated or truncated:
                break
    finally:
        env.close()
    metrics = {k: float(v) for k, v in step_info["metrics"].items()}
    meta = {"episode": 0, "scenario": job.scenario, "seed": job.seed, "expert": job.expert, "steps": len(act_l),
            "success": bool(metrics["success"]), "terminated": bool(terminated), "metrics": metrics,
            "driver": job.driver or "expert", "beta": job.beta}
    return Demos(np.array(obs_l, dtype=np.float32), np.array(act_l, dtype=np.float32),
                 np.array(rew_l, dtype=np.float32), np.zeros(len(act_l), dtype=np.int32), [meta])


# ------------------------------------------------------------------------------ shards on disk
def save_shard(path: str | Path, demos: Demos) -> None:
    buf = io.BytesIO()
    np.savez_compressed(buf, obs=demos.obs, actions=demos.actions, rewards=demos.rewards, episode=demos.episode,
                        meta=np.array(json.dumps(demos.meta)))
    atomic_write(path, lambda f: f.write(buf.getvalue()))


def load_shard(path: str | Path) -> Demos:
    with np.load(path, allow_pickle=False) as z:
        return Demos(z["obs"], z["actions"], z["rewards"], z["episode"], json.loads(str(z["meta"])))


def load_demos(folder: str | Path) -> Demos:
    """Every shard in ``folder`` (in shard order) as one Demos."""
    paths = sorted(Path(folder).glob(SHARD_GLOB))
    if not paths:
        raise FileNotFoundError(f"no demonstration shards ({SHARD_GLOB}) in {folder}; run train.py --stage demos first")
    return concat(load_shard(p) for p in paths)


def plan_jobs(scenarios: list[str], episodes: int, seed_range: tuple[int, int], rng: np.random.Generator,
              expert: str = "mpc", env_kwargs: dict[str, Any] | None = None, driver: str | None = None,
              beta: float = 1.0) -> list[Job]:
    """``episodes`` jobs: scenarios in turn, seeds drawn without repeats from [lo, hi)."""
    if episodes < 1:
        raise ValueError(f"episodes must be >= 1, got {episodes}")
    if not scenarios:
        raise ValueError("scenarios is empty; name at least one (corridor, l_turn, doorway, random_office)")
    lo, hi = seed_range
    seeds = rng.choice(np.arange(lo, hi), size=episodes, replace=False)
    kw = tuple(sorted((env_kwargs or {}).items()))
    return [Job(scenarios[i % len(scenarios)], int(s), expert, driver, beta, kw) for i, s in enumerate(seeds)]


def _shard_task(args: tuple[list[Job], str]) -> str:
    jobs, path = args
    save_shard(path, concat(run_episode(j) for j in jobs))
    return path


def generate(folder: str | Path, jobs: list[Job], workers: int = 2, episodes_per_shard: int = 1,
             use_ray: bool = False, ray_address: str | None = None,
             progress: Callable[[int, int], None] | None = None) -> list[Path]:
    """Run ``jobs`` into shards under ``folder``, skipping shards already there; the shard paths.

    The split of jobs into shards is fixed by their order, so resuming with the same jobs
    redoes only the missing shards.
    """
    if workers < 1 or episodes_per_shard < 1:
        raise ValueError(f"workers and episodes_per_shard must be >= 1, got {workers}, {episodes_per_shard}")
    folder = Path(folder)
    chunks = [jobs[i:i + episodes_per_shard] for i in range(0, len(jobs), episodes_per_shard)]
    paths = [folder / f"shard_{k:05d}.npz" for k in range(len(chunks))]
    todo = [(c, str(p)) for c, p in zip(chunks, paths) if not p.exists()]
    done = len(chunks) - len(todo)
    if progress:
        progress(done, len(chunks))
    if todo:
        results = _run_ray(todo, workers, ray_address) if use_ray else _run_local(todo, workers)
        for _ in results:
            done += 1
            if progress:
                progress(done, len(chunks))
    return paths


def _run_local(todo: list[tuple[list[Job], str]], workers: int) -> Iterable[str]:
    if workers == 1:
        yield from map(_shard_task, todo)
        return
    with mp.get_context("spawn").Pool(min(workers, len(todo))) as pool:
        yield from pool.imap_unordered(_shard_task, todo)


def _run_ray(todo: list[tuple[list[Job], str]], workers: int, address: str | None) -> Iterable[str]:
    """Ray tasks, one per shard; the shards are written where the workers run (a shared disk on clusters)."""
    import ray

    started = not ray.is_initialized()
    if started:
        if address:
            ray.init(address=address)
        else:
            ray.init(num_cpus=workers, include_dashboard=False, log_to_driver=False)
    try:
        task = ray.remote(num_cpus=1)(_shard_task)
        pending = [task.remote(t) for t in todo]
        while pending:
            ready, pending = ray.wait(pending, num_returns=1)
            yield ray.get(ready[0])
    finally:
        if started:
            ray.shutdown()

