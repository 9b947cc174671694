"""The env's UKF over a leading env axis: N independent filters advanced together.

The model of ``guide_env.estimation`` (Julier points and weights, process and measurement
models, circular means and residuals, the force rule and a walking-dependent process noise),
with every array carrying the env axis first: state (N, 7), covariance (N, 7, 7). The single
env and the robot run it with N = 1; ``tests/env/ukf_reference.py`` is the same filter for one
env, written for reading, which the tests check this one against. Every
``EstimatorParams`` field is per env, since a batched simulator may randomise them and
``set_human_params`` identifies alpha, beta per person.

predict and update each run one numba kernel of ``guide_env.ukf_kernels`` that loops over the
envs and does the single filter's 7x7, 15-sigma-point algebra per env, so one env costs
microseconds rather than the NumPy dispatch of a few hundred array operations. Envs differ in
what they measured each step: each env's update uses its measured part of z = (l, phi, xd, yd,
theta) alone, as the single filter does, and envs with no measurement keep their (x, P) exactly.
This class checks the arguments; the kernels trust them.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from guide_env import ukf_kernels
from guide_env.estimation import STATE_DIM, EstimatorParams
from guide_env.geometry import wrap_angle
from guide_env.ukf_kernels import COL, PARAM_COLUMNS

_THETA = 4  # index of the robot yaw in the state

Envs = np.ndarray | Sequence[int] | None


def _param_row(p: EstimatorParams) -> list[float]:
    """p as a row of the kernels' parameter array (columns PARAM_COLUMNS)."""
    discount = dict(zip(("discount_vx", "discount_vy", "discount_omega"), p.discount_walking))
    return [discount[name] if name in discount else getattr(p, name) for name in PARAM_COLUMNS]


def _stack_params(params: EstimatorParams | Sequence[EstimatorParams] | None, n: int
                  ) -> np.ndarray:
    """The parameters of each env as rows of an (N, len(PARAM_COLUMNS)) array."""
    single = params is None or isinstance(params, EstimatorParams)
    rows = [params if params is not None else EstimatorParams()] if single else list(params)
    if not single and len(rows) != n:
        raise ValueError(f"params must be one EstimatorParams or {n} of them, got {len(rows)}")
    if not all(isinstance(r, EstimatorParams) for r in rows):
        raise ValueError("params must hold EstimatorParams")
    stacked = np.array([_param_row(r) for r in rows], dtype=float)
    return np.repeat(stacked, n, axis=0) if single else stacked


