#!/usr/bin/env python
"""Train the learned guide controllers: MPC demos -> BC -> DAgger -> PPO fine-tuning -> evaluation.

Example (the shipped model, agents/pretrained/ppo_guidedog/):
    python train.py --config configs/ppo.yaml --stage all --out runs/ppo_guidedog

Layout of --out:
    demos/shard_*.npz                 expert demonstrations (agents/demos.py)
    bc/                               policy folder after BC (model.zip, vecnormalize.pkl), bc.json
    dagger/round_K/{demos,policy}/    each DAgger round's labelled episodes and retrained policy
    dagger/final/                     the BC+DAgger policy (controller "bc")
    ppo/checkpoints/step_*/           PPO checkpoints (policy folders), ppo/final/ (controller "ppo")
    tb/                               TensorBoard logs;  eval/SCENARIO/  evaluate.py outputs
Every stage skips work already on disk, so running the same command again resumes; the PPO
stage needs --resume to continue from its last checkpoint. Ctrl-C saves before exiting.
``--stage ppo --from-scratch`` trains PPO alone (controller "ppo_scratch"), same step budget.
"""

from __future__ import annotations

import argparse
import shutil
import signal
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

STAGES = ("demos", "bc", "dagger", "ppo", "eval")


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--config", default="configs/ppo.yaml", help="training config (rl-zoo shape plus stage sections)")
    p.add_argument("--stage", default="all", choices=(*STAGES, "all"), help="one stage, or all in order")
    p.add_argument("--out", type=Path, required=True, help="run folder, e.g. runs/NAME")
    p.add_argument("--resume", action="store_true", help="continue PPO from the last checkpoint in --out")
    p.add_argument("--from-scratch", action="store_true", help="PPO without the cloned policy or BC term (ppo_scratch)")
    p.add_argument("--n-envs", type=int, default=None, help="override n_envs (PPO environments)")
    p.add_argument("--timesteps", type=int, default=None, help="override n_timesteps (PPO steps)")
    p.add_argument("--workers", type=int, default=None, help="override training.workers (demo/DAgger/eval processes)")
    p.add_argument("--ray", action="store_true", help="generate demonstrations as Ray tasks")
    p.add_argument("--ray-address", default=None, help="Ray cluster address (implies --ray); default: a local instance")
    args = p.parse_args(argv)
    for name in ("n_envs", "timesteps", "workers"):
        v = getattr(args, name)
        if v is not None and v < 1:
            p.error(f"--{name.replace('_', '-')} must be >= 1")
    args.ray = args.ray or args.ray_address is not None
    return args


class Run:
    """Paths and shared settings of one training run."""

    def __init__(self, args: argparse.Namespace) -> None:
        from agents.ppo.config import load_train_config

        self.args, self.root = args, args.out
        self.cfg = load_train_config(args.config)
        if args.n_envs:
            self.cfg.ppo.n_envs = args.n_envs
        if args.timesteps:
            self.cfg.ppo.n_timesteps = args.timesteps
        if args.workers:
            self.cfg.training.workers = args.workers
        self.demos, self.bc, self.dagger = self.root / "demos", self.root / "bc", self.root / "dagger"
        self.ppo = self.root / ("ppo_scratch" if args.from_scratch else "ppo")
        self.tb = self.root / "tb"

    @property
    def imitation_policy(self) -> Path:
        """Where PPO starts: the last DAgger round, else plain BC."""
        final = self.dagger / "final"
        return final if self.cfg.dagger.rounds > 0 else self.bc

    def demo_scenarios(self) -> list[str]:
        return self.cfg.demos.scenarios or self.cfg.training.scenarios

    def generate(self, folder: Path, jobs: list, desc: str) -> None:
        from tqdm import tqdm

        from agents.demos import generate

        bar = tqdm(total=None, desc=desc, unit="shard", dynamic_ncols=True)

        def progress(done: int, total: int) -> None:
            bar.total = total
            bar.n = done
            bar.refresh()

        generate(folder, jobs, workers=self.cfg.training.workers, episodes_per_shard=self.cfg.demos.episodes_per_shard,
                 use_ray=self.args.ray, ray_address=self.args.ray_address, progress=progress)
        bar.close()


# --------------------------------------------------------------------------------------- stages
def stage_demos(run: Run) -> None:
    from agents.demos import plan_jobs

    c, t = run.cfg, run.cfg.training
    jobs = plan_jobs(run.demo_scenarios(), c.demos.episodes, t.train_seeds, np.random.default_rng([t.seed, 0]),
                     expert=c.demos.expert, env_kwargs=c.env_kwargs)
    run.generate(run.demos, jobs, "demos")


def _fresh_model(run: Run):
    """A new PPO model on a single env and its VecNormalize. BC needs only the spaces: the
    single backend's env builds nothing before its first reset, the batched one plans every world."""
    import dataclasses

    from stable_baselines3.common.vec_env import VecNormalize

    from agents.ppo.algorithm import build_model
    from agents.ppo.config import normalize_kwargs
    from agents.ppo.scenario_mix import make_vec_env

    cfg = dataclasses.replace(run.cfg, training=dataclasses.replace(run.cfg.training, backend="single", shield=False))
    vn = VecNormalize(make_vec_env(cfg, 1), **normalize_kwargs(cfg))
    return build_model(cfg, vn), vn


