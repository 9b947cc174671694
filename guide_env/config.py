"""Typed parameters of the environment.

``configs/env.yaml`` mirrors these dataclasses; :func:`guide_env.loader.build` makes them from
it and checks each value against the range its field declares.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from guide_env.loader import ConfigError, build, merge, nonnegative, param, positive, read_yaml

CONFIG_DIR = Path(__file__).resolve().parent.parent / "configs"


def _scenario(name: str) -> str | None:
    from guide_env.scenarios import scenario_problem  # it imports this module

    return scenario_problem(name)


# --------------------------------------------------------------------------- env sections
@dataclass
class RatesConfig:
    physics_hz: float = positive(240.0)
    control_hz: float = positive(20.0)

    def __post_init__(self) -> None:
        substeps = self.physics_hz / self.control_hz
        if abs(substeps - round(substeps)) > 1e-9 or substeps < 1:
            raise ConfigError(f"physics_hz: must be a whole multiple of control_hz ({self.control_hz:g}), got {self.physics_hz!r}")


@dataclass
class RobotConfig:
    vx_min: float = param(-0.5, lt=0)  # the action scale divides by it (reverse speed)
    vx_max: float = positive(0.8)
    vy_max: float = positive(0.3)
    yaw_rate_max: float = positive(1.0)
    # The env rate-limits commands so that no controller gains from a robot that can jump.
    accel_max: list[float] = positive([1.0, 1.0, 2.0], n=3)
    drive_force_max: float = positive(125.0)
    # N per m/s of velocity error: a 50 N pull at 0.5 m/s costs 0.05 m/s (10%).
    drive_gain: float = positive(1000.0)
    yaw_torque_max: float = positive(40.0)
    yaw_gain: float = positive(60.0)
    d_cf: float = nonnegative(0.35)
    body_circle_offset: float = nonnegative(0.18)
    body_circle_radius: float = positive(0.2)
    base_height: float = positive(0.45)
    gait_hz: float = nonnegative(2.0)


@dataclass
class RopeConfig:
    K: float = positive(200.0)
    L0: float = nonnegative(0.8)
    damping: float = nonnegative(5.0)
    inelastic_K: float = positive(3000.0)
    inelastic_damping: float = nonnegative(60.0)
    # Reel length at reset, and the fixed length of the elastic and inelastic modes.
    string_length: float = nonnegative(0.3)
    hand_height: float = positive(0.9)


@dataclass
class FcdConfig:
    s_min: float = nonnegative(0.05)
    s_max: float = positive(0.6)
    reel_speed_max: float = positive(0.5)
    loop_hz: float = positive(80.0)
    kp: float = nonnegative(0.06)
    ki: float = nonnegative(0.4)
    command_max: float = positive(50.0)
    command_rate_max: float = positive(150.0)
    # The paper's "FCD disabled": the reel is locked (the paper identifies the person so; the MPC here does not).
    hold: bool = False

    def __post_init__(self) -> None:
        if not self.s_min < self.s_max:
            raise ConfigError(f"s_min: must be < s_max ({self.s_max:g}), got {self.s_min!r}")


@dataclass
class HumanConfig:
    model: str = param("population", choices=("population", "paper"))
    step_T: float = positive(0.2)
    F_th: float = positive(8.0)
    delta_F: float = positive(15.0)
    # N; the comfort limit: the t_over_Fmax metric, the reward and the MPC's planned forces
    F_max: float = positive(40.0)
    felt_force_tau: float = nonnegative(0.1)
    radius: float = positive(0.3)
    height: float = positive(1.7)
    mass: float = positive(70.0)
    speed_max: float = positive(1.4)
    # Interpolation range between the paper's two subjects; outside [0, 1] is "a little beyond".
    subject_mix: list[float] = param([-0.1, 1.1], low_high=True)
    alpha_noise: float = nonnegative(0.001)
    beta_noise: float = nonnegative(0.005)
    step_hz: list[float] = positive([1.6, 2.0], low_high=True)
    reaction_delay: list[float] = nonnegative([0.15, 0.4], low_high=True)
    heading_noise: list[float] = nonnegative([0.01, 0.04], low_high=True)
    sway: list[float] = nonnegative([0.01, 0.03], low_high=True)
    hesitation_prob: list[float] = param([0.0, 0.15], ge=0, le=1, low_high=True)
    hesitation_time: list[float] = nonnegative([0.2, 0.6], low_high=True)

    def __post_init__(self) -> None:
        if not self.height > 2 * self.radius:  # the body is a capsule of this height
            raise ConfigError(f"height: must be > 2 * radius ({2 * self.radius:g}), got {self.height!r}")


@dataclass
class SensorConfig:
    detect_sigma_range: float = nonnegative(0.05)
    detect_sigma_bearing: float = nonnegative(0.03)
    detect_range: list[float] = nonnegative([0.3, 4.0], low_high=True)
    detect_dropout: float = param(0.02, ge=0, le=1)
    loc_sigma_pos: float = nonnegative(0.02)
    loc_sigma_yaw: float = nonnegative(0.01)
    load_cell_sigma: float = nonnegative(0.3)
    load_cell_hz: float = positive(80.0)
    lidar_beams: int = param(72, ge=1)
    lidar_range: float = param(8.0, gt=0.4)  # rays start 0.4 m out (sensors.LIDAR_MIN_RANGE)
    lidar_sigma: float = nonnegative(0.01)
    lidar_bins: int = param(24, ge=1)
    lidar_height: float = nonnegative(0.3)

    def __post_init__(self) -> None:
        if self.lidar_beams % self.lidar_bins:  # each bin is the minimum of as many beams
            raise ConfigError(f"lidar_beams: must be a multiple of lidar_bins ({self.lidar_bins}), got {self.lidar_beams!r}")


@dataclass
class EpisodeConfig:
    time_limit: float = positive(150.0)
    goal_tolerance: float = positive(0.5)
    end_on_rope_contact: bool = False
    waypoints: int = param(5, ge=1)
    waypoint_spacing: float = positive(0.5)
    history: int = param(4, ge=1)
    initial_rope_length: float = positive(1.1)


@dataclass
class RewardConfig:
    progress: float = nonnegative(1.0)
    force_rate: float = nonnegative(0.5)
    heading_rate: float = nonnegative(0.5)
    over_fmax: float = nonnegative(0.5)
    state_change: float = nonnegative(0.02)
    collision: float = nonnegative(2.0)
    rope_contact: float = nonnegative(0.01)
    success: float = nonnegative(2.0)
    # Scales that make each comfort cost of order 0.1-1 per episode at the simulated MPC's levels
    # (~20 N/s, ~0.35 rad/s): at Table I's levels the MPC's own comfort costs outweigh progress
    # and success, and standing still has the best return.
    force_rate_scale: float = positive(30.0)
    heading_rate_scale: float = positive(0.5)


@dataclass
class PlannerConfig:
    step_length: float = positive(0.25)
    heading_increment_deg: float = positive(7.5)
    max_dtheta_deg: float = positive(30.0)
    safety_margin: float = nonnegative(0.1)


@dataclass
class EnvConfig:
    scenario: str = param("corridor", check=_scenario)
    traction: str = param("fcd", choices=("fcd", "elastic", "inelastic"))
    locomotion: str = param("kinematic", choices=("kinematic",))
    obs_mode: str = param("dict", choices=("dict", "flat"))
    privileged: bool = False
    # env.render()'s camera: "chase" (oblique, follows robot and person) or "top" (map from above)
    render_view: str = param("chase", choices=("chase", "top"))
    rates: RatesConfig = field(default_factory=RatesConfig)
    robot: RobotConfig = field(default_factory=RobotConfig)
    rope: RopeConfig = field(default_factory=RopeConfig)
    fcd: FcdConfig = field(default_factory=FcdConfig)
    human: HumanConfig = field(default_factory=HumanConfig)
    sensors: SensorConfig = field(default_factory=SensorConfig)
    episode: EpisodeConfig = field(default_factory=EpisodeConfig)
    reward: RewardConfig = field(default_factory=RewardConfig)
    planner: PlannerConfig = field(default_factory=PlannerConfig)

    @property
    def substeps(self) -> int:
        return round(self.rates.physics_hz / self.rates.control_hz)


def load_env_config(path: str | Path | None = None, **overrides: Any) -> EnvConfig:
    """Read ``configs/env.yaml`` (or ``path``) and apply keyword overrides (nested dicts allowed)."""
    data = read_yaml(path or CONFIG_DIR / "env.yaml")
    return build(EnvConfig, merge(data, overrides))
