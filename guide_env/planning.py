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

A transition is accepted only if the robot can follow it. The paper assumes the human walks in
the force direction, so the rope lies along the step heading: the fixed point is
``x^f = x^h + l e_theta`` and the robot centre ``x^d = x^f + d_cf e_yaw`` (the paper's
``x^h + l e_F + d_cf e_theta``). For some robot configuration, a rope length from
``rope_lengths`` and a yaw offset (robot yaw minus rope direction) from ``robot_yaw_offsets``,
tried aligned-first: the human keeps ``r_h + d_s`` of clearance along the step (clearance is
per map cell; the step is sampled every half cell, as ``OccupancyGrid.segment_is_free`` does),
both robot body circles keep ``r_d + d_s``, the rope keeps ``rope_margin``, and the robot can
move from its previous pose to the new one. The paper checks that last point with a BFS over
the grid; here the straight (x, y, yaw) interpolation between the two robot poses is sampled
once per map cell (the ``d_s`` margin covers the gaps), which rejects a transition that only a
detour would allow. A step keeps its parent's configuration where that passes, else takes the
first that passes in preference order (aligned yaw first, then ``rope_lengths`` in order); the
configuration is a witness, not part of the search state (greedy: a choice can close a route
that another would have left open). Keeping it also makes the common step one precomputed
lookup. The robot pose of the start node is not checked: the robot is wherever it is; the
first step's pose is.