class BatchedHumanRobotUKF:
    """N filters with a leading env axis; see the module docstring.

    ``envs`` arguments select filters: None (all), a bool mask (N,) or distinct indices."""

    def __init__(self, params: EstimatorParams | Sequence[EstimatorParams] | None,
                 x0: np.ndarray, P0: np.ndarray | None = None,
                 walking: bool | np.ndarray = False) -> None:
        """params: None (defaults), one EstimatorParams for all, or one per env; x0 (N, 5) or
        (N, 7) sets N; P0, walking as in reset()."""
        x0 = np.asarray(x0, dtype=float)
        if x0.ndim != 2 or x0.shape[0] < 1:
            raise ValueError(f"x0 must have shape (N, 5) or (N, 7) with N >= 1, got {x0.shape}")
        n = self.num_envs = x0.shape[0]
        self._par = _stack_params(params, n)
        self._x = np.zeros((n, STATE_DIM))
        self._P = np.zeros((n, STATE_DIM, STATE_DIM))
        self._q_force = np.zeros(n, dtype=bool)
        self._force_seen = np.zeros(n, dtype=bool)  # the single filter's _force_filt is not None
        self._force_filt = np.zeros(n)
        self._force_sample = np.zeros(n)
        self._since_step = np.zeros(n)
        self.reset(None, x0, P0, walking)

    # --- argument checks ------------------------------------------------------------

    def _indices(self, envs: Envs) -> np.ndarray:
        n = self.num_envs
        if envs is None:
            return np.arange(n)
        e = np.asarray(envs)
        if e.dtype == bool:
            if e.shape != (n,):
                raise ValueError(f"envs as a mask must have shape ({n},), got {e.shape}")
            return np.flatnonzero(e)
        if e.size == 0:
            return np.zeros(0, dtype=int)
        if (e.ndim != 1 or not np.issubdtype(e.dtype, np.integer) or e.min() < 0
                or e.max() >= n or np.unique(e).size != e.size):
            raise ValueError(f"envs must be a bool mask or distinct indices in [0, {n}), got {envs!r}")
        return e

    @staticmethod
    def _per_env(value: float | np.ndarray, n: int, name: str) -> np.ndarray:
        """A scalar broadcast to (n,), or an (n,) array; finite."""
        a = np.asarray(value, dtype=float)
        if a.ndim == 0:
            a = np.full(n, float(a))
        if a.shape != (n,) or not np.isfinite(a).all():
            raise ValueError(f"{name} must be finite, a scalar or shape ({n},), got {value!r}")
        return a

    def _mask(self, mask: np.ndarray | None, name: str) -> np.ndarray:
        if mask is None:
            return np.ones(self.num_envs, dtype=bool)
        m = np.asarray(mask)
        if m.dtype != bool or m.shape != (self.num_envs,):
            raise ValueError(f"{name} must be a bool array of shape ({self.num_envs},), "
                             f"got {m.dtype} {m.shape}")
        return m

    # --- lifecycle ------------------------------------------------------------------

    def default_P0(self) -> np.ndarray:
        """Each env's initial covariance, (N, 7, 7): a human seen once, a localized robot, velocity unknown."""
        pos, yaw, v = (self._par[:, COL[n]] for n in ("sigma_pos", "sigma_yaw", "sigma_v_walk"))
        ones = np.ones(self.num_envs)
        diag = np.stack([0.1**2 * ones, 0.1**2 * ones, pos**2, pos**2, yaw**2, v**2, v**2], axis=1)
        return diag[:, :, None] * np.eye(STATE_DIM)

    def reset(self, envs: Envs, x0: np.ndarray, P0: np.ndarray | None = None,
              walking: bool | np.ndarray = False) -> None:
        """Restart the selected n envs from x0 (n, 5) with zero human velocity, or (n, 7);
        P0 None (default_P0), (7, 7) for all or (n, 7, 7); walking a bool or (n,).
        Parameters (set_human_params included) are kept."""
        idx = self._indices(envs)
        n = idx.size
        x0 = np.asarray(x0, dtype=float)
        if x0.shape not in ((n, 5), (n, STATE_DIM)) or not np.all(np.isfinite(x0)):
            raise ValueError(f"x0 must be finite with shape ({n}, 5) or ({n}, 7), got {x0.shape}")
        x = np.zeros((n, STATE_DIM))
        x[:, : x0.shape[1]] = x0
        x[:, _THETA] = wrap_angle(x[:, _THETA])
        if P0 is None:
            P = self.default_P0()[idx]
        else:
            P = np.asarray(P0, dtype=float)
            if P.shape == (STATE_DIM, STATE_DIM):
                P = np.broadcast_to(P, (n, STATE_DIM, STATE_DIM))
            if P.shape != (n, STATE_DIM, STATE_DIM) or not np.all(np.isfinite(P)):
                raise ValueError(f"P0 must be finite with shape (7, 7) or ({n}, 7, 7), "
                                 f"got {P.shape}")
            try:
                np.linalg.cholesky(P)
            except np.linalg.LinAlgError:
                raise ValueError("P0 must be symmetric positive definite") from None
        walk = np.asarray(walking)
        if walk.ndim == 0:
            walk = np.full(n, bool(walk))
        if walk.shape != (n,):
            raise ValueError(f"walking must be a bool or shape ({n},), got {walk.shape}")
        self._x[idx] = x
        self._P[idx] = P
        self._q_force[idx] = walk.astype(bool)
        self._force_seen[idx] = False
        self._force_filt[idx] = 0.0
        self._force_sample[idx] = 0.0
        self._since_step[idx] = 0.0

    def set_human_params(self, alpha: float | np.ndarray, beta: float | np.ndarray,
                         envs: Envs = None) -> None:
        """Use identified force-model parameters in the selected envs (scalars or (n,))."""
        idx = self._indices(envs)
        a = self._per_env(alpha, idx.size, "alpha")
        b = self._per_env(beta, idx.size, "beta")
        self._par[idx, COL["alpha"]] = a
        self._par[idx, COL["beta"]] = b

    # --- filter ---------------------------------------------------------------------

    def predict(self, u_body: np.ndarray, force_magnitude: np.ndarray,
                dt: float | np.ndarray | None = None) -> None:
        """Propagate every env one step with its body velocity u = (vx, vy, omega) (N, 3) and
        load-cell force magnitude (N,) in N; dt a scalar, (N,), or None for each params.dt."""
        n = self.num_envs
        u = np.asarray(u_body, dtype=float)
        if u.shape != (n, 3) or not np.isfinite(u).all():
            raise ValueError(f"u_body must be finite with shape ({n}, 3), got {u.shape}")
        f = np.asarray(force_magnitude, dtype=float)
        if f.shape != (n,) or not np.isfinite(f).all():
            raise ValueError(f"force_magnitude must be finite with shape ({n},), got {f.shape}")
        dt = self._par[:, COL["dt"]] if dt is None else self._per_env(dt, n, "dt")
        if not (dt > 0.0).all():
            raise ValueError(f"dt must be > 0, got {dt!r}")
        # contiguous arrays keep the kernel to its one compiled layout
        ukf_kernels.predict(self._x, self._P, self._par, np.ascontiguousarray(u),
                            np.ascontiguousarray(f), np.ascontiguousarray(dt), self._q_force,
                            self._force_seen, self._force_filt, self._force_sample,
                            self._since_step)

    def _measurement(self, name: str, value: np.ndarray | None, mask_name: str,
                     mask: np.ndarray | None, width: int) -> tuple[np.ndarray, np.ndarray]:
        """(rows (N, width), mask (N,)) of one measurement part, checked; None: no env has it."""
        n = self.num_envs
        if value is None:
            if mask is not None:
                raise ValueError(f"{mask_name} given without {name}")
            return np.zeros((n, width)), np.zeros(n, dtype=bool)
        v = np.asarray(value, dtype=float)
        if v.shape != (n, width):
            raise ValueError(f"{name} must have shape ({n}, {width}), got {v.shape}")
        m = self._mask(mask, mask_name)
        rows = v if mask is None else v[m]
        if not np.isfinite(rows).all() or (width == 2 and (rows[:, 0] <= 0.0).any()):
            raise ValueError(f"{name} must be finite{' with l > 0' if width == 2 else ''} "
                             f"in the rows {mask_name} marks")
        return np.ascontiguousarray(v), np.ascontiguousarray(m)

    def update(self, range_bearing: np.ndarray | None, pose: np.ndarray | None,
               detected: np.ndarray | None = None, localized: np.ndarray | None = None) -> None:
        """Fuse human detections (l, phi) (N, 2) and localizations (xd, yd, theta) (N, 3).

        detected / localized (N,) bool mark the envs whose row holds a measurement (None: all);
        the other rows are ignored and may hold anything. range_bearing or pose None means no
        env has that part. Envs with neither keep their state."""
        rb, det = self._measurement("range_bearing", range_bearing, "detected", detected, 2)
        ps, loc = self._measurement("pose", pose, "localized", localized, 3)
        ukf_kernels.update(self._x, self._P, self._par, rb, det, ps, loc)

    # --- outputs --------------------------------------------------------------------

    @property
    def x(self) -> np.ndarray:
        """States (N, 7) of (xh, yh, xd, yd, theta, vhx, vhy), a copy."""
        return self._x.copy()

    @property
    def P(self) -> np.ndarray:
        """State covariances (N, 7, 7), a copy."""
        return self._P.copy()

    @property
    def human_position(self) -> np.ndarray:
        return self._x[:, 0:2].copy()

    @property
    def human_velocity(self) -> np.ndarray:
        return self._x[:, 5:7].copy()

    @property
    def robot_pose(self) -> np.ndarray:
        """(xd, yd, theta) per env, (N, 3)."""
        return self._x[:, 2:5].copy()

    @property
    def position_cov_human(self) -> np.ndarray:
        """(N, 2, 2) covariances of the human position."""
        return self._P[:, 0:2, 0:2].copy()

    @property
    def walking_by_force(self) -> np.ndarray:
        """The paper's force rule alone per env, (N,) bool; this drives the process model."""
        return self._q_force.copy()

    @property
    def walking(self) -> np.ndarray:
        """Force rule or estimated speed >= walking_speed, per env, (N,) bool."""
        speed = np.hypot(self._x[:, 5], self._x[:, 6])
        return self._q_force | (speed >= self._par[:, COL["walking_speed"]])
