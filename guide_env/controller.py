"""The one controller protocol, the helper that steps a controller, and the action scaling.

Every controller (MPC, PPO, baselines) sees only what a real robot has: the scenario (map,
goal, reference path, the robot's documented limits) at reset and the observation at each step.
Every run loop (evaluation, deployment, demonstrations, videos, benchmarks) steps it through
:class:`ControllerStepper`, which forwards what the controller offers.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from types import MappingProxyType
from typing import Any, Protocol

import numpy as np

from guide_env.config import EnvConfig
from guide_env.maps import OccupancyGrid


@dataclass(frozen=True, eq=False)
class ScenarioInfo:
    """What a controller is told at reset."""

    name: str
    grid: OccupancyGrid
    goal: np.ndarray
    reference_path: object  # guide_env.planning.ReferencePath
    config: EnvConfig
    dt: float


class Controller(Protocol):
    """``reset`` once per episode, then ``act`` once per control step with the Dict observation.

    ``name``, ``reset`` and ``act`` are required. ``human_params``, ``stats`` and
    ``planned_series`` are optional: a controller without them is read with the defaults
    below (a subclass of this protocol inherits them), by :class:`ControllerStepper` only.
    """

    name: str
    #: The person's identified (alpha, beta) once known, else None: the UKF's walking model.
    human_params: tuple[float, float] | None = None
    #: Counters of the episode so far; the evaluation keeps the numeric ones with its results.
    stats: Mapping[str, Any] = MappingProxyType({})

    def reset(self, info: ScenarioInfo) -> None: ...

    def act(self, observation: dict[str, np.ndarray]) -> np.ndarray: ...

    def planned_series(self) -> dict[str, np.ndarray] | None:
        """The planned row's series of the episode so far (``t``, ``force``, ``direction``), or None."""
        return None


class ControllerStepper:
    """Steps a controller and forwards what it offers to the run loop.

    ``act`` runs ``controller.act`` and then, when the controller's ``human_params`` differ
    from the last forwarded ones, calls ``set_human_params(alpha, beta)`` (the run loop's UKF).
    ``stats`` and ``planned_series`` read the controller's, or the protocol's defaults.
    """

    def __init__(self, controller: Controller, set_human_params: Callable[[float, float], None]) -> None:
        self.controller = controller
        self.set_human_params = set_human_params
        self.human_params: tuple[float, float] | None = None  # the last forwarded

    @classmethod
    def for_env(cls, controller: Controller, env: Any) -> ControllerStepper:
        """A stepper forwarding to a GuideEnv's UKF (``env`` may be wrapped)."""
        return cls(controller, env.unwrapped.set_estimator_human_params)

    def reset(self, info: ScenarioInfo) -> None:
        self.human_params = None
        self.controller.reset(info)

    def act(self, observation: dict[str, np.ndarray]) -> np.ndarray:
        action = self.controller.act(observation)
        offered = getattr(self.controller, "human_params", None)
        if offered is not None and offered != self.human_params:
            self.human_params = offered
            self.set_human_params(*offered)
        return action

    def stats(self) -> dict[str, Any]:
        return dict(getattr(self.controller, "stats", None) or {})

    def planned_series(self) -> dict[str, np.ndarray] | None:
        planned = getattr(self.controller, "planned_series", None)
        return planned() if callable(planned) else None


@dataclass(frozen=True)
class ActionScale:
    """Action (-1..1)^4 <-> (vx m/s, vy m/s, yaw_rate rad/s, F_cmd N); 0 means zero velocity."""

    vx_min: float
    vx_max: float
    vy_max: float
    yaw_rate_max: float
    force_max: float

    @staticmethod
    def from_config(cfg: EnvConfig) -> "ActionScale":
        r = cfg.robot
        return ActionScale(r.vx_min, r.vx_max, r.vy_max, r.yaw_rate_max, cfg.fcd.command_max)

    def to_command(self, action: np.ndarray) -> np.ndarray:
        """Commands (..., 4) of actions (..., 4): one env's or a batch's."""
        a = np.clip(action, -1.0, 1.0)
        vx = a[..., 0] * np.where(a[..., 0] >= 0, self.vx_max, -self.vx_min)
        return np.stack([vx, a[..., 1] * self.vy_max, a[..., 2] * self.yaw_rate_max, 0.5 * (a[..., 3] + 1.0) * self.force_max],
                        axis=-1)

    def to_action(self, command: np.ndarray) -> np.ndarray:
        vx, vy, w, f = command
        ax = vx / self.vx_max if vx >= 0 else vx / -self.vx_min
        a = np.array([ax, vy / self.vy_max, w / self.yaw_rate_max, 2.0 * f / self.force_max - 1.0])
        return np.clip(a, -1.0, 1.0).astype(np.float32)