Controllers replan by calling :func:`replan` (the same function) with the current human pose.
"""

from __future__ import annotations

import heapq
import math
import weakref
from dataclasses import dataclass, field

import numpy as np
from scipy import ndimage, sparse
from scipy.sparse import csgraph

from guide_env.geometry import body_circles_batch, segment_projections, wrap_angle, wrap_float
from guide_env.maps import OccupancyGrid

_GEODESIC_OVERESTIMATE = 1.03  # bound on how much the distance graph overestimates (see _grid_distance)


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

    def __post_init__(self) -> None:
        positive = ("step_length", "heading_increment", "max_dtheta", "start_turn", "human_radius", "d_cf",
                    "robot_circle_radius", "position_bin", "resample_spacing")
        for name in positive:
            if not getattr(self, name) > 0:
                raise ValueError(f"PlannerParams.{name} must be > 0, got {getattr(self, name)}")
        for name in ("theta_weight", "safety_margin", "robot_circle_offset", "rope_margin", "smooth_sigma"):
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
        if not self.robot_yaw_offsets or max(abs(y) for y in self.robot_yaw_offsets) >= math.pi / 2:
            raise ValueError("PlannerParams.robot_yaw_offsets must be non-empty and within +-pi/2")
        if self.goal_tolerance is not None and not self.goal_tolerance > 0:
            raise ValueError(f"PlannerParams.goal_tolerance must be > 0, got {self.goal_tolerance}")
        if self.max_expansions < 1:
            raise ValueError("PlannerParams.max_expansions must be >= 1")

    @property
    def human_clearance(self) -> float:
        return self.human_radius + self.safety_margin

    @property
    def robot_clearance(self) -> float:
        return self.robot_circle_radius + self.safety_margin

    @property
    def tolerance(self) -> float:
        return self.step_length if self.goal_tolerance is None else self.goal_tolerance


@dataclass(frozen=True, eq=False)
class ReferencePath:
    """A human reference path: ``points`` (n, 3) = (x, y, heading), ``arc_length`` (n,) from 0."""

    points: np.ndarray
    arc_length: np.ndarray = field(init=False)

    def __post_init__(self) -> None:
        pts = np.asarray(self.points, dtype=float)
        if pts.ndim != 2 or pts.shape[1] != 3 or len(pts) < 1 or not np.isfinite(pts).all():
            raise ValueError(f"points must be finite with shape (n >= 1, 3), got {pts.shape}")
        seg = np.hypot(*np.diff(pts[:, :2], axis=0).T)
        object.__setattr__(self, "points", pts)
        object.__setattr__(self, "arc_length", np.concatenate([[0.0], np.cumsum(seg)]))

    @property
    def length(self) -> float:
        return float(self.arc_length[-1])

    def point_at(self, s: float | np.ndarray) -> np.ndarray:
        """(x, y) at arc length s (clamped to the path), shape (2,) or (..., 2)."""
        s = np.clip(np.asarray(s, dtype=float), 0.0, self.length)
        return np.stack([np.interp(s, self.arc_length, self.points[:, 0]),
                         np.interp(s, self.arc_length, self.points[:, 1])], axis=-1)

    def point_beyond(self, s: float) -> np.ndarray:
        """(x, y) at arc length s, continued straight past the end along the last heading.

        Controllers aim the robot a rope length ahead of the person, which near the goal lies
        past the path's end.
        """
        if s <= self.length:
            return self.point_at(s)
        heading = float(self.points[-1, 2])
        return self.point_at(self.length) + (s - self.length) * np.array([math.cos(heading), math.sin(heading)])

    def waypoints_ahead(self, s: float, count: int, spacing: float) -> np.ndarray:
        """(count, 2) points at s + spacing, s + 2 spacing, ...; past the goal they repeat it."""
        if count < 0 or not spacing > 0:
            raise ValueError(f"need count >= 0 and spacing > 0, got {count}, {spacing}")
        return self.point_at(s + spacing * np.arange(1, count + 1)).reshape(count, 2)

    def distance_to(self, xy: np.ndarray) -> np.ndarray:
        """Distance (m) of each point of xy (n, 2) to the path's polyline, shape (n,)."""
        p = np.asarray(xy, dtype=float).reshape(-1, 2)
        if len(self.points) == 1:
            return np.linalg.norm(p - self.points[0, :2], axis=1)
        _, d2 = segment_projections(p, self.points[:-1, :2], self.points[1:, :2])
        return np.sqrt(d2.min(axis=1))

    def project(self, xy: np.ndarray, hint_s: float | None = None, window: float = 2.0) -> float:
        """Arc length of the path point nearest to xy.

        With ``hint_s`` (the previous projection) only segments within ``window`` metres of
        arc length of it are searched, so where the path passes near itself the progress does
        not jump to the other pass.
        """
        p = np.asarray(xy, dtype=float)[:2]
        if len(self.points) == 1:
            return 0.0
        a, b = self.points[:-1, :2], self.points[1:, :2]
        s0, s1 = self.arc_length[:-1], self.arc_length[1:]
        if hint_s is not None:
            keep = (s1 >= hint_s - window) & (s0 <= hint_s + window)
            if keep.any():
                a, b, s0, s1 = a[keep], b[keep], s0[keep], s1[keep]
        t, d2 = segment_projections(p[None], a, b)
        i = int(np.argmin(d2[0]))
        return float(s0[i] + t[0, i] * (s1[i] - s0[i]))


