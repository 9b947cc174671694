"""Typed parameters of the environment and the YAML loader that validates them.

``configs/env.yaml`` mirrors these dataclasses; a key that is not a field, or a value of the
wrong type, is a ``ConfigError`` naming the dotted key.
"""

from __future__ import annotations

import dataclasses
import types
import typing
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TypeVar

import yaml

CONFIG_DIR = Path(__file__).resolve().parent.parent / "configs"
T = TypeVar("T")


class ConfigError(ValueError):
    """A bad configuration key or value; the message names it."""


@dataclass
class RatesConfig:
    physics_hz: float = 240.0
    control_hz: float = 20.0


@dataclass
class RobotConfig:
    vx_min: float = -0.5
    vx_max: float = 0.8
    vy_max: float = 0.3
    yaw_rate_max: float = 1.0
    # The env rate-limits commands so that no controller gains from a robot that can jump.
    accel_max: list[float] = field(default_factory=lambda: [1.0, 1.0, 2.0])
    drive_force_max: float = 125.0
    # N per m/s of velocity error: a 50 N pull at 0.5 m/s costs 0.05 m/s (10%).
    drive_gain: float = 1000.0
    yaw_torque_max: float = 40.0
    yaw_gain: float = 60.0
    d_cf: float = 0.35
    body_circle_offset: float = 0.18
    body_circle_radius: float = 0.2
    base_height: float = 0.45
    gait_hz: float = 2.0


@dataclass
class RopeConfig:
    K: float = 200.0
    L0: float = 0.8
    damping: float = 5.0
    inelastic_K: float = 3000.0
    inelastic_damping: float = 60.0
    # Reel length at reset, and the fixed length of the elastic and inelastic modes.
    string_length: float = 0.3
    hand_height: float = 0.9


@dataclass
class FcdConfig:
    s_min: float = 0.05
    s_max: float = 0.6
    reel_speed_max: float = 0.5
    loop_hz: float = 80.0
    kp: float = 0.06
    ki: float = 0.4
    command_max: float = 50.0
    command_rate_max: float = 150.0
    # The paper's "FCD disabled": the reel is locked (the paper identifies the person so; the MPC here does not).
    hold: bool = False


@dataclass
class HumanConfig:
    model: str = "population"
    step_T: float = 0.2
    F_th: float = 8.0
    delta_F: float = 15.0
    # N; the comfort limit: the t_over_Fmax metric, the reward and the MPC's planned forces
    F_max: float = 40.0
    felt_force_tau: float = 0.1
    radius: float = 0.3
    height: float = 1.7
    mass: float = 70.0
    speed_max: float = 1.4
    # Interpolation range between the paper's two subjects; outside [0, 1] is "a little beyond".
    subject_mix: list[float] = field(default_factory=lambda: [-0.1, 1.1])
    alpha_noise: float = 0.001
    beta_noise: float = 0.005
    step_hz: list[float] = field(default_factory=lambda: [1.6, 2.0])
    reaction_delay: list[float] = field(default_factory=lambda: [0.15, 0.4])
    heading_noise: list[float] = field(default_factory=lambda: [0.01, 0.04])
    sway: list[float] = field(default_factory=lambda: [0.01, 0.03])
    hesitation_prob: list[float] = field(default_factory=lambda: [0.0, 0.15])
    hesitation_time: list[float] = field(default_factory=lambda: [0.2, 0.6])


@dataclass
class SensorConfig:
    detect_sigma_range: float = 0.05
    detect_sigma_bearing: float = 0.03
    detect_range: list[float] = field(default_factory=lambda: [0.3, 4.0])
    detect_dropout: float = 0.02
    loc_sigma_pos: float = 0.02
    loc_sigma_yaw: float = 0.01
    load_cell_sigma: float = 0.3
    load_cell_hz: float = 80.0
    lidar_beams: int = 72
    lidar_range: float = 8.0
    lidar_sigma: float = 0.01
    lidar_bins: int = 24
    lidar_height: float = 0.3


@dataclass
class EpisodeConfig:
    time_limit: float = 150.0
    goal_tolerance: float = 0.5
    end_on_rope_contact: bool = False
    waypoints: int = 5
    waypoint_spacing: float = 0.5
    history: int = 4
    initial_rope_length: float = 1.1


@dataclass
class RewardConfig:
    progress: float = 1.0
    force_rate: float = 0.5
    heading_rate: float = 0.5
    over_fmax: float = 0.5
    state_change: float = 0.02
    collision: float = 2.0
    rope_contact: float = 0.01
    success: float = 2.0
    # Scales that make each comfort cost of order 0.1-1 per episode at the simulated MPC's levels
    # (~20 N/s, ~0.35 rad/s): at Table I's levels the MPC's own comfort costs outweigh progress
    # and success, and standing still has the best return.
    force_rate_scale: float = 30.0
    heading_rate_scale: float = 0.5


@dataclass
class PlannerConfig:
    step_length: float = 0.25
    heading_increment_deg: float = 7.5
    max_dtheta_deg: float = 30.0
    safety_margin: float = 0.1


