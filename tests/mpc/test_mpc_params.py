import dataclasses
from pathlib import Path

import pytest
import yaml

from mpc_baseline.params import MPCConfig, RobotGeometry, load_mpc_config

CONFIG = Path(__file__).resolve().parents[2] / "configs" / "mpc.yaml"


def test_yaml_mirrors_dataclass_defaults():
    assert load_mpc_config(CONFIG) == MPCConfig()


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
    from guide_env.config import RobotConfig

    g = RobotGeometry().for_robot(RobotConfig(d_cf=0.4, body_circle_offset=0.2, body_circle_radius=0.25))
    assert (g.d_cf, g.circle_offset, g.r_d) == (0.4, 0.2, 0.285)
    assert RobotGeometry().for_robot(RobotConfig()).r_d == 0.235  # bit-identical to the former literal


def test_stage_1_plans_within_stage_2s_velocity_limits(tmp_path):
    path = tmp_path / "mpc.yaml"
    path.write_text("robot: {vx_max: 0.6, omega_max: 0.8, D_walking: [0.5, 1.0, 1.0]}")
    assert load_mpc_config(path).human.robot_limits == (-0.25, 0.3, 0.3, 0.8)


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
    """configs/mpc.yaml names every field of MPCConfig, the controller's parts included (and,
    by the test above, with the dataclasses' defaults), except those set from elsewhere."""
    data = yaml.safe_load(CONFIG.read_text())
    # the env's human.F_max; the robot section's limits; the env's robot footprint
    derived = {"human.F_max", "human.robot_limits", "geometry.d_cf", "geometry.circle_offset", "geometry.r_d"}
    shared = ("human.geometry.", "robot.geometry.")  # the top-level geometry section
    assert _leaves(data) == {f for f in _fields(MPCConfig()) if f not in derived and not f.startswith(shared)}
    for section in ("route", "guidance", "safe_stop", "shield", "arrival"):
        assert section in data

