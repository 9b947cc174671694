"""The paper's two-stage MPC: human motion planner (stage 1), robot tracking MPC
(stage 2) and the adaptive identification of the force-velocity law."""

from .human_planner import HumanMotionPlanner, HumanPlan, next_state, walking_speed
from .identification import fit_displacement, force_reference
from .params import (
    HumanPlannerParams,
    IdentificationParams,
    IpoptOptions,
    MPCConfig,
    RobotGeometry,
    RobotMPCParams,
    load_mpc_config,
)
from .robot_mpc import RobotMPC, RobotPlan, select_obstacles
from .solver import PlanFailed

__all__ = [
    "HumanMotionPlanner",
    "HumanPlan",
    "HumanPlannerParams",
    "IdentificationParams",
    "IpoptOptions",
    "MPCConfig",
    "PlanFailed",
    "RobotGeometry",
    "RobotMPC",
    "RobotMPCParams",
    "RobotPlan",
    "fit_displacement",
    "force_reference",
    "load_mpc_config",
    "next_state",
    "select_obstacles",
    "walking_speed",
]
