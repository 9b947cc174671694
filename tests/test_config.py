"""configs/env.yaml mirrors the dataclasses, and the loader rejects what it should."""

import dataclasses

import pytest

from guide_env.config import CONFIG_DIR, ConfigError, EnvConfig, load_env_config, read_yaml


def test_env_yaml_mirrors_the_dataclasses():
    assert read_yaml(CONFIG_DIR / "env.yaml") == dataclasses.asdict(EnvConfig())


@pytest.mark.parametrize(
    "overrides, message",
    [
        ({"rope": {"K": "stiff"}}, "rope.K"),
        ({"fcd": {"hold": 1}}, "fcd.hold"),
        ({"human": {"step_hz": 1.8}}, "human.step_hz"),
        ({"rates": {"physics_hz": 250.0}}, "multiple"),
        ({"sensors": {"lidar_beams": 72.5}}, "sensors.lidar_beams"),
        ({"colour": "red"}, "colour"),
    ],
)
def test_bad_values_name_the_key(overrides, message):
    with pytest.raises(ConfigError, match=message):
        load_env_config(**overrides)


def test_nested_overrides_merge_with_the_file():
    cfg = load_env_config(rope={"K": 300.0})
    assert cfg.rope.K == 300.0 and cfg.rope.L0 == EnvConfig().rope.L0
