"""Heap-based A* reference path for the human (paper, Path Planning).

A node is the human pose (x, y, theta_h); a transition is one human step of ``step_length``
whose heading turns by a multiple of ``heading_increment``, at most ``max_dtheta``. The step
cost is the paper's norm of the (x, y, theta) difference, the heading weighted by
``theta_weight`` (m/rad). The heuristic is position-only: the Euclidean distance to the goal
region (the paper's), or by default a geodesic lower bound (a Dijkstra over the cells with the
human's clearance, divided by its worst-case overestimate of 3 %), which keeps a maze-like map
from flooding the search; both ignore the heading. ``heuristic_weight`` > 1 inflates it
(weighted A*): the path costs at most that factor more than the optimum, and the search,
which otherwise expands every small heading wiggle that the turn cost makes nearly as cheap,
is one to two orders of magnitude faster (1.5 costs < 3 % of length on the built-in routes).

The lattice (clearance lookups, precomputed samples, the geodesic heuristic) and the test of
which steps the robot can follow are :mod:`guide_env.lattice`; turning the nodes into the
smoothed reference path is :mod:`guide_env.path_finish`.

Where the robot and rope cannot follow a step the person can walk (a narrow bend, a door
opening sideways off a corridor), the search may take a stop edge (``stop_cost`` set): the
person stands, the robot repositions, and the person walks on in any direction, as a standing
person turns on the spot towards the pull (``start_turn``). The robot's move is not checked,
only its pose for the next step. It costs two state changes (``stop_cost``, m), so a route
stops only where no walk of that much less length passes; the path's ``stops`` are where the
person stands. The env's path (:func:`episode_reference_path`) falls back to the person's alone
(``robot_check=False``) where no route lets the robot and rope follow: whether they can is the
controller's problem.

Where no route with the paper's robot yaw offsets (``robot_yaw_offsets``, within its
phi_theta = 60 degrees of the rope) lets the chain follow, the search runs again with
``gentle_yaw_offsets`` added, on a finer lattice (``gentle_step_length``), the robot keeping
``gentle_robot_margin`` from walls: a pull of under F_th + a few newtons may leave the robot
standing across the rope, so that its body fits a 1.0 m corridor while the rope runs diagonally
round the bend (a departure from the paper: the MPC's stage 1 keeps such yaws to gentle pulls,
and both stages keep the robot half the safety margin from walls there, the person the whole).
The finer lattice is needed because a bend into a 1.0 m corridor leaves the person a band of
0.2 m, which a 0.25 m step overshoots. A stop does not help there: it re-aims the rope, but the
walking person still walks along it, with the robot 1.25 m or more ahead.

Controllers replan by calling :func:`replan` (the same function) with the current human pose.
"""

from __future__ import annotations

import dataclasses
import heapq
import math
from dataclasses import dataclass

import numpy as np

from guide_env.lattice import _Expansion, _Frame, _Lattice, _lattice, _successors, walkable_steps
from guide_env.maps import OccupancyGrid
from guide_env.path_finish import finish_path
from guide_env.reference_path import ReferencePath

_GEODESIC_OVERESTIMATE = 1.03  # bound on how much the distance graph overestimates (see lattice._grid_distance)


class PlanningError(ValueError):
    """No reference path can be planned; the message says why."""


