"""Reference paths of a batch of envs, padded into arrays: projection and points at arc length.

The same answers as :class:`guide_env.reference_path.ReferencePath`'s ``project`` (with a
hint and a window) and ``point_at``, for one path per env, without a Python loop over envs.
Each path is padded to the longest by repeating its last point, so a padded segment has zero
length and never wins a projection over a real one.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from guide_env.reference_path import ReferencePath


class PathBatch:
    """Each env's reference path; ``assign`` gives env ``i`` the path ``paths[j]``."""

    def __init__(self, paths: list[ReferencePath], window: float = 2.0) -> None:
        n = max(len(p.points) for p in paths)
        self.points = np.stack([np.pad(p.points[:, :2], ((0, n - len(p.points)), (0, 0)), mode="edge") for p in paths])
        self.arc = np.stack([np.pad(p.arc_length, (0, n - len(p.points)), mode="edge") for p in paths])
        self.length = np.array([p.length for p in paths])
        self.window = window
        # Arc lengths of all paths in one increasing array, each path lifted by its own offset.
        self._lift = (self.length.max() + 2 * window + 1.0) * np.arange(len(paths))
        self._flat_arc = (self.arc + self._lift[:, None]).ravel()

    def point_at(self, which: np.ndarray, s: np.ndarray) -> np.ndarray:
        """(x, y) at arc lengths s (k, m) of paths ``which`` (k,), clamped to each path: (k, m, 2)."""
        n = self.arc.shape[1]
        s = np.clip(s, 0.0, self.length[which][:, None])
        lifted = s + self._lift[which][:, None]
        j = np.clip(np.searchsorted(self._flat_arc, lifted, side="right") - 1 - which[:, None] * n, 0, n - 2) if n > 1 else None
        if j is None:
            return np.broadcast_to(self.points[which][:, :1], (*s.shape, 2)).copy()
        rows = which[:, None]
        a, b = self.points[rows, j], self.points[rows, j + 1]
        s0, s1 = self.arc[rows, j], self.arc[rows, j + 1]
        t = np.where(s1 > s0, (s - s0) / np.where(s1 > s0, s1 - s0, 1.0), 0.0)
        return a + t[..., None] * (b - a)

    def project(self, which: np.ndarray, xy: np.ndarray, hint: np.ndarray) -> np.ndarray:
        """Arc length (k,) of the point of paths ``which`` nearest xy (k, 2), searched over the
        segments within ``window`` of arc length of ``hint`` (k,), or all if none are."""
        out = np.empty(len(which))
        _project(self.points, self.arc, np.asarray(which, dtype=np.int64), np.ascontiguousarray(xy, dtype=float),
                 np.asarray(hint, dtype=float), self.window, out)
        return out


@njit(cache=True)
def _project(points, arc, which, xy, hint, window, out):  # pragma: no cover - compiled
    """ReferencePath.project per env: the first segment of least squared distance wins."""
    n = arc.shape[1]
    for k in range(which.shape[0]):
        w, px, py = which[k], xy[k, 0], xy[k, 1]
        if n == 1:
            out[k] = 0.0
            continue
        lo, hi = hint[k] - window, hint[k] + window
        kept = False
        for j in range(n - 1):  # any real segment within the window?
            if arc[w, j + 1] >= lo and arc[w, j] <= hi and arc[w, j + 1] > arc[w, j]:
                kept = True
                break
        best, best_s = np.inf, 0.0
        for j in range(n - 1):
            s0, s1 = arc[w, j], arc[w, j + 1]
            if s1 <= s0 or (kept and (s1 < lo or s0 > hi)):
                continue
            ax, ay = points[w, j, 0], points[w, j, 1]
            bx, by = points[w, j + 1, 0] - ax, points[w, j + 1, 1] - ay
            t = ((px - ax) * bx + (py - ay) * by) / max(bx * bx + by * by, 1e-18)
            t = min(max(t, 0.0), 1.0)
            dx, dy = ax + t * bx - px, ay + t * by - py
            d2 = dx * dx + dy * dy
            if d2 < best:
                best, best_s = d2, s0 + t * (s1 - s0)
        out[k] = best_s
