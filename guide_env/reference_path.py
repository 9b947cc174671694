"""The reference path a controller follows: poses along it, arc lengths, waypoints, stops."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from guide_env.geometry import segment_projections


@dataclass(frozen=True, eq=False)
class ReferencePath:
    """A human reference path: ``points`` (n, 3) = (x, y, heading), ``arc_length`` (n,) from 0;
    ``stops`` the arc lengths (m, ascending) where the person stands while the robot repositions,
    ``stop_poses`` the robot pose (x, y, yaw) to reposition to at each; ``robot_checked``
    whether the A* that planned it let the robot and rope follow every step; ``gentle`` whether
    it let them only with gentle pulls, the robot across the rope (planning.py)."""

    points: np.ndarray
    stops: tuple[float, ...] = ()
    stop_poses: tuple[tuple[float, float, float], ...] = ()
    robot_checked: bool = False
    gentle: bool = False
    arc_length: np.ndarray = field(init=False)

    def __post_init__(self) -> None:
        pts = np.asarray(self.points, dtype=float)
        if pts.ndim != 2 or pts.shape[1] != 3 or len(pts) < 1 or not np.isfinite(pts).all():
            raise ValueError(f"points must be finite with shape (n >= 1, 3), got {pts.shape}")
        seg = np.hypot(*np.diff(pts[:, :2], axis=0).T)
        object.__setattr__(self, "points", pts)
        object.__setattr__(self, "arc_length", np.concatenate([[0.0], np.cumsum(seg)]))
        if self.stop_poses and len(self.stop_poses) != len(self.stops):
            raise ValueError(f"stop_poses: one per stop, got {len(self.stop_poses)} for {len(self.stops)}")
        if list(self.stops) != sorted(self.stops):
            raise ValueError(f"stops must be ascending, got {self.stops}")

    def next_stop(self, s: float) -> float | None:
        """The first stop at or beyond arc length s, None if none is left."""
        return next((stop for stop in self.stops if stop >= s), None)

    def stop_pose(self, stop: float) -> np.ndarray | None:
        """The robot pose (x, y, yaw) planned for the stop at arc length ``stop``, None if none."""
        for s, pose in zip(self.stops, self.stop_poses):
            if s == stop:
                return np.array(pose, dtype=float)
        return None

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