@dataclass(frozen=True)
class PlannerParams:
    """A* lattice, clearances and the robot-chain geometry (SI units, radians)."""

    step_length: float = 0.25  # Delta L, one human step
    heading_increment: float = math.radians(7.5)  # Delta theta quantum, divides 2 pi
    max_dtheta: float = math.radians(30.0)  # largest heading change per step
    # Largest heading change of the first step: a standing person turns on the spot toward
    # the pull (pi: any). Replanning while walking may pass max_dtheta.
    start_turn: float = math.pi
    theta_weight: float = 1.0  # m/rad; 1 is the paper's plain norm of (x, y, theta)
    heuristic: str = "geodesic"  # or "euclidean", the paper's
    heuristic_weight: float = 1.5  # weighted A*: cost <= this x optimal; 1 is plain A*
    human_radius: float = 0.3  # r_h
    safety_margin: float = 0.1  # d_s
    robot_margin: float | None = None  # m the robot's circles keep beyond their radius; None: d_s
    robot_check: bool = True  # False plans for the human alone
    rope_lengths: tuple[float, ...] = (1.2, 1.05, 1.4, 0.9, 1.6)  # l, nominal first
    robot_yaw_offsets: tuple[float, ...] = (0.0, math.radians(30.0), -math.radians(30.0),
                                            math.radians(60.0), -math.radians(60.0))
    d_cf: float = 0.35
    robot_circle_radius: float = 0.2  # r_d
    robot_circle_offset: float = 0.18  # circles at +- this along the body axis
    rope_margin: float = 0.05  # clearance of the rope segment to walls
    goal_tolerance: float | None = None  # None: one step
    position_bin: float = 0.1  # closed-set cell size (m)
    resample_spacing: float = 0.2  # output spacing, the human step
    smooth_sigma: float = 0.3  # Gaussian smoothing (m of arc) of the output; 0 turns it off
    max_expansions: int = 150_000  # ~15 s of search before giving up
    # m, the cost of a stop edge (two state changes: stand, walk on); None plans no stops
    stop_cost: float | None = None
    # robot yaw offsets of a gentle pull, tried (with the others, on a lattice of
    # gentle_step_length) only where none of robot_yaw_offsets lets the chain follow; () never
    gentle_yaw_offsets: tuple[float, ...] = ()
    gentle_step_length: float = 0.15
    gentle_robot_margin: float = 0.085  # m the robot's circles keep from walls on that search
    gentle_max_expansions: int = 40_000  # its budget: with the robot configuration in the state, a failing search is long
    # the robot configuration is part of the search state, not a greedy witness: slower, but a
    # configuration chosen early cannot close the route another would pass (stops and the
    # gentle search, whose routes are that tight, always do this)
    configuration_state: bool = False

    def __post_init__(self) -> None:
        positive = ("step_length", "heading_increment", "max_dtheta", "start_turn", "human_radius", "d_cf",
                    "robot_circle_radius", "position_bin", "resample_spacing", "gentle_step_length")
        for name in positive:
            if not getattr(self, name) > 0:
                raise ValueError(f"PlannerParams.{name} must be > 0, got {getattr(self, name)}")
        for name in ("theta_weight", "safety_margin", "robot_circle_offset", "rope_margin", "smooth_sigma",
                     "gentle_robot_margin"):
            if not getattr(self, name) >= 0:
                raise ValueError(f"PlannerParams.{name} must be >= 0, got {getattr(self, name)}")
        n = 2 * math.pi / self.heading_increment
        if abs(n - round(n)) > 1e-6:
            raise ValueError(f"PlannerParams.heading_increment must divide 2 pi, got {self.heading_increment}")
        if self.max_dtheta < self.heading_increment - 1e-12:
            raise ValueError("PlannerParams.max_dtheta must be >= heading_increment")
        if not self.heuristic_weight >= 1.0:
            raise ValueError(f"PlannerParams.heuristic_weight must be >= 1, got {self.heuristic_weight}")
        if self.heuristic not in ("geodesic", "euclidean"):
            raise ValueError(f"PlannerParams.heuristic must be 'geodesic' or 'euclidean', got {self.heuristic!r}")
        if not self.rope_lengths or min(self.rope_lengths) <= 0:
            raise ValueError(f"PlannerParams.rope_lengths must be non-empty and > 0, got {self.rope_lengths}")
        if not self.robot_yaw_offsets or max(abs(y) for y in self.robot_yaw_offsets) > math.pi / 2 + 1e-9:
            raise ValueError("PlannerParams.robot_yaw_offsets must be non-empty and within +-pi/2")
        if self.goal_tolerance is not None and not self.goal_tolerance > 0:
            raise ValueError(f"PlannerParams.goal_tolerance must be > 0, got {self.goal_tolerance}")
        if self.robot_margin is not None and not self.robot_margin >= 0:
            raise ValueError(f"PlannerParams.robot_margin must be >= 0 or None, got {self.robot_margin}")
        if self.stop_cost is not None and not self.stop_cost >= 0:
            raise ValueError(f"PlannerParams.stop_cost must be >= 0 or None, got {self.stop_cost}")
        if self.max_expansions < 1 or self.gentle_max_expansions < 1:
            raise ValueError("PlannerParams.max_expansions and gentle_max_expansions must be >= 1")

    def gentle(self) -> PlannerParams | None:
        """The search where gentle pulls may turn the robot across the rope: every yaw offset,
        on the finer lattice, the robot keeping gentle_robot_margin; None if there are no gentle
        offsets (or no robot check)."""
        if not (self.robot_check and self.gentle_yaw_offsets):
            return None
        return dataclasses.replace(
            self, robot_yaw_offsets=self.robot_yaw_offsets + self.gentle_yaw_offsets, gentle_yaw_offsets=(),
            step_length=self.gentle_step_length, position_bin=min(self.position_bin, self.gentle_step_length / 3),
            robot_margin=self.gentle_robot_margin, configuration_state=True, max_expansions=self.gentle_max_expansions)

    @property
    def human_clearance(self) -> float:
        return self.human_radius + self.safety_margin

    @property
    def robot_clearance(self) -> float:
        return self.robot_circle_radius + (self.safety_margin if self.robot_margin is None else self.robot_margin)

    @property
    def tolerance(self) -> float:
        return self.step_length if self.goal_tolerance is None else self.goal_tolerance


