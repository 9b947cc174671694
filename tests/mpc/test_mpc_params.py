import dataclasses
import typing
from pathlib import Path

import pytest
import yaml

from guide_env.config import load_env_config
from mpc_baseline import loop_params, params
from mpc_baseline.params import MPCConfig, default_mpc_config, load_mpc_config

CONFIG = Path(__file__).resolve().parents[2] / "configs" / "mpc.yaml"
CLASSES = [c for m in (params, loop_params) for c in vars(m).values()
           if dataclasses.is_dataclass(c) and c.__module__ == m.__name__]


def test_the_shipped_config_is_the_default():
    assert load_mpc_config(CONFIG) == load_mpc_config() == default_mpc_config()
    assert default_mpc_config() is default_mpc_config()  # frozen: loaded once


@pytest.mark.parametrize("cls", CLASSES, ids=lambda c: c.__name__)
def test_the_dataclasses_hold_no_second_default(cls):
    """configs/mpc.yaml is the one home of every value (the loader sets the rest): no field of
    the MPC's dataclasses has a default of its own."""
    assert not [f.name for f in dataclasses.fields(cls)
                if f.default is not dataclasses.MISSING or f.default_factory is not dataclasses.MISSING]
    with pytest.raises(TypeError, match="missing"):
        cls()


def test_every_section_class_is_checked():
    hints = typing.get_type_hints(MPCConfig)
    assert set(hints.values()) <= set(CLASSES) and len(CLASSES) == 11


def test_a_partial_user_file_merges_onto_the_shipped_one(tmp_path):
    path = tmp_path / "mine.yaml"
    path.write_text("human: {N: 10, ipopt: {max_iter: 7}}\nshield: {margin: 0.05}\n")
    shipped, cfg = default_mpc_config(), load_mpc_config(path)
    assert (cfg.human.N, cfg.human.ipopt.max_iter, cfg.shield.margin) == (10, 7, 0.05)
    assert cfg.human.ipopt.tol == shipped.human.ipopt.tol and cfg.human.T == shipped.human.T
    assert cfg.shield.horizon == shipped.shield.horizon and cfg.robot == shipped.robot
    assert dataclasses.replace(cfg, human=shipped.human, shield=shipped.shield) == shipped
    (tmp_path / "empty.yaml").write_text("")
    assert load_mpc_config(tmp_path / "empty.yaml") == shipped


def test_the_loader_sets_what_comes_from_elsewhere():
    env, cfg = load_env_config(), default_mpc_config()
    assert cfg.human.F_max == env.human.F_max  # the one comfort limit
    assert cfg.geometry == cfg.human.geometry == cfg.robot.geometry
    assert (cfg.geometry.d_cf, cfg.geometry.circle_offset) == (env.robot.d_cf, env.robot.body_circle_offset)
    assert cfg.geometry.r_d == round(env.robot.body_circle_radius + cfg.geometry.footprint_margin, 9)


@pytest.mark.parametrize(
    "text, match",
    [
        ("human: {N_steps: 10}", r"mpc.human.N_steps: unknown key"),
        ("robot: {M: -1}", r"mpc.robot.M: must be >= 1, got -1"),
        ("human: {N: 2.5}", r"mpc.human.N: must be an integer"),
        ("human: {Q_t: [1.0]}", r"mpc.human.Q_t: must be a list of 2"),
        ("human: [1]", r"mpc.human: must be a mapping"),
        ("robot: {geometry: {d_cf: 0.3}}", r"mpc.robot.geometry"),
        ("human: {robot_limits: [-0.5, 0.8, 0.3, 1.0]}", r"mpc.human.robot_limits: set the robot section"),
        ("human: {F_max: .nan}", r"mpc.human.F_max: must be a finite number"),
        ("geometry: {r_h: .inf}", r"mpc.geometry.r_h: must be a finite number"),
        ("robot: {ipopt: {linear_solver: 3}}", r"mpc.robot.ipopt.linear_solver: must be a string"),
        ("identification: {enabled: 1}", r"mpc.identification.enabled: must be true or false"),
        ("identification: {F_start: 30.0}", r"mpc.identification: need 0 < F_start < F_end"),
        ("identification: {alpha: 0.0}", r"mpc.identification.alpha must be > 0"),
        ("guidance: {plan_every: 0}", r"mpc.guidance.plan_every: must be >= 1"),
        ("safe_stop: {stop_force_rate: -1.0}", r"mpc.safe_stop.stop_force_rate must be > 0"),
        ("route: {robot_obstacle_radius: 0.0}", r"mpc.route.robot_obstacle_radius must be > 0"),
        ("shield: {horizon_s: 0.5}", r"mpc.shield.horizon_s: unknown key"),
    ],
)
def test_bad_config_names_the_key(tmp_path, text, match):
    path = tmp_path / "mpc.yaml"
    path.write_text(text)
    with pytest.raises(ValueError, match=match):
        load_mpc_config(path)


