"""Training config validation, the scenario-mixing env, and the BC term of fine-tuning."""

from __future__ import annotations

import dataclasses
import signal

import numpy as np
import pytest
import torch
import yaml
from stable_baselines3 import PPO
from stable_baselines3.common.logger import Logger
from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

import train
from agents.ppo.algorithm import BCRegularisedPPO
from agents.ppo.config import ENV_ID, SB3_KEYS, SECTIONS, PPOSection, load_train_config, ppo_kwargs
from agents.ppo.scenario_mix import ScenarioMixEnv, _env_thunk

CONFIG = "configs/ppo.yaml"


def _write(tmp_path, edit):
    with open(CONFIG) as f:
        data = yaml.safe_load(f)
    edit(data)
    path = tmp_path / "c.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


def test_shipped_config_parses_with_zoo_schedules():
    cfg = load_train_config(CONFIG)
    kw = ppo_kwargs(cfg.ppo)
    assert kw["learning_rate"](1.0) == pytest.approx(3e-4) and kw["learning_rate"](0.5) == pytest.approx(1.5e-4)
    assert kw["policy_kwargs"]["activation_fn"] is torch.nn.Tanh
    assert "paper_route" not in cfg.training.scenarios
    assert cfg.training.train_seeds[1] <= cfg.training.eval_seed


@pytest.mark.parametrize("edit, match", [
    (lambda d: d["training"].update(scenarios=["corridor", "paper_route"]), "held-out"),
    (lambda d: d["training"].update(train_seeds=[0, 2_000_000]), "train_seeds"),
    (lambda d: d["GuideDog-v0"].update(n_stepz=3), "n_stepz"),
    (lambda d: d["bc"].update(epochz=3), "epochz"),
    (lambda d: d["GuideDog-v0"]["policy_kwargs"].update(activation_fn="swish"), "activation_fn"),
    (lambda d: d["training"].update(backend="vector", shield=True), "training.shield"),
    (lambda d: d["training"].update(backend="gpu"), "training.backend"),
])
def test_bad_config_is_named(tmp_path, edit, match):
    with pytest.raises(ValueError, match=match):
        load_train_config(_write(tmp_path, edit))