def _as_vector(v: object, n: int, name: str) -> np.ndarray:
    a = np.asarray(v, dtype=float).ravel()
    if a.shape != (n,) or not np.isfinite(a).all():
        raise ValueError(f"{name} must be {n} finite numbers, got {v!r}")
    return a


def plan_reference_path(grid: OccupancyGrid, start: np.ndarray, goal: np.ndarray,
                        params: PlannerParams = PlannerParams()) -> ReferencePath:
    """A* reference path for the human from ``start`` (x, y, heading) to ``goal`` (x, y).

    Raises PlanningError if the start or goal lacks clearance, no walkable corridor connects
    them, or (with ``robot_check``) no route lets the robot and rope follow, even with stops if
    ``stop_cost`` allows them and with gentle pulls if ``gentle_yaw_offsets`` allows them.
    """
    start = _as_vector(start, 3, "start (x, y, heading)")
    goal = _as_vector(goal, 2, "goal (x, y)")
    lat = _lattice(grid, params)
    need = params.human_clearance
    for label, xy in (("start", start[:2]), ("goal", goal)):
        c = float(grid.clearance(xy))
        if c < need:
            raise PlanningError(f"{label} ({xy[0]:.2f}, {xy[1]:.2f}) is inside an obstacle or too close "
                                f"to a wall: clearance {c:.2f} m < needed {need:.2f} m")
    dist = lat.geodesic(goal)
    sx, sy = (int(v) for v in lat.to_cell(start[:2]))
    if not np.isfinite(dist[sy, sx]):
        raise PlanningError(f"goal ({goal[0]:.2f}, {goal[1]:.2f}) is unreachable from start "
                            f"({start[0]:.2f}, {start[1]:.2f}): no corridor with {need:.2f} m of "
                            "clearance connects them")
    try:
        nodes, stops, poses = _astar(lat, start, goal, dist if params.heuristic == "geodesic" else None)
    except PlanningError:
        gentle = params.gentle()
        if gentle is None:
            raise
        lat = _lattice(grid, gentle)
        nodes, stops, poses = _astar(lat, start, goal, lat.geodesic(goal) if gentle.heuristic == "geodesic" else None)
        return finish_path(lat, nodes, goal, stops, poses, gentle=True)
    return finish_path(lat, nodes, goal, stops, poses, gentle=False)


