"""The A*'s nodes as the reference path: the goal appended, resampled at the human step and
smoothed where that keeps the person's clearance and a feasible robot configuration at every
vertex (never across a stop, where the person turns on the spot). A gentle route, whose finer
lattice zig-zags, is smoothed more, and kept as searched only round the vertices where the
smoothing would be unsafe (its tight corner)."""

from __future__ import annotations

import math

import numpy as np
from scipy import ndimage

from guide_env.geometry import body_circles_batch, wrap_float
from guide_env.lattice import _Lattice
from guide_env.reference_path import ReferencePath

_KEEP_RAW = 0.6  # m round a vertex that smoothing makes unsafe where the path stays as searched
_GENTLE_SMOOTH = 1.0  # m of arc: the Gaussian that irons a gentle route's zig-zags out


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
    return bool(_robot_ok(lat, xy).all())


def _robot_ok(lat: _Lattice, xy: np.ndarray) -> np.ndarray:
    """Per vertex: some robot configuration keeps the robot's circles and the rope clear."""
    p, grid = lat.p, lat.grid
    if not p.robot_check:
        return np.ones(len(xy), dtype=bool)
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
    return ok.any(axis=1)


def finish_path(lat: _Lattice, nodes: np.ndarray, goal: np.ndarray, stops: list[int],
                poses: list[tuple[float, float, float]], gentle: bool) -> ReferencePath:
    """Append the exact goal if it keeps the heading bound, resample, smooth where it stays safe
    (never across a stop: the person turns there on the spot); ``stops`` are node indices,
    ``poses`` the robot's at each; ``gentle``: the search with gentle yaw offsets planned it."""
    p, grid = lat.p, lat.grid
    xy = nodes[:, :2]
    last = goal - xy[-1]
    if np.hypot(*last) > 1e-9:
        turn = abs(wrap_float(math.atan2(last[1], last[0]) - nodes[-1, 2]))
        if turn <= p.max_dtheta + 1e-9 and grid.segment_is_free(xy[-1], goal, margin=p.human_clearance):
            xy = np.vstack([xy, goal])
    bounds = [0, *stops, len(xy) - 1]  # each stop node ends one piece and starts the next
    out_pieces = [_smooth_piece(lat, xy[a:b + 1], gentle) for a, b in zip(bounds[:-1], bounds[1:])]
    out = np.vstack([out_pieces[0], *[piece[1:] for piece in out_pieces[1:]]])
    ends = np.cumsum([0.0, *[float(np.hypot(*np.diff(piece, axis=0).T).sum()) for piece in out_pieces]])
    return ReferencePath(np.column_stack([out, _headings(out, float(nodes[0, 2]))]), stops=tuple(ends[1:-1]),
                         stop_poses=tuple(poses), robot_checked=p.robot_check, gentle=gentle)


def _smooth_piece(lat: _Lattice, xy: np.ndarray, local: bool) -> np.ndarray:
    """One stretch between stops resampled, and smoothed where that stays safe: the whole
    stretch, or (``local``, on a gentle route, whose finer lattice zig-zags) where it fails, all
    but within ``_KEEP_RAW`` m of the vertices the smoothing made unsafe."""
    p = lat.p
    out = _resample(xy, p.resample_spacing)
    if p.smooth_sigma > 0 and len(out) > 3:
        sigma = p.smooth_sigma / p.resample_spacing
        sm = ndimage.gaussian_filter1d(out, sigma, axis=0, mode="nearest")
        sm[0], sm[-1] = out[0], out[-1]
        whole = _resample(sm, p.resample_spacing)
        if _path_ok(lat, whole):
            return whole
        if local:
            sm = ndimage.gaussian_filter1d(out, _GENTLE_SMOOTH / p.resample_spacing, axis=0, mode="nearest")
            sm[0], sm[-1] = out[0], out[-1]
            bad = ~_robot_ok(lat, sm) | (lat.grid.clearance(sm) < p.human_clearance)
            raw = ndimage.binary_dilation(bad, iterations=int(round(_KEEP_RAW / p.resample_spacing)))
            w = ndimage.gaussian_filter1d(raw.astype(float), sigma, mode="nearest")[:, None]
            blend = _resample(w * out + (1.0 - w) * sm, p.resample_spacing)
            if _path_ok(lat, blend):
                return blend
    return out
