"""The A* lattice of :mod:`guide_env.planning` and which of its steps the robot can follow.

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
"""

from __future__ import annotations

import math
import weakref
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from scipy import sparse
from scipy.sparse import csgraph

from guide_env.geometry import body_circles_batch, wrap_angle
from guide_env.maps import OccupancyGrid

if TYPE_CHECKING:  # annotations only: guide_env.planning imports this module
    from guide_env.planning import PlannerParams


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


def walkable_steps(lat: _Lattice, off: np.ndarray, u: np.ndarray, kcs: np.ndarray) -> np.ndarray:
    """ok[i]: the person alone can step to heading kcs[i] (their clearance along the step)."""
    return (lat.lookup(u + off[kcs, :lat.n_step]) >= lat.p.human_clearance).all(axis=1)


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