def env_planner_params(cfg) -> PlannerParams:
    """The A*'s parameters from an env config (``EnvConfig``): GuideEnv's, the MPC's route's
    and the deploy loop's reference path are the same."""
    p, r = cfg.planner, cfg.robot
    return PlannerParams(
        step_length=p.step_length, heading_increment=math.radians(p.heading_increment_deg),
        max_dtheta=math.radians(p.max_dtheta_deg), human_radius=cfg.human.radius,
        safety_margin=p.safety_margin, d_cf=r.d_cf, robot_circle_radius=r.body_circle_radius,
        robot_circle_offset=r.body_circle_offset,
        gentle_yaw_offsets=tuple(s * math.radians(a) for a in p.gentle_yaw_deg for s in (1.0, -1.0)),
        gentle_step_length=p.gentle_step_length, gentle_robot_margin=p.gentle_robot_margin,
        gentle_max_expansions=p.gentle_max_expansions,
    )


def episode_reference_path(grid: OccupancyGrid, start: np.ndarray, goal: np.ndarray,
                           params: PlannerParams) -> ReferencePath:
    """The env's reference path: the route the robot and rope can follow where there is one,
    else the person's alone (``robot_check`` off), so that every scenario a person can walk is
    an episode. Raises PlanningError only if no person can walk from start to goal."""
    try:
        return plan_reference_path(grid, start, goal, params)
    except PlanningError:
        if not params.robot_check:
            raise
    return plan_reference_path(grid, start, goal, dataclasses.replace(params, robot_check=False))


# Controllers call this each time they replan, with the current human pose as the start.
replan = plan_reference_path