@pytest.mark.parametrize("text, message", [
    ("GuideDog-v0: {n_timesteps: 10\n", "not valid YAML"),
    ("GuideDog-v0: {n_timesteps: 10, n_steps: abc}\n", "GuideDog-v0.n_steps: must be a number, got 'abc'"),
    ("GuideDog-v0: {n_timesteps: 10, learning_rate: lin_abc}\n", "GuideDog-v0.learning_rate: must be a number > 0 or lin_NUMBER"),
    ("GuideDog-v0: {n_timesteps: 10, normalize: {clip_obz: 1}}\n", "GuideDog-v0.normalize: has unknown keys ['clip_obz']"),
    ("GuideDog-v0: {n_timesteps: 10, env_kwargs: {episode: {time_limit: abc}}}\n", "env_kwargs.episode.time_limit"),
    ("GuideDog-v0: {n_timesteps: 0}\n", "GuideDog-v0.n_timesteps: must be >= 1, got 0"),
    ("GuideDog_v0: {n_timesteps: 10}\n", "unknown sections ['GuideDog_v0']"),
    ("training: {train_seeds: [0, 2000000]}\n", "must be a range below training.eval_seed"),
    ("GuideDog-v0: {n_timesteps: 10}\ndagger: {beta: 2}\n", "dagger.beta: must be in [0, 1]"),
    ("GuideDog-v0: {n_timesteps: 10}\ndemos: {expert: mcp}\n", "demos.expert: must be a controller"),
])
def test_train_py_names_a_bad_config_without_a_traceback(tmp_path, capsys, text, message):
    path = tmp_path / "bad.yaml"
    path.write_text(text)
    assert train.main(["--config", str(path), "--out", str(tmp_path / "run"), "--stage", "ppo"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and message in err and "Traceback" not in err


@pytest.mark.parametrize("cls", [PPOSection, *SECTIONS.values()], ids=lambda c: c.__name__)
def test_the_yaml_is_the_one_home_of_every_value(cls):
    """No field has a default of its own but the zoo section's SB3 keys, whose None is "SB3's
    default"; the shipped file states every other field."""
    key = ENV_ID if cls is PPOSection else next(k for k, c in SECTIONS.items() if c is cls)
    with open(CONFIG) as f:
        stated = yaml.safe_load(f)[key]
    for f in dataclasses.fields(cls):
        optional = cls is PPOSection and f.name in SB3_KEYS
        if optional:
            assert f.default is None, f.name
        else:
            assert f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING, f.name
            assert f.name in stated, f"configs/ppo.yaml lacks {key}.{f.name}"
    with pytest.raises(TypeError, match="missing"):
        cls()


def test_a_partial_user_file_merges_onto_the_shipped_one(tmp_path):
    path = tmp_path / "mine.yaml"
    path.write_text("GuideDog-v0: {n_timesteps: 1000, n_steps: null, env_kwargs: {traction: elastic}}\n"
                    "bc: {epochs: 3}\n")
    shipped, cfg = load_train_config(), load_train_config(path)
    assert (cfg.ppo.n_timesteps, cfg.ppo.n_steps, cfg.env_kwargs, cfg.bc.epochs) == (1000, None, {"traction": "elastic"}, 3)
    assert "n_steps" not in ppo_kwargs(cfg.ppo)  # null: SB3's default
    assert cfg.ppo.batch_size == shipped.ppo.batch_size and cfg.bc.holdout == shipped.bc.holdout
    assert (cfg.training, cfg.demos, cfg.dagger, cfg.finetune) == (shipped.training, shipped.demos, shipped.dagger,
                                                                   shipped.finetune)
    assert load_train_config(CONFIG) == shipped


def test_zoo_values_reach_ppo_as_given():
    """Keys the section leaves out are not passed (SB3's defaults); numbers and schedules are."""
    cfg = load_train_config(CONFIG)
    kw = ppo_kwargs(cfg.ppo)
    assert set(kw) == {"n_steps", "batch_size", "n_epochs", "gamma", "gae_lambda", "learning_rate", "clip_range",
                       "ent_coef", "vf_coef", "max_grad_norm", "policy_kwargs"}
    assert kw["n_steps"] == 64 and isinstance(kw["n_steps"], int) and kw["clip_range"] == 0.2


def test_only_worker_envs_ignore_ctrl_c():
    """A subprocess worker leaves SIGINT to the trainer; the trainer's own env (--n-envs 1) must not take it."""
    before = signal.getsignal(signal.SIGINT)
    try:
        for worker, expected in ((False, before), (True, signal.SIG_IGN)):
            env = _env_thunk(["corridor"], (0, 10), {}, 1, False, worker)()
            env.close()
            assert signal.getsignal(signal.SIGINT) == expected
    finally:
        signal.signal(signal.SIGINT, before)


def test_scenario_mix_draws_training_scenarios_and_seeds():
    env = ScenarioMixEnv(["corridor", "l_turn"], (10, 20), {"episode": {"time_limit": 0.5, "time_per_metre": 0.0}}, office_pool=8, shield=False)
    env.reset(seed=0)
    seen, seeds = set(), set()
    for _ in range(8):
        _, info = env.reset()
        seen.add(info["scenario_name"])
        seeds.add(info["episode_seed"])
    assert seen == {"corridor", "l_turn"} and all(10 <= s < 20 for s in seeds)
    obs, *_ = env.step(env.action_space.sample())
    assert env.observation_space.contains(obs)
    env.close()


def test_bc_term_decays_and_pulls_toward_the_demos():
    env = VecNormalize(DummyVecEnv([lambda: ScenarioMixEnv(["corridor"], (0, 10), {"episode": {"time_limit": 2.0, "time_per_metre": 0.0}}, office_pool=8, shield=False)]),
                       norm_obs=True, norm_reward=False)
    model = BCRegularisedPPO("MlpPolicy", env, n_steps=64, batch_size=32, n_epochs=2, seed=0, device="cpu",
                             policy_kwargs={"net_arch": [16]})
    model.set_logger(Logger(folder=None, output_formats=[]))  # SB3's default leaves a folder in /tmp
    obs = np.random.default_rng(0).normal(size=(256, env.observation_space.shape[0])).astype(np.float32)
    target = np.full((256, 4), 0.7, np.float32)
    model.set_demos(obs, target, coef=50.0, decay_steps=1000, batch_size=64)
    assert model.bc_lambda() == pytest.approx(50.0)

    def nll() -> float:
        with torch.no_grad():
            _, logp, _ = model.policy.evaluate_actions(torch.as_tensor(obs), torch.as_tensor(target))
        return -float(logp.mean())

    before = nll()
    model.learn(128)
    assert nll() < before
    assert model.bc_lambda() == pytest.approx(50.0 * (1 - 128 / 1000))
    model.num_timesteps = 5000
    assert model.bc_lambda() == 0.0
    env.close()


def test_without_demos_the_update_is_sb3s():
    """The train() override is SB3's PPO update to the bit when the BC term is off."""
    def trained(cls):
        env = VecNormalize(DummyVecEnv([lambda: ScenarioMixEnv(["corridor"], (0, 10), {"episode": {"time_limit": 2.0, "time_per_metre": 0.0}}, office_pool=8, shield=False)]),
                           norm_obs=True, norm_reward=False)
        model = cls("MlpPolicy", env, n_steps=64, batch_size=32, n_epochs=2, seed=0, device="cpu",
                    learning_rate=1e-3, policy_kwargs={"net_arch": [16]})
        model.set_logger(Logger(folder=None, output_formats=[]))
        model.learn(128)
        env.close()
        return model.policy.state_dict()

    ours, sb3 = trained(BCRegularisedPPO), trained(PPO)
    assert ours.keys() == sb3.keys() and all(torch.equal(ours[k], sb3[k]) for k in ours)


def test_scenario_mix_redraws_a_seed_without_a_feasible_path(monkeypatch):
    from guide_env.planning import PlanningError

    env = ScenarioMixEnv(["corridor"], (0, 1000), {"episode": {"time_limit": 0.5, "time_per_metre": 0.0}}, office_pool=8, shield=False)
    inner, calls = env._env("corridor"), []
    plain = inner.reset

    def flaky(*, seed=None, options=None):
        calls.append(seed)
        if len(calls) == 1:
            raise PlanningError("no reference path")
        return plain(seed=seed, options=options)

    monkeypatch.setattr(inner, "reset", flaky)
    _, info = env.reset(seed=0)
    assert len(calls) == 2 and calls[0] != calls[1] and info["skipped_seeds"] == 1
    env.close()


def test_scenario_mix_space_matches_the_flat_env():
    import gymnasium as gym

    env = ScenarioMixEnv(["random_office"], (0, 10), {"episode": {"history": 2}}, office_pool=8, shield=False)
    flat = gym.make("GuideDog-v0", obs_mode="flat", episode={"history": 2})
    assert env.observation_space == flat.observation_space and env.action_space == flat.action_space
    flat.close()


def test_training_draws_the_narrow_suite_and_never_the_paper_routes():
    from agents.ppo.config import load_train_config
    from guide_env.narrow import NARROW_SUITE

    scenarios = load_train_config().training.scenarios
    assert set(NARROW_SUITE) - {"paper_route_v2"} <= set(scenarios)
    assert not {"paper_route", "paper_route_v2"} & set(scenarios)


def test_the_vector_backend_is_one_batched_env_of_the_training_worlds_and_seeds(tmp_path):
    from agents.ppo.scenario_mix import make_vec_env
    from agents.ppo.vector_backend import GuideDogSB3VecEnv

    def vector(d):
        d["training"].update(backend="vector", shield=False, scenarios=["corridor", "l_turn"], train_seeds=[100, 200])

    venv = make_vec_env(load_train_config(_write(tmp_path, vector)), 3)
    assert isinstance(venv, GuideDogSB3VecEnv) and venv.num_envs == 3
    assert [sc.name for sc in venv.env.scenarios] == ["corridor", "l_turn"] and venv.env.seed_range == (100, 200)
    venv.reset()
    assert all(100 <= s < 200 for s in venv.env.episode_seed)