def test_shared_geometry_reaches_both_stages(tmp_path):
    path = tmp_path / "mpc.yaml"
    path.write_text("geometry: {footprint_margin: 0.05, d_s: 0.2}")
    cfg = load_mpc_config(path)
    assert cfg.human.geometry.d_s == 0.2 and cfg.robot.geometry.footprint_margin == 0.05


@pytest.mark.parametrize("key", ["d_cf", "circle_offset", "r_d"])
def test_the_footprint_is_the_envs_alone(tmp_path, key):
    path = tmp_path / "mpc.yaml"
    path.write_text(f"geometry: {{{key}: 0.3}}")
    with pytest.raises(ValueError, match=f"mpc.geometry.{key}: the robot's footprint is configs/env.yaml's"):
        load_mpc_config(path)


def test_the_mpc_circles_are_the_envs_grown_by_the_margin():
    robot = dataclasses.replace(load_env_config().robot, d_cf=0.4, body_circle_offset=0.2, body_circle_radius=0.25)
    g = default_mpc_config().geometry.for_robot(robot)
    assert (g.d_cf, g.circle_offset, g.r_d) == (0.4, 0.2, 0.285)
    assert g.for_robot(load_env_config().robot).r_d == 0.235  # bit-identical to the former literal


def test_stage_1_plans_within_stage_2s_velocity_limits(tmp_path):
    path = tmp_path / "mpc.yaml"
    path.write_text("robot: {D_walking: [0.5, 1.0, 0.8]}")
    r = load_env_config().robot
    assert load_mpc_config(path).human.robot_limits == (0.5 * r.vx_min, 0.5 * r.vx_max, r.vy_max, 0.8 * r.yaw_rate_max)


def test_the_robots_limits_and_rope_are_the_envs_alone(tmp_path):
    env, cfg = load_env_config(), default_mpc_config()
    assert (cfg.robot.vx_min, cfg.robot.vx_max, cfg.robot.vy_max, cfg.robot.omega_max) == (
        env.robot.vx_min, env.robot.vx_max, env.robot.vy_max, env.robot.yaw_rate_max)
    assert list(cfg.robot.accel_max) == list(env.robot.accel_max) and cfg.human.K == env.rope.K
    path = tmp_path / "mpc.yaml"
    for text, match in (("robot: {vx_max: 0.6}", "mpc.robot.vx_max: the robot's limits are configs/env.yaml's"),
                        ("robot: {accel_max: [1, 1, 1]}", "mpc.robot.accel_max: the robot's limits"),
                        ("human: {K: 100.0}", "mpc.human.K: the rope's stiffness is configs/env.yaml's rope.K")):
        path.write_text(text)
        with pytest.raises(ValueError, match=match):
            load_mpc_config(path)


def _leaves(mapping: dict, prefix: str = "") -> set[str]:
    out = set()
    for key, value in mapping.items():
        out |= _leaves(value, f"{prefix}{key}.") if isinstance(value, dict) else {prefix + key}
    return out


def _fields(obj, prefix: str = "") -> set[str]:
    out = set()
    for f in dataclasses.fields(obj):
        value = getattr(obj, f.name)
        out |= _fields(value, f"{prefix}{f.name}.") if dataclasses.is_dataclass(value) else {prefix + f.name}
    return out


def test_yaml_states_every_setting():
    """configs/mpc.yaml names every field of MPCConfig, the controller's parts included, except
    those the loader sets from elsewhere; and the loaded values are the file's."""
    data = yaml.safe_load(CONFIG.read_text())
    # the env's human.F_max and rope K; stage 1's limits; the env's robot footprint and limits
    derived = {"human.F_max", "human.K", "human.robot_limits", "geometry.d_cf", "geometry.circle_offset", "geometry.r_d",
               *(f"robot.{k}" for k in ("vx_min", "vx_max", "vy_max", "omega_max", "accel_max"))}
    shared = ("human.geometry.", "robot.geometry.")  # the top-level geometry section
    cfg = default_mpc_config()
    assert _leaves(data) == {f for f in _fields(cfg) if f not in derived and not f.startswith(shared)}
    for section in ("route", "guidance", "safe_stop", "shield", "arrival"):
        assert section in data
    for key in _leaves(data):
        value = cfg
        for part in key.split("."):
            value = getattr(value, part)
        stated = data
        for part in key.split("."):
            stated = stated[part]
        assert (list(value) if isinstance(value, tuple) else value) == stated, key