@dataclass
class EnvConfig:
    scenario: str = "corridor"
    traction: str = "fcd"
    locomotion: str = "kinematic"
    obs_mode: str = "dict"
    privileged: bool = False
    # env.render()'s camera: "chase" (oblique, follows robot and person) or "top" (map from above)
    render_view: str = "chase"
    rates: RatesConfig = field(default_factory=RatesConfig)
    robot: RobotConfig = field(default_factory=RobotConfig)
    rope: RopeConfig = field(default_factory=RopeConfig)
    fcd: FcdConfig = field(default_factory=FcdConfig)
    human: HumanConfig = field(default_factory=HumanConfig)
    sensors: SensorConfig = field(default_factory=SensorConfig)
    episode: EpisodeConfig = field(default_factory=EpisodeConfig)
    reward: RewardConfig = field(default_factory=RewardConfig)
    planner: PlannerConfig = field(default_factory=PlannerConfig)

    def __post_init__(self) -> None:
        choices = {
            "traction": ("fcd", "elastic", "inelastic"),
            "locomotion": ("kinematic",),
            "obs_mode": ("dict", "flat"),
            "render_view": ("chase", "top"),
        }
        for key, allowed in choices.items():
            if getattr(self, key) not in allowed:
                raise ConfigError(f"config key '{key}' must be one of {allowed}, got {getattr(self, key)!r}")
        if self.human.model not in ("population", "paper"):
            raise ConfigError(f"config key 'human.model' must be 'population' or 'paper', got {self.human.model!r}")
        substeps = self.rates.physics_hz / self.rates.control_hz
        if abs(substeps - round(substeps)) > 1e-9 or substeps < 1:
            raise ConfigError("rates.physics_hz must be a whole multiple of rates.control_hz")

    @property
    def substeps(self) -> int:
        return round(self.rates.physics_hz / self.rates.control_hz)


def build(cls: type[T], data: dict[str, Any] | None, prefix: str = "") -> T:
    """Make dataclass ``cls`` from a nested dict, rejecting unknown keys and wrong types."""
    data = {} if data is None else data
    if not isinstance(data, dict):
        raise ConfigError(f"config key '{prefix.rstrip('.') or '<root>'}' must be a mapping, got {data!r}")
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls)}  # type: ignore[arg-type]
    kwargs: dict[str, Any] = {}
    for key, value in data.items():
        name = f"{prefix}{key}"
        if key not in fields:
            raise ConfigError(f"unknown config key '{name}'; allowed here: {sorted(fields)}")
        kwargs[key] = _coerce(hints[key], value, name)
    return cls(**kwargs)


def _coerce(hint: Any, value: Any, name: str) -> Any:
    if dataclasses.is_dataclass(hint):
        return build(hint, value, prefix=f"{name}.")
    origin = typing.get_origin(hint)
    if origin is list:
        (item,) = typing.get_args(hint)
        if not isinstance(value, (list, tuple)):
            raise ConfigError(f"config key '{name}' must be a list, got {value!r}")
        return [_coerce(item, v, f"{name}[{i}]") for i, v in enumerate(value)]
    if origin is tuple:
        items = typing.get_args(hint)
        variadic = len(items) == 2 and items[1] is Ellipsis
        if not isinstance(value, (list, tuple)) or (not variadic and len(value) != len(items)):
            size = "" if variadic else f" of {len(items)}"
            raise ConfigError(f"config key '{name}' must be a list{size}, got {value!r}")
        kinds = [items[0]] * len(value) if variadic else items
        return tuple(_coerce(k, v, f"{name}[{i}]") for i, (k, v) in enumerate(zip(kinds, value)))
    if origin in (typing.Union, types.UnionType):
        if value is None and type(None) in typing.get_args(hint):
            return None
        hint = next(a for a in typing.get_args(hint) if a is not type(None))
    if hint is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"config key '{name}' must be true or false, got {value!r}")
        return value
    if hint in (int, float):
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(f"config key '{name}' must be a number, got {value!r}")
        if hint is int and not float(value).is_integer():
            raise ConfigError(f"config key '{name}' must be an integer, got {value!r}")
        return hint(value)
    if hint is str:
        if not isinstance(value, str):
            raise ConfigError(f"config key '{name}' must be a string, got {value!r}")
        return value
    return value


def merge(base: dict[str, Any], overrides: dict[str, Any]) -> dict[str, Any]:
    """Deep-merge ``overrides`` into a copy of ``base``."""
    out = dict(base)
    for key, value in overrides.items():
        if isinstance(value, dict) and isinstance(out.get(key), dict):
            out[key] = merge(out[key], value)
        else:
            out[key] = value
    return out


def read_yaml(path: str | Path) -> dict[str, Any]:
    path = Path(path)
    try:
        data = yaml.safe_load(path.read_text())
    except FileNotFoundError:
        raise ConfigError(f"config file not found: {path}") from None
    except yaml.YAMLError as e:
        raise ConfigError(f"config file {path} is not valid YAML: {e}") from None
    if data is None:
        return {}
    if not isinstance(data, dict):
        raise ConfigError(f"config file {path} must hold a mapping at the top level")
    return data


def load_env_config(path: str | Path | None = None, **overrides: Any) -> EnvConfig:
    """Read ``configs/env.yaml`` (or ``path``) and apply keyword overrides (nested dicts allowed)."""
    data = read_yaml(path or CONFIG_DIR / "env.yaml")
    return build(EnvConfig, merge(data, overrides))
