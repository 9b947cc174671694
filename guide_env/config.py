"""Typed parameters of the environment and the YAML loader that validates them.

``configs/env.yaml`` mirrors these dataclasses. :func:`build` makes any config dataclass from
a nested mapping (the env's, the MPC's, the map files', the training stages'): a key that is
not a field, a value of the wrong type, a non-finite float or a value outside the range its
field declares (:func:`param`) is a ``ConfigError`` naming the dotted key and the range.
"""

from __future__ import annotations

import copy
import dataclasses
import math
import types
import typing
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TypeVar

import yaml

CONFIG_DIR = Path(__file__).resolve().parent.parent / "configs"
T = TypeVar("T")


class ConfigError(ValueError):
    """A bad configuration key or value; the message names it."""


# ------------------------------------------------------------------------ declared ranges
@dataclass(frozen=True)
class Range:
    """What a field's value must be; :func:`param` declares it, :func:`build` enforces it.

    ``gt``/``ge``/``lt``/``le`` bound a number and ``choices`` lists the allowed values, of the
    value or of each item of a list; ``n`` is a list's length; ``low_high`` makes a list a
    ``[low, high]`` pair with low <= high; ``check(value)`` judges the whole value and returns
    what is wrong with it ("must be ...") or None.
    """

    gt: float | None = None
    ge: float | None = None
    lt: float | None = None
    le: float | None = None
    choices: tuple[Any, ...] | None = None
    n: int | None = None
    low_high: bool = False
    check: Callable[[Any], str | None] | None = None

    def validate(self, value: Any, name: str) -> None:
        """Raise a ``ConfigError`` naming ``name`` if ``value`` is out of range."""
        if isinstance(value, (list, tuple)):
            if self.n is not None and len(value) != self.n:
                raise ConfigError(f"{name}: must be a list of {self.n}, got {value!r}")
            if self.low_high and not (len(value) == 2 and value[0] <= value[1]):
                raise ConfigError(f"{name}: must be [low, high] with low <= high, got {value!r}")
            for i, item in enumerate(value):
                self._validate_item(item, f"{name}[{i}]")
        else:
            self._validate_item(value, name)
        problem = self.check(value) if self.check is not None else None
        if problem:
            raise ConfigError(f"{name}: {problem}, got {value!r}")

    def _validate_item(self, value: Any, name: str) -> None:
        if self.choices is not None and value not in self.choices:
            raise ConfigError(f"{name}: must be one of {self.choices}, got {value!r}")
        if isinstance(value, (int, float)) and not isinstance(value, bool) and not self._in_bounds(value):
            raise ConfigError(f"{name}: must be {self._bounds()}, got {value!r}")

    def _in_bounds(self, v: float) -> bool:
        return ((self.gt is None or v > self.gt) and (self.ge is None or v >= self.ge)
                and (self.lt is None or v < self.lt) and (self.le is None or v <= self.le))

    def _bounds(self) -> str:
        """The bounds in words: > 0, <= 1, in [0, 1], in (0, 1]."""
        lo = (">", "(", self.gt) if self.gt is not None else (">=", "[", self.ge) if self.ge is not None else None
        hi = ("<", ")", self.lt) if self.lt is not None else ("<=", "]", self.le) if self.le is not None else None
        if lo and hi:
            return f"in {lo[1]}{lo[2]:g}, {hi[2]:g}{hi[1]}"
        op, _, bound = lo or hi  # type: ignore[misc]
        return f"{op} {bound:g}"


def param(default: Any = dataclasses.MISSING, *, gt: float | None = None, ge: float | None = None,
          lt: float | None = None, le: float | None = None, choices: tuple[Any, ...] | None = None,
          n: int | None = None, low_high: bool = False, check: Callable[[Any], str | None] | None = None) -> Any:
    """A dataclass field with its declared :class:`Range` (a list default is copied per instance;
    no default makes the key required)::

        K: float = param(200.0, gt=0)                        # rope.K: must be > 0, got -5.0
        detect_dropout: float = param(0.02, ge=0, le=1)      # must be in [0, 1]
        lidar_beams: int = param(72, ge=1)
        traction: str = param("fcd", choices=("fcd", "elastic", "inelastic"))
        accel_max: list[float] = param([1.0, 1.0, 2.0], gt=0, n=3)
        step_hz: list[float] = param([1.6, 2.0], gt=0, low_high=True)
    """
    meta = {"range": Range(gt, ge, lt, le, None if choices is None else tuple(choices), n, low_high, check)}
    if isinstance(default, (list, dict, set)):
        return field(default_factory=lambda: copy.copy(default), metadata=meta)
    return field(default=default, metadata=meta)


def positive(default: Any = dataclasses.MISSING, **more: Any) -> Any:
    """``param(default, gt=0, ...)``: rates, stiffnesses, radii, time limits."""
    return param(default, gt=0, **more)


