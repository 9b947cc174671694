"""Closed-loop settings of the MPC controller, one dataclass a part (SI units): their types,
checks and why.

Their values live in configs/mpc.yaml alone, under `route`, `guidance`, `safe_stop`, `shield`
and `arrival` (`default_mpc_config().shield` and so on are the shipped ones).
"""

from __future__ import annotations

from dataclasses import dataclass


def _check(section: str, obj: object, at_least_one: tuple[str, ...] = (), positive: tuple[str, ...] = ()) -> None:
    """ValueError naming the first field (as mpc.yaml's key) out of its range."""
    for name in at_least_one:
        if getattr(obj, name) < 1:
            raise ValueError(f"mpc.{section}.{name} must be >= 1, got {getattr(obj, name)}")
    for name in positive:
        if not getattr(obj, name) > 0:
            raise ValueError(f"mpc.{section}.{name} must be > 0, got {getattr(obj, name)}")


@dataclass(frozen=True)
class RouteParams:
    """The reference path and the map as the controller uses them (`Route`, `MapPoints`)."""

    replan_deviation: float  # m: a person this far from the path gets a new one ...
    replan_interval: float  # ... at most once per this many seconds
    # plans and reposition poses keep the robot's centre this near the reference path while
    # more than route_free_near_goal of it is left: else the door across a corridor lures the
    # robot in (free space a rope length from a person leaving a room) and the person then
    # stands in the corridor between it and the way on
    route_width: float
    route_free_near_goal: float
    plan_obstacle_radius: float  # m: map points this near the person or robot go to stage 1 ...
    robot_obstacle_radius: float  # ... this near the robot to stage 2
    human_clearance: float  # m beyond r_h + r_d stage 2 keeps from the estimated person
    # where the robot and rope cannot follow the env's path, the route is planned with stops
    # (the A*'s stop edge at this cost, m: two state changes) ...
    stop_cost: float
    stop_lead: float  # ... and the force eases down once the person is this close to one (m)

    def __post_init__(self) -> None:
        _check("route", self, positive=("replan_deviation", "plan_obstacle_radius", "robot_obstacle_radius",
                                        "stop_cost", "stop_lead"))


@dataclass(frozen=True)
class GuidanceParams:
    """Stage 1 at 5 Hz and stage 2 tracking its plan (`Guidance`)."""

    plan_every: int  # control steps per stage-1 plan (20 Hz / 4 = 5 Hz)
    ref_force: float  # N: the reference path's speed is alpha*ref_force + beta ...
    ref_speed: tuple[float, float]  # ... clipped to this range (m/s)
    goal_extension: float  # m the reference continues past the path's end, straight
    max_planner_failures: int  # failed plans in a row before the safe stop
    max_robot_failures: int  # failed stage-2 solves in a row before the safe stop
    force_continuity: float  # N: plans start from the commanded force while the load cell is this close
    reel_margin: float  # m the planned rope lengths keep from the reel's travel limits
    fixed_rope_w_l: float  # 1/N^2: w_l with a fixed string, ties K dl to dF
    # s of a plan that must keep clear of the whole map for it to be taken; its tail beyond the
    # first unclear step is cut off (replanning at 5 Hz rarely reaches it)
    min_valid_plan: float

    def __post_init__(self) -> None:
        _check("guidance", self, at_least_one=("plan_every", "max_planner_failures", "max_robot_failures"),
               positive=("ref_force",))


@dataclass(frozen=True)
class SafeStopParams:
    """The safe stop: the force eased down, the robot repositioned (`SafeStop`, `SightPose`)."""

    # N/s the force drops at (over delta_F = 15 N/s: a walking person stops at once by the jerk
    # rule; slower, they walk on until F < F_th, into the obstacle ahead) ...
    stop_force_rate: float
    stop_force: float  # N ... to this, below F_th: the person stands, the rope stays taut
    reposition_speed: float  # m/s ...
    reposition_yaw_rate: float  # ... and rad/s of the repositioning
    # m/s the fixed point may move away from the person in a planned stop: the reel's force
    # loop pays the string out with an error that grows with that speed; over F_th they walk
    reposition_radial_speed: float
    # the robot repositions for a straight pull towards the farthest path point the person can
    # walk to in a line (their disk clear by r_h + half d_s), at most this far ahead (m)
    sight_lead: float
    sight_room: float  # m of clearance beyond r_d + d_s that takes the first pose in preference order
    reposition_tolerance: float  # m (and rad / 2) from that pose before plans resume ...
    reposition_timeout: float  # s ... or after this long repositioning (plus a route's time)
    # m the person may move (their stop takes a reaction time and a step) before that pose is
    # chosen anew: one chosen while they still walk can lean the robot against the way on
    retarget_distance: float

    def __post_init__(self) -> None:
        _check("safe_stop", self, positive=("stop_force_rate", "reposition_speed", "reposition_yaw_rate",
                                               "reposition_radial_speed"))


@dataclass(frozen=True)
class ShieldParams:
    """A walking person whose estimated track over ``horizon`` (reaction delay plus the 0.2 s
    decision step) comes within ``margin`` of a wall, nearing it by ``approach`` or more, is
    stopped at once by a force drop (the transition rule's jerk); then the safe stop
    repositions (`Shield`)."""

    horizon: float  # s
    margin: float  # m beyond r_h
    approach: float  # m the track nears the wall over the horizon: the estimate's lateral noise is below it


@dataclass(frozen=True)
class ArrivalParams:
    """A standing person this near the goal, with plans failing (the chain has no room beyond a
    goal by a wall), is pulled at ``force`` straight along the rope while walking that line
    reaches the goal before the rope is shorter than ``rope`` (`Arrival`)."""

    radius: float  # m from the goal
    force: float  # N, over F_th: they walk at alpha F + beta
    rope: float  # m from the person to the fixed point (robot contact at ~0.67 m)