def _clone(run: Run, policy, vn, demos, epochs: int, tag: str) -> dict[str, Any]:
    from torch.utils.tensorboard import SummaryWriter

    from agents.imitation import behaviour_clone

    c = run.cfg
    gamma = 0.99 if c.ppo.gamma is None else c.ppo.gamma  # SB3's default
    train, holdout = demos.split(c.bc.holdout, np.random.default_rng([c.training.seed, 1]))
    with SummaryWriter(str(run.tb / tag)) as w:
        res = behaviour_clone(policy, train, holdout, vn.normalize_obs, gamma, epochs,
                              c.bc.batch_size, c.bc.learning_rate, c.bc.vf_coef, c.bc.min_log_std, c.training.seed,
                              log=lambda k, v, i: w.add_scalar(k, v, i))
    return res.__dict__


def stage_bc(run: Run) -> None:
    from agents.demos import load_demos
    from agents.ppo.algorithm import set_obs_stats
    from agents.ppo.saving import save_policy
    from guide_env.fileio import atomic_write_json

    if (run.bc / "model.zip").exists():
        print(f"bc: {run.bc} exists, skipped")
        return
    demos = load_demos(run.demos)
    model, vn = _fresh_model(run)
    set_obs_stats(vn, demos.obs)
    t0 = time.time()
    result = _clone(run, model.policy, vn, demos, run.cfg.bc.epochs, "bc")
    result["seconds"] = time.time() - t0
    save_policy(run.bc, model, vn)
    atomic_write_json(run.root / "bc.json", result)
    print(f"bc: {result}")
    vn.close()


def stage_dagger(run: Run) -> None:
    from stable_baselines3.common.vec_env import VecNormalize

    from agents.demos import concat, load_demos, plan_jobs
    from agents.imitation import dagger_beta
    from agents.ppo.algorithm import BCRegularisedPPO
    from agents.ppo.saving import save_policy
    from guide_env.fileio import atomic_write_json

    c, t = run.cfg, run.cfg.training
    final = run.dagger / "final"
    if (final / "model.zip").exists() or c.dagger.rounds == 0:
        print("dagger: done, skipped")
        return
    driver = run.bc
    for k in range(1, c.dagger.rounds + 1):
        folder = run.dagger / f"round_{k}"
        if not (folder / "policy" / "model.zip").exists():
            kw = {**c.env_kwargs, "episode": {**c.env_kwargs.get("episode", {}), "time_limit": c.dagger.time_limit,
                                                 "time_per_metre": 0.0}}
            jobs = plan_jobs(run.demo_scenarios(), c.dagger.episodes, t.train_seeds, np.random.default_rng([t.seed, 100 + k]),
                             expert=c.demos.expert, env_kwargs=kw, driver=str(driver),
                             beta=dagger_beta(c.dagger.beta, c.dagger.beta_decay, k))
            run.generate(folder / "demos", jobs, f"dagger {k}")
            demos = concat([load_demos(run.demos), *(load_demos(run.dagger / f"round_{j}" / "demos") for j in range(1, k + 1))])
            _, vn = _fresh_model(run)
            prev = VecNormalize.load(str(driver / "vecnormalize.pkl"), vn.venv)  # the demos' stats stay fixed
            model = BCRegularisedPPO.load(driver / "model.zip", env=prev, device="cpu")
            result = _clone(run, model.policy, prev, demos, c.dagger.epochs, f"dagger_{k}")
            meta = load_demos(folder / "demos").meta
            result["policy_success"] = float(np.mean([m["success"] for m in meta]))
            save_policy(folder / "policy", model, prev)
            atomic_write_json(folder / "dagger.json", result)
            print(f"dagger round {k}: driver success {result['policy_success']:.2f}, {result}")
            prev.close()
        driver = folder / "policy"
    final.mkdir(parents=True, exist_ok=True)
    for f in ("vecnormalize.pkl", "model.zip"):
        shutil.copyfile(driver / f, final / f".{f}.tmp")
        (final / f".{f}.tmp").replace(final / f)