def nonnegative(default: Any = dataclasses.MISSING, **more: Any) -> Any:
    """``param(default, ge=0, ...)``: noise sigmas, dampings, weights."""
    return param(default, ge=0, **more)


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


# --------------------------------------------------------------------------------- loader
def build(cls: type[T], data: Mapping[str, Any] | None, prefix: str = "",
          implicit: Mapping[Any, Range] | None = None) -> T:
    """Make dataclass ``cls`` from a nested mapping; ``prefix`` ("mpc.", "rope.") starts the
    dotted keys errors name.

    Rejects unknown keys, missing required ones, wrong types, non-finite floats and values
    outside their field's :class:`Range`; ``implicit`` gives the range of fields that declare
    none, by type hint (``{int: Range(ge=1)}``). A ``ConfigError`` from ``cls``'s own
    ``__post_init__`` (keys relative to ``cls``) gets ``prefix`` too. Values not given keep the
    field defaults, which are not checked.
    """
    where = prefix.rstrip(".")
    data = {} if data is None else data
    if not isinstance(data, Mapping):
        raise ConfigError(f"{where or 'config'}: must be a mapping, got {data!r}")
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls) if f.init}  # type: ignore[arg-type]
    kwargs: dict[str, Any] = {}
    for key, value in data.items():
        name = f"{prefix}{key}"
        if key not in fields:
            raise ConfigError(f"{name}: unknown key; allowed here: {sorted(fields)}")
        kwargs[key] = _coerce(hints[key], value, name, implicit)
        declared = fields[key].metadata.get("range") or (implicit or {}).get(hints[key])
        if declared is not None:
            declared.validate(kwargs[key], name)
    required = [n for n, f in fields.items()
                if f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING]  # type: ignore[misc]
    missing = sorted(set(required) - set(kwargs))
    if missing:
        raise ConfigError(f"{where + ': ' if where else ''}lacks required keys {missing}")
    try:
        return cls(**kwargs)
    except ConfigError as e:
        raise ConfigError(f"{prefix}{e}") from None


def _coerce(hint: Any, value: Any, name: str, implicit: Mapping[Any, Range] | None = None) -> Any:
    if dataclasses.is_dataclass(hint):
        return build(hint, value, prefix=f"{name}.", implicit=implicit)
    origin = typing.get_origin(hint)
    if origin is list:
        (item,) = typing.get_args(hint)
        if not isinstance(value, (list, tuple)):
            raise ConfigError(f"{name}: must be a list, got {value!r}")
        return [_coerce(item, v, f"{name}[{i}]", implicit) for i, v in enumerate(value)]
    if origin is tuple:
        items = typing.get_args(hint)
        variadic = len(items) == 2 and items[1] is Ellipsis
        if not isinstance(value, (list, tuple)) or (not variadic and len(value) != len(items)):
            size = "" if variadic else f" of {len(items)}"
            raise ConfigError(f"{name}: must be a list{size}, got {value!r}")
        kinds = [items[0]] * len(value) if variadic else items
        return tuple(_coerce(k, v, f"{name}[{i}]", implicit) for i, (k, v) in enumerate(zip(kinds, value)))
    if origin in (typing.Union, types.UnionType):
        if value is None and type(None) in typing.get_args(hint):
            return None
        hint = next(a for a in typing.get_args(hint) if a is not type(None))
    if hint is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"{name}: must be true or false, got {value!r}")
        return value
    if hint in (int, float):
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(f"{name}: must be a number, got {value!r}")
        if not math.isfinite(value):
            raise ConfigError(f"{name}: must be a finite number, got {value!r}")
        if hint is int and not float(value).is_integer():
            raise ConfigError(f"{name}: must be an integer, got {value!r}")
        return hint(value)
    if hint is str:
        if not isinstance(value, str):
            raise ConfigError(f"{name}: must be a string, got {value!r}")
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


def read_yaml(path: str | Path, what: str = "config file") -> dict[str, Any]:
    """The mapping a YAML file holds ({} if empty); errors name the file as ``what``."""
    path = Path(path)
    try:
        data = yaml.safe_load(path.read_text())
    except FileNotFoundError:
        raise ConfigError(f"{what} not found: {path}") from None
    except yaml.YAMLError as e:
        raise ConfigError(f"{what} {path} is not valid YAML: {e}") from None
    if data is None:
        return {}
    if not isinstance(data, dict):
        raise ConfigError(f"{what} {path} must hold a mapping at the top level")
    return data


def load_env_config(path: str | Path | None = None, **overrides: Any) -> EnvConfig:
    """Read ``configs/env.yaml`` (or ``path``) and apply keyword overrides (nested dicts allowed)."""
    data = read_yaml(path or CONFIG_DIR / "env.yaml")
    return build(EnvConfig, merge(data, overrides))
