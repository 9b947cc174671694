"""Robot adapters behind one interface, and ``make_robot`` to pick one by name."""

from __future__ import annotations

import dataclasses
import importlib
from typing import Any

from .base import Robot, RobotError, RobotState

__all__ = ["ROBOTS", "Robot", "RobotError", "RobotState", "make_robot"]

# name -> "module:Class"; imported only when asked for, so a missing vendor SDK
# only matters to the robot that needs it.
ROBOTS: dict[str, str] = {
    "laikago": "deploy.robots.laikago:LaikagoRobot",
    "go1": "deploy.robots.go1:Go1Robot",
    "sim": "deploy.robots.sim:SimRobot",
}


def make_robot(name: str, **kwargs: Any) -> Robot:
    """Make the robot ``name``.

    If the class has a ``config_type`` dataclass, keyword arguments named like
    its fields build the config (``make_robot("go1", sdk_path=...)``); the rest
    go to the constructor (``lc=``, ``clock=``, ``sdk=``, ``config=``).
    """
    if name not in ROBOTS:
        raise ValueError(f"unknown robot {name!r}; known: {', '.join(sorted(ROBOTS))}")
    module, _, attr = ROBOTS[name].partition(":")
    robot_cls = getattr(importlib.import_module(module), attr)
    config_type = getattr(robot_cls, "config_type", None)
    if config_type is not None:
        fields = {f.name for f in dataclasses.fields(config_type)}
        config_kwargs = {k: kwargs.pop(k) for k in list(kwargs) if k in fields}
        if config_kwargs:
            if "config" in kwargs:
                raise ValueError(
                    f"make_robot({name!r}): give config= or its fields "
                    f"({', '.join(sorted(config_kwargs))}), not both"
                )
            kwargs["config"] = config_type(**config_kwargs)
    return robot_cls(**kwargs)