def stage_ppo(run: Run) -> int:
    from stable_baselines3.common.vec_env import VecNormalize

    from agents.demos import concat, load_demos
    from agents.ppo.algorithm import BCRegularisedPPO, build_model
    from agents.ppo.callbacks import TrainingCallback, mpc_reference
    from agents.ppo.config import normalize_kwargs
    from agents.ppo.saving import checkpoint_dirs, save_policy
    from agents.ppo.scenario_mix import make_vec_env

    c, args = run.cfg, run.args
    final, ckpts = run.ppo / "final", run.ppo / "checkpoints"
    total = c.ppo.n_timesteps
    existing = checkpoint_dirs(ckpts) + ([final] if (final / "model.zip").exists() else [])
    if existing and not args.resume:
        if (final / "model.zip").exists():
            print(f"ppo: {final} exists, skipped (--resume with a larger --timesteps continues it)")
            return 0
        raise SystemExit(f"ppo: checkpoints exist in {ckpts}; pass --resume to continue them or use a new --out")
    folders = [p for p in [run.demos, *sorted(run.dagger.glob("round_*/demos"))] if p.exists()]
    if not folders and not args.from_scratch:
        raise SystemExit(f"ppo: no demonstrations in {run.demos}; run --stage demos (or use --from-scratch)")
    demos = concat(load_demos(p) for p in folders) if folders else None  # the BC term, and the MPC's level in TensorBoard
    raw = make_vec_env(c, c.ppo.n_envs)
    if existing:
        last = max(existing, key=lambda p: BCRegularisedPPO.load(p / "model.zip", device="cpu").num_timesteps)
        vn = VecNormalize.load(str(last / "vecnormalize.pkl"), raw)
        model = BCRegularisedPPO.load(last / "model.zip", env=vn, device="cpu", tensorboard_log=str(run.tb))
        if last == final and model.num_timesteps >= total:
            print(f"ppo: {final} has {model.num_timesteps} >= {total} steps, skipped")
            vn.close()
            return 0
        print(f"ppo: resuming from {last} at step {model.num_timesteps}")
    elif args.from_scratch:
        vn = VecNormalize(raw, **normalize_kwargs(c))
        model = build_model(c, vn, tensorboard_log=str(run.tb))
    else:
        init = run.imitation_policy
        vn = VecNormalize.load(str(init / "vecnormalize.pkl"), raw)
        vn.training = False  # keep the demos' statistics the cloned policy was fitted under
        model = build_model(c, vn, tensorboard_log=str(run.tb))
        model.policy.load_state_dict(BCRegularisedPPO.load(init / "model.zip", device="cpu").policy.state_dict())
    if demos is not None and not args.from_scratch:
        model.set_demos(vn.normalize_obs(demos.obs), demos.actions, c.finetune.bc_coef, c.finetune.bc_decay_steps,
                        c.finetune.bc_batch_size)
    ref = mpc_reference(demos.meta) if demos is not None else None
    cb = TrainingCallback(ckpts, c.training.checkpoint_every, c.training.keep_checkpoints, total, ref)
    remaining = total - model.num_timesteps
    t0, n0 = time.time(), model.num_timesteps
    try:
        if remaining > 0:
            model.learn(remaining, callback=cb, reset_num_timesteps=False, tb_log_name=run.ppo.name)
    except KeyboardInterrupt:
        path = cb.save_interrupted()
        print(f"\ninterrupted: saved {path} at step {model.num_timesteps}; rerun with --resume to continue", file=sys.stderr)
        return 130
    steps_per_s = (model.num_timesteps - n0) / max(time.time() - t0, 1e-9)
    print(f"ppo: {model.num_timesteps} steps, {steps_per_s:.0f} env steps/s (this run)")
    save_policy(final, model, vn)
    vn.close()
    from agents.curves import plot_learning_curves

    try:
        print(f"ppo: learning curves in {plot_learning_curves(run.root, name=run.ppo.name)}")
    except ValueError as e:  # a run too short to finish an episode
        print(f"ppo: no learning curves: {e}")
    return 0


def stage_eval(run: Run) -> None:
    import evaluate

    t = run.cfg.training
    policy = run.ppo / "final"
    names = [f"ppo:{policy}"] if not run.args.from_scratch else [f"ppo_scratch:{policy}"]
    if not run.args.from_scratch and (run.imitation_policy / "model.zip").exists():
        names.append(f"bc:{run.imitation_policy}")
    names += t.eval_controllers
    for scenario in t.eval_scenarios:
        argv = ["--controllers", ",".join(names), "--scenario", scenario, "--episodes", str(t.eval_episodes),
                "--seed", str(t.eval_seed), "--workers", str(t.workers), "--out", str(run.root / "eval" / scenario)]
        if evaluate.main(argv) != 0:
            raise SystemExit(f"evaluation on {scenario} failed")


def _interrupt(signum: int, frame: object) -> None:
    raise KeyboardInterrupt


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    # SIGTERM (and SIGINT of a background job, which starts ignored) save like Ctrl-C.
    previous = {s: signal.signal(s, _interrupt) for s in (signal.SIGTERM, signal.SIGINT)}
    try:
        return _main(args)
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)


def _main(args: argparse.Namespace) -> int:
    try:
        run = Run(args)
    except (ValueError, FileNotFoundError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    run.root.mkdir(parents=True, exist_ok=True)
    stages = STAGES if args.stage == "all" else (args.stage,)
    if args.from_scratch and args.stage == "all":
        stages = ("ppo", "eval")
    try:
        for stage in stages:
            t0 = time.time()
            if stage == "ppo":
                rc = stage_ppo(run)
                if rc:
                    return rc
            else:
                globals()[f"stage_{stage}"](run)
            print(f"stage {stage}: {time.time() - t0:.0f} s", flush=True)
    except KeyboardInterrupt:
        print("\ninterrupted: finished shards and saved policies stay on disk; run the same command to resume", file=sys.stderr)
        return 130
    return 0


if __name__ == "__main__":
    sys.exit(main())