def _astar(lat: _Lattice, start: np.ndarray, goal: np.ndarray,
           dist: np.ndarray | None) -> tuple[np.ndarray, list[int], list[tuple[float, float, float]]]:
    """Lattice A*: the node poses (n, 3) from start to the node that reached the goal, the
    indices of the nodes where the person stands (a stop edge leaves them), and at each the
    robot pose (x, y, yaw) its next step takes, the one the robot repositions to."""
    p, grid = lat.p, lat.grid
    inc, L, tol, res = p.heading_increment, p.step_length, p.tolerance, lat.res
    theta0 = float(start[2])
    c, s = math.cos(theta0), math.sin(theta0)

    def rotate(o: np.ndarray) -> np.ndarray:
        return np.stack([c * o[..., 0] - s * o[..., 1], s * o[..., 0] + c * o[..., 1]], axis=-1)

    off = rotate(lat.static_local)
    motion = rotate(lat.motion_local) if p.robot_check else None
    heading = theta0 + np.arange(lat.n_head) * inc
    e = np.stack([np.cos(heading), np.sin(heading)], axis=-1)  # (K, 2)
    steps = L / res * e
    robot_yaw = heading[:, None] + lat.cfg_yaw[None, :]  # (K, C)
    robot_off = (lat.cfg_l[None, :, None] * e[:, None, :]
                 + p.d_cf * np.stack([np.cos(robot_yaw), np.sin(robot_yaw)], axis=-1)) / res
    frame = _Frame(lat, off, motion, robot_off, robot_yaw, steps)
    gx, gy, w = float(goal[0]), float(goal[1]), p.heuristic_weight
    ox, oy = grid.origin[0] - lat.pad * res, grid.origin[1] - lat.pad * res  # padded-grid origin
    if dist is not None:
        hflat = (w * np.maximum(dist / _GEODESIC_OVERESTIMATE - res, 0.0)).ravel().tolist()
        fw = lat.fw

        def h(x: float, y: float) -> float:
            return hflat[int((y - oy) / res) * fw + int((x - ox) / res)]
    else:
        def h(x: float, y: float) -> float:
            return w * max(0.0, math.hypot(gx - x, gy - y) - tol)

    pb = p.position_bin
    nby, nbx = (int(math.ceil(n * res / pb)) + 1 for n in lat.field.shape)
    cos_t, sin_t = e[:, 0].tolist(), e[:, 1].tolist()
    n_head = lat.n_head
    stops_allowed = p.robot_check and p.stop_cost is not None
    # The search state is the position bin and heading; with stops, the robot configuration
    # too: a stop repositions the robot, so a bin reached by walking with one configuration
    # must not close it to the other that a stop gives.
    with_cfg = p.robot_check and (stops_allowed or p.configuration_state)
    n_cfg = len(lat.cfg_l) if with_cfg else 1
    best_g: dict[int, float] = {}
    closed: set[int] = set()

    def state(bx: int, by: int, k: int, cfg: int) -> int:
        return ((by * nbx + bx) * n_head + k) * n_cfg + (cfg if with_cfg else 0)
    # Node storage: position, heading index, robot configuration, parent, cost so far, and
    # whether its parent edge is a stop edge.
    xs, ys, ks, cfgs, parents, gs = [float(start[0])], [float(start[1])], [0], [0], [-1], [0.0]
    stopped = [False]
    heap = [(h(xs[0], ys[0]), 0.0, 0)]  # (f, -g, node): ties go deepest first
    expansions = 0
    while heap:
        _, _, i = heapq.heappop(heap)
        x, y, k = xs[i], ys[i], ks[i]
        key = state(int((x - ox) / pb), int((y - oy) / pb), k, cfgs[i])
        if key in closed:
            continue
        closed.add(key)
        if math.hypot(gx - x, gy - y) <= tol:
            ids = []
            while i >= 0:
                ids.append(i)
                i = parents[i]
            ids.reverse()
            out = np.array([(xs[j], ys[j], theta0 + ks[j] * inc) for j in ids])
            stops = [n for n in range(len(ids) - 1) if stopped[ids[n + 1]]]
            poses = []
            for n in stops:
                j = ids[n + 1]
                cx, cy = frame.robot_off[ks[j], cfgs[j]] * res
                poses.append((xs[j] + float(cx), ys[j] + float(cy), float(frame.robot_yaw[ks[j], cfgs[j]])))
            return out, stops, poses
        expansions += 1
        if expansions > p.max_expansions:
            break
        u = np.array([(x - ox) / res, (y - oy) / res])
        g = gs[i]
        kcs = (k + lat.turns) % n_head if i else lat.start_turns
        children = [(kc, cfg, False) for kc, cfg in _successors(frame, _Expansion(u, k, kcs, cfgs[i] if i else None))]
        if stops_allowed and i and len(children) < int(walkable_steps(lat, frame.off, u, kcs).sum()):
            # the robot or rope blocks a step the person can take: offer the stop edge
            children += [(kc, cfg, True) for kc, cfg in _successors(frame, _Expansion(u, k, lat.start_turns, None))]
        for kc, cfg, stop in children:
            nx, ny = x + L * cos_t[kc], y + L * sin_t[kc]
            child = state(int((nx - ox) / pb), int((ny - oy) / pb), kc, cfg)
            ng = g + lat.step_cost[(kc - k) % n_head] + (p.stop_cost if stop else 0.0)
            if child in closed or ng >= best_g.get(child, math.inf):
                continue
            hn = h(nx, ny)
            if hn == math.inf:  # cut off from the goal region: a dead end
                continue
            best_g[child] = ng
            xs.append(nx), ys.append(ny), ks.append(kc), cfgs.append(cfg), parents.append(i), gs.append(ng)
            stopped.append(stop)
            heapq.heappush(heap, (ng + hn, -ng, len(xs) - 1))
    why = (f"search stopped after {p.max_expansions} expansions (raise PlannerParams.max_expansions)"
           if heap else "every walkable route has a bend too tight for the robot and rope to follow"
           + ("" if stops_allowed else " (PlannerParams.stop_cost lets the person stop while the robot repositions)"))
    raise PlanningError(f"no reference path from ({start[0]:.2f}, {start[1]:.2f}) to ({gx:.2f}, {gy:.2f}): {why}")
