from pathlib import Path

import pytest

from mpc_baseline.params import MPCConfig, load_mpc_config

CONFIG = Path(__file__).resolve().parents[2] / "configs" / "mpc.yaml"


def test_yaml_mirrors_dataclass_defaults():
    assert load_mpc_config(CONFIG) == MPCConfig()


@pytest.mark.parametrize(
    "text, match",
    [
        ("human: {N_steps: 10}", r"mpc.human.N_steps: unknown key"),
        ("robot: {M: -1}", r"mpc.robot.M: expected a positive integer"),
        ("human: {Q_t: [1.0]}", r"mpc.human.Q_t: expected a list of 2"),
        ("robot: {geometry: {d_cf: 0.3}}", r"mpc.robot.geometry"),
        ("human: {robot_limits: [-0.5, 0.8, 0.3, 1.0]}", r"mpc.human.robot_limits: set the robot section"),
        ("human: {F_max: .nan}", r"mpc.human.F_max: expected a finite number"),
        ("identification: {enabled: 1}", r"mpc.identification.enabled: expected true or false"),
        ("identification: {F_start: 30.0}", r"mpc.identification: need 0 < F_start < F_end"),
        ("identification: {alpha: 0.0}", r"mpc.identification.alpha must be > 0"),
    ],
)
def test_bad_config_names_the_key(tmp_path, text, match):
    path = tmp_path / "mpc.yaml"
    path.write_text(text)
    with pytest.raises(ValueError, match=match):
        load_mpc_config(path)


def test_shared_geometry_reaches_both_stages(tmp_path):
    path = tmp_path / "mpc.yaml"
    path.write_text("geometry: {d_cf: 0.3}")
    cfg = load_mpc_config(path)
    assert cfg.human.geometry.d_cf == 0.3 and cfg.robot.geometry.d_cf == 0.3


def test_stage_1_plans_within_stage_2s_velocity_limits(tmp_path):
    path = tmp_path / "mpc.yaml"
    path.write_text("robot: {vx_max: 0.6, omega_max: 0.8, D_walking: [0.5, 1.0, 1.0]}")
    assert load_mpc_config(path).human.robot_limits == (-0.25, 0.3, 0.3, 0.8)