class _Lattice:
    """Everything about one (grid, params) pair that does not depend on start or goal.

    The clearance field is padded by more than the chain's reach, so a lookup at a point
    derived from a walkable human position never needs a bounds check. Static samples (the
    human's step, robot circles, rope) depend only on the child's heading and configuration and
    are stored as offsets; motion samples also depend on the parent's pose and are built per
    expansion for the few candidates that need them.
    """

    def __init__(self, grid: OccupancyGrid, p: PlannerParams) -> None:
        self.grid, self.p, self.res = grid, p, grid.resolution
        h, w = grid.shape
        iy, ix = np.mgrid[0:h, 0:w]
        clear = grid.clearance(grid.cell_centers(ix, iy))
        reach = p.step_length + max(p.rope_lengths) + p.d_cf + p.robot_circle_offset + 0.5
        self.pad = int(math.ceil(reach / self.res)) + 2
        self.field = np.pad(clear, self.pad, constant_values=0.0)
        self.fw = self.field.shape[1]
        self.flat = self.field.ravel()
        self.n_head = int(round(2 * math.pi / p.heading_increment))
        kmax = int(math.floor(p.max_dtheta / p.heading_increment + 1e-9))
        self.turns = np.arange(-kmax, kmax + 1)
        # The first step may turn further (start_turn): every heading change gets a cost.
        dk = (np.arange(self.n_head) + self.n_head // 2) % self.n_head - self.n_head // 2
        self.step_cost = np.hypot(p.step_length, p.theta_weight * p.heading_increment * dk).tolist()
        kstart = int(math.floor(min(p.start_turn, math.pi) / p.heading_increment + 1e-9))
        self.start_turns = np.unique(np.arange(-kstart, kstart + 1) % self.n_head)
        if p.robot_check:
            cfg = sorted((abs(y), i, l, y) for i, l in enumerate(p.rope_lengths) for y in p.robot_yaw_offsets)
            self.cfg_l = np.array([c[2] for c in cfg])
            self.cfg_yaw = np.array([c[3] for c in cfg])
        else:
            self.cfg_l, self.cfg_yaw = np.zeros(1), np.zeros(1)
        self._build_static()
        # Cells a human sample may occupy; consecutive samples are under a cell apart.
        self.walkable = self.field >= p.human_clearance
        self._geodesic: dict[tuple[float, float], np.ndarray] = {}

    def _build_static(self) -> None:
        """Sample offsets from the parent, by child heading: (K, S, 2) in cells.

        Per heading: the step every half cell (as ``segment_is_free`` samples), both circles of
        every configuration, and the rope along the heading out to the longest rope length (one
        ray serves every length).
        """
        p, res = self.p, self.res
        ang = np.arange(self.n_head) * p.heading_increment  # relative to the start heading
        ec = np.stack([np.cos(ang), np.sin(ang)], axis=-1)[:, None, :]  # (K, 1, 2)
        child = p.step_length * ec
        n_step = int(math.ceil(p.step_length / (0.5 * res)))
        self.n_step = n_step
        parts = [(np.arange(1, n_step + 1) / n_step)[:, None] * child]
        self.n_circles = 0
        if p.robot_check:
            yaw = ang[:, None] + self.cfg_yaw  # (K, C)
            axis = np.stack([np.cos(yaw), np.sin(yaw)], axis=-1)  # (K, C, 2)
            centre = child + self.cfg_l[:, None] * ec + p.d_cf * axis
            circles = body_circles_batch(centre, yaw, p.robot_circle_offset)  # (K, C, 2, 2)
            parts.append(np.concatenate([circles[..., 0, :], circles[..., 1, :]], axis=1))  # (K, 2C, 2)
            spacing = max(0.5 * res, p.rope_margin)
            self.rope_d = np.arange(0.0, self.cfg_l.max() + spacing, spacing)
            parts.append(child + self.rope_d[:, None] * ec)
            self.n_circles = 2 * len(self.cfg_l)
            self._build_motion()
        self.static_local = np.concatenate(parts, axis=1) / res

    def _build_motion(self) -> None:
        """Motion samples of a step that keeps the parent's configuration: (K, m, C, 2 n, 2) cells.

        The robot pose interpolates straight in (x, y, yaw) from the parent's to the child's,
        one sample per cell of the longest such move; offsets are from the parent's position.
        """
        p, res = self.p, self.res
        inc, l, yaw_off = p.heading_increment, self.cfg_l[None, :, None], self.cfg_yaw[None, :, None]
        th0 = np.arange(self.n_head)[:, None, None, None] * inc  # (K, 1, 1, 1)
        dth = (self.turns * inc)[None, :, None, None]  # (1, m, 1, 1)
        reach = p.step_length + (self.cfg_l.max() + p.d_cf + p.robot_circle_offset) * p.max_dtheta
        n = int(math.ceil(reach / res))
        t = (np.arange(1, n + 1) / (n + 1))[None, None, None, :]  # ends are checked statically

        def pose(th: np.ndarray) -> np.ndarray:
            e = np.stack([np.cos(th), np.sin(th)], axis=-1)
            a = np.stack([np.cos(th + yaw_off), np.sin(th + yaw_off)], axis=-1)
            return l[..., None] * e + p.d_cf * a  # robot centre from the human

        th1 = th0 + dth
        step = p.step_length * np.stack([np.cos(th1), np.sin(th1)], axis=-1)
        c0, c1 = pose(th0), step + pose(th1)  # (K, m, C, 1, 2)
        centre = c0 + t[..., None] * (c1 - c0)
        yaw = th0 + yaw_off + t * dth
        circles = body_circles_batch(centre, yaw, p.robot_circle_offset)  # (K, m, C, n, 2, 2)
        self.motion_local = np.concatenate([circles[..., 0, :], circles[..., 1, :]], axis=-2) / res

    def lookup(self, pts: np.ndarray) -> np.ndarray:
        """Clearance at points in padded-grid cell units (always >= 0 here, so truncation floors)."""
        q = pts.astype(np.intp)
        return self.flat[q[..., 1] * self.fw + q[..., 0]]

    def to_cell(self, xy: np.ndarray) -> np.ndarray:
        return (np.asarray(xy, float) - np.asarray(self.grid.origin)) / self.res + self.pad

    def geodesic(self, goal: np.ndarray) -> np.ndarray:
        """Grid distance (m) from every walkable cell to the goal region; inf where cut off.

        Sources are the walkable cells whose centres lie within the goal tolerance, so the
        distance is finite exactly where a chain of lattice samples can reach the goal region:
        the fast failure and the heuristic in one Dijkstra, cached per goal cell for replanning.
        """
        key = (round(float(goal[0]), 4), round(float(goal[1]), 4))
        if key not in self._geodesic:
            if len(self._geodesic) > 8:
                self._geodesic.clear()
            gx, gy = (int(v) for v in self.to_cell(goal))
            r = int(math.ceil(self.p.tolerance / self.res))
            iy, ix = np.mgrid[gy - r:gy + r + 1, gx - r:gx + r + 1]
            centre = (np.stack([ix, iy], axis=-1) + 0.5 - self.to_cell(goal)) * self.res
            near = (np.hypot(centre[..., 0], centre[..., 1]) <= self.p.tolerance) & self.walkable[iy, ix]
            sources = (iy * self.fw + ix)[near]
            self._geodesic[key] = _grid_distance(self.walkable, sources, self.res)
        return self._geodesic[key]


def _grid_distance(mask: np.ndarray, sources: np.ndarray, res: float, reach: int = 2) -> np.ndarray:
    """Dijkstra distance (m) over the True cells of mask from the nearest source cell.

    Neighbours are all cells up to ``reach`` cells away in x and y (with 2: the 5 x 5 block,
    knight moves included, so grid paths exceed straight lines by < 2.7 %).
    """
    h, w = mask.shape
    ids = np.full(mask.shape, -1, dtype=np.int64)
    cells = np.flatnonzero(mask)
    ids.ravel()[cells] = np.arange(len(cells))
    rows, cols, costs = [], [], []
    for dy in range(reach + 1):  # each undirected edge once; the graph is symmetric
        for dx in range(-reach, reach + 1):
            if dy == 0 and dx <= 0:
                continue
            a = ids[0:h - dy, max(0, -dx):w - max(0, dx)]
            b = ids[dy:h, max(0, dx):w - max(0, -dx)]
            both = (a >= 0) & (b >= 0)
            rows.append(a[both]), cols.append(b[both])
            costs.append(np.full(both.sum(), res * math.hypot(dx, dy)))
    graph = sparse.coo_matrix((np.concatenate(costs), (np.concatenate(rows), np.concatenate(cols))),
                              shape=(len(cells), len(cells))).tocsr()
    dist = csgraph.dijkstra(graph, directed=False, indices=ids.ravel()[sources], min_only=True)
    out = np.full(mask.shape, np.inf)
    out.ravel()[cells] = dist
    return out


_LATTICES: "weakref.WeakKeyDictionary[OccupancyGrid, dict[PlannerParams, _Lattice]]" = (
    weakref.WeakKeyDictionary())


def _lattice(grid: OccupancyGrid, params: PlannerParams) -> _Lattice:
    per_grid = _LATTICES.setdefault(grid, {})
    if params not in per_grid:
        per_grid[params] = _Lattice(grid, params)
    return per_grid[params]


def _as_vector(v: object, n: int, name: str) -> np.ndarray:
    a = np.asarray(v, dtype=float).ravel()
    if a.shape != (n,) or not np.isfinite(a).all():
        raise ValueError(f"{name} must be {n} finite numbers, got {v!r}")
    return a


def plan_reference_path(grid: OccupancyGrid, start: np.ndarray, goal: np.ndarray,
                        params: PlannerParams = PlannerParams()) -> ReferencePath:
    """A* reference path for the human from ``start`` (x, y, heading) to ``goal`` (x, y).

    Raises PlanningError if the start or goal lacks clearance, no walkable corridor connects
    them, or no route lets the robot and rope follow.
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
    nodes = _astar(lat, start, goal, dist if params.heuristic == "geodesic" else None)
    return _finish(lat, nodes, goal)


# Controllers call this each time they replan, with the current human pose as the start.
replan = plan_reference_path


def _static_ok(lat: _Lattice, off: np.ndarray, u: np.ndarray, kcs: np.ndarray) -> np.ndarray:
    """ok[i, c]: the step to heading kcs[i] with configuration c keeps every static clearance."""
    p = lat.p
    vals = lat.lookup(u + off[kcs])  # (m, S)
    ns, nc = lat.n_step, lat.n_circles // 2
    human = (vals[:, :ns] >= p.human_clearance).all(axis=1)
    if not p.robot_check:
        return human[:, None]
    circ = vals[:, ns:ns + 2 * nc] >= p.robot_clearance
    bad = vals[:, ns + 2 * nc:] < max(p.rope_margin, 1e-9)
    # The rope is clear out to the first bad sample along the heading.
    free = np.where(bad.any(axis=1), lat.rope_d[np.argmax(bad, axis=1)], np.inf)
    return human[:, None] & circ[:, :nc] & circ[:, nc:] & (lat.cfg_l[None, :] < free[:, None])


@dataclass(frozen=True)
class _Frame:
    """The lattice turned to one search's start heading (padded-grid cell units): what
    `_successors` reads at every expansion."""

    lat: _Lattice
    off: np.ndarray  # static samples of each heading's step (`_static_ok`)
    motion: np.ndarray | None  # (K, turns, C, samples, 2) circles along a step that keeps its configuration; None: no robot check
    robot_off: np.ndarray  # (K, C, 2) robot centre from the human, per heading and configuration
    robot_yaw: np.ndarray  # (K, C) robot yaw (rad)
    steps: np.ndarray  # (K, 2) the human's step per heading


@dataclass(frozen=True)
class _Expansion:
    """One node being expanded."""

    u: np.ndarray  # (2,) its cell position
    k: int  # its heading index
    kcs: np.ndarray  # the candidate child headings
    parent_cfg: int | None  # its robot configuration; None at the start (no previous robot pose)


def _successors(frame: _Frame, node: _Expansion) -> list[tuple[int, int]]:
    """(child heading, robot configuration) of each feasible step from the node.

    ``node.kcs`` are the candidate child headings (``(k + turns) % K``, except at the start,
    where ``parent_cfg`` is None). A step keeps the parent's configuration where it can (its
    motion samples are precomputed); elsewhere the motion test runs, per expansion, for the
    first statically feasible configuration of each heading in preference order, then for every
    remaining one where that failed.
    """
    lat, motion, robot_off, robot_yaw = frame.lat, frame.motion, frame.robot_off, frame.robot_yaw
    u, k, kcs, parent_cfg = node.u, node.k, node.kcs, node.parent_cfg
    ok = _static_ok(lat, frame.off, u, kcs)
    if parent_cfg is None or motion is None:
        return [(int(kcs[d]), int(np.argmax(ok[d]))) for d in np.flatnonzero(ok.any(axis=1))]
    keep = ok[:, parent_cfg] & (lat.lookup(u + motion[k, :, parent_cfg]) >= lat.p.robot_clearance).all(axis=1)
    chosen = {int(d): parent_cfg for d in np.flatnonzero(keep)}
    ok[keep] = False
    ok[:, parent_cfg] = False
    if not ok.any():
        return [(int(kcs[d]), c) for d, c in sorted(chosen.items())]
    c0 = u + robot_off[k, parent_cfg]
    yaw0 = robot_yaw[k, parent_cfg]
    arm = lat.p.robot_circle_offset / lat.res
    for first in (True, False):
        live = np.flatnonzero(ok.any(axis=1))
        if not len(live):
            break
        cand = np.column_stack([live, np.argmax(ok[live], axis=1)]) if first else np.argwhere(ok)
        kc = kcs[cand[:, 0]]
        c1 = u + frame.steps[kc] + robot_off[kc, cand[:, 1]]
        dyaw = wrap_angle(robot_yaw[kc, cand[:, 1]] - yaw0)
        n = int(math.ceil(float(np.max(np.hypot(*(c1 - c0).T) + arm * np.abs(dyaw)))))
        t = (np.arange(1, n + 1) / (n + 1))[None, :]
        yaw = yaw0 + t * dyaw[:, None]
        axis = np.stack([np.cos(yaw), np.sin(yaw)], axis=-1) * arm
        centre = c0 + t[..., None] * (c1 - c0)[:, None, :]
        clear = np.minimum(lat.lookup(centre + axis), lat.lookup(centre - axis))
        moves = (clear >= lat.p.robot_clearance).all(axis=1)
        for (d, c), good in zip(cand.tolist(), moves.tolist()):
            if good and d not in chosen:
                chosen[d] = c
        ok[cand[:, 0], cand[:, 1]] = False
        ok[list(chosen)] = False
    return [(int(kcs[d]), c) for d, c in sorted(chosen.items())]


def _astar(lat: _Lattice, start: np.ndarray, goal: np.ndarray, dist: np.ndarray | None) -> np.ndarray:
    """Lattice A*; returns the node poses (n, 3) from start to the node that reached the goal."""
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
    best_g = np.full((nby, nbx, lat.n_head), np.inf)
    closed = np.zeros((nby, nbx, lat.n_head), dtype=bool)
    cos_t, sin_t = e[:, 0].tolist(), e[:, 1].tolist()
    n_head = lat.n_head
    # Node storage: position, heading index, robot configuration, parent, cost so far.
    xs, ys, ks, cfgs, parents, gs = [float(start[0])], [float(start[1])], [0], [0], [-1], [0.0]
    heap = [(h(xs[0], ys[0]), 0.0, 0)]  # (f, -g, node): ties go deepest first
    expansions = 0
    while heap:
        _, _, i = heapq.heappop(heap)
        x, y, k = xs[i], ys[i], ks[i]
        bx, by = int((x - ox) / pb), int((y - oy) / pb)
        if closed[by, bx, k]:
            continue
        closed[by, bx, k] = True
        if math.hypot(gx - x, gy - y) <= tol:
            out = []
            while i >= 0:
                out.append((xs[i], ys[i], theta0 + ks[i] * inc))
                i = parents[i]
            return np.array(out[::-1])
        expansions += 1
        if expansions > p.max_expansions:
            break
        u = np.array([(x - ox) / res, (y - oy) / res])
        g = gs[i]
        kcs = (k + lat.turns) % n_head if i else lat.start_turns
        for kc, cfg in _successors(frame, _Expansion(u, k, kcs, cfgs[i] if i else None)):
            nx, ny = x + L * cos_t[kc], y + L * sin_t[kc]
            cbx, cby = int((nx - ox) / pb), int((ny - oy) / pb)
            ng = g + lat.step_cost[(kc - k) % n_head]
            if closed[cby, cbx, kc] or ng >= best_g[cby, cbx, kc]:
                continue
            hn = h(nx, ny)
            if hn == math.inf:  # cut off from the goal region: a dead end
                continue
            best_g[cby, cbx, kc] = ng
            xs.append(nx), ys.append(ny), ks.append(kc), cfgs.append(cfg), parents.append(i), gs.append(ng)
            heapq.heappush(heap, (ng + hn, -ng, len(xs) - 1))
    why = (f"search stopped after {p.max_expansions} expansions (raise PlannerParams.max_expansions)"
           if heap else "every walkable route has a bend too tight for the robot and rope to follow")
    raise PlanningError(f"no reference path from ({start[0]:.2f}, {start[1]:.2f}) to ({gx:.2f}, {gy:.2f}): {why}")


def _headings(xy: np.ndarray, fallback: float) -> np.ndarray:
    """Direction of travel at each point: of the next segment; the last point keeps the previous."""
    if len(xy) == 1:
        return np.array([fallback])
    d = np.diff(xy, axis=0)
    th = np.arctan2(d[:, 1], d[:, 0])
    return np.concatenate([th, th[-1:]])


def _resample(xy: np.ndarray, spacing: float) -> np.ndarray:
    """Uniform spacing (the nearest to ``spacing`` that divides the length), both ends kept."""
    seg = np.hypot(*np.diff(xy, axis=0).T)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    if s[-1] <= 0:
        return xy[:1]
    u = np.linspace(0.0, s[-1], max(1, int(round(s[-1] / spacing))) + 1)
    return np.stack([np.interp(u, s, xy[:, 0]), np.interp(u, s, xy[:, 1])], axis=-1)


def _path_ok(lat: _Lattice, xy: np.ndarray) -> bool:
    """Human clearance along the polyline, and some feasible robot configuration at every vertex."""
    p, grid = lat.p, lat.grid
    if (grid.clearance(_resample(xy, 0.5 * lat.res)) < p.human_clearance).any():
        return False
    if not p.robot_check:
        return True
    th = _headings(xy, 0.0)[:, None]  # (n, 1)
    e = np.stack([np.cos(th), np.sin(th)], axis=-1)  # (n, 1, 2)
    yaw = th + lat.cfg_yaw
    axis = np.stack([np.cos(yaw), np.sin(yaw)], axis=-1)  # (n, C, 2)
    l = lat.cfg_l[None, :, None]
    centre = xy[:, None, :] + l * e + p.d_cf * axis
    ok = (grid.clearance(body_circles_batch(centre, yaw, p.robot_circle_offset)) >= p.robot_clearance).all(axis=-1)
    t = np.linspace(0.0, 1.0, int(math.ceil(lat.cfg_l.max() / (0.5 * lat.res))) + 1)[:, None]
    rope = xy[:, None, None, :] + t * (l * e)[:, :, None, :]  # (n, C, T, 2)
    ok &= (grid.clearance(rope) >= max(p.rope_margin, 1e-9)).all(axis=-1)
    return bool(ok.any(axis=1).all())


def _finish(lat: _Lattice, nodes: np.ndarray, goal: np.ndarray) -> ReferencePath:
    """Append the exact goal if it keeps the heading bound, resample, smooth where it stays safe."""
    p, grid = lat.p, lat.grid
    xy = nodes[:, :2]
    last = goal - xy[-1]
    if np.hypot(*last) > 1e-9:
        turn = abs(wrap_float(math.atan2(last[1], last[0]) - nodes[-1, 2]))
        if turn <= p.max_dtheta + 1e-9 and grid.segment_is_free(xy[-1], goal, margin=p.human_clearance):
            xy = np.vstack([xy, goal])
    out = _resample(xy, p.resample_spacing)
    if p.smooth_sigma > 0 and len(out) > 3:
        sm = ndimage.gaussian_filter1d(out, p.smooth_sigma / p.resample_spacing, axis=0, mode="nearest")
        sm[0], sm[-1] = out[0], out[-1]
        sm = _resample(sm, p.resample_spacing)
        if _path_ok(lat, sm):
            out = sm
    return ReferencePath(np.column_stack([out, _headings(out, float(nodes[0, 2]))]))
