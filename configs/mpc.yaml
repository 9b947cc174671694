# Two-stage MPC of the paper (mpc_baseline/params.py holds the same defaults).
# SI units, angles in radians. Every key is optional; unknown keys are errors.
geometry:                 # shared by both stages
  d_cf: 0.35              # fixed point of the traction device behind the robot centre
  circle_offset: 0.18     # robot circles at +-0.18 m along the body axis
  r_d: 0.2                # robot circle radius
  r_h: 0.3                # human circle radius
  d_s: 0.1                # safety margin
  r_obs: 0.025            # obstacle point radius: half the grid resolution
  rope_clearance: 0.05    # rope segment to obstacle point, besides r_obs
human:                    # stage 1: human motion planner
  N: 15
  T: 0.2
  F_min: 2.0
  F_max: 40.0
  F_th: 8.0
  delta_F: 15.0           # N/s
  guard_margin: 0.05      # N between planned forces and switching thresholds
  l_min: 0.9
  l_max: 1.6
  phi_F: 0.5235987755982988      # 30 deg per step
  phi_theta: 1.0471975511965976  # 60 deg
  K: 200.0                # rope stiffness, N/m
  Q_t: [20.0, 20.0]
  Q_h: [10.0, 10.0]
  Q_F: [0.05, 0.05]
  w_dtheta: 2.0
  w_l: 0.002
  n_obstacles: 16
  obstacle_spacing: 0.06
  softmin_sharpness: 100.0  # 1/m
  max_schedule_tries: 5
  ipopt: {max_iter: 100, tol: 1.0e-06, acceptable_tol: 1.0e-04, acceptable_iter: 5,
          constr_viol_tol: 1.0e-06, acceptable_constr_viol_tol: 1.0e-05, mu_init: 0.01, hessian_approximation: exact, warm_start: true, linear_solver: mumps}
robot:                    # stage 2: robot tracking MPC
  M: 10
  T: 0.05
  Q_d: [20.0, 20.0, 2.0]
  R_d: [0.5, 0.5, 0.1]
  D_walking: [0.85, 0.85, 0.9]
  vx_min: -0.5
  vx_max: 0.8
  vy_max: 0.3
  omega_max: 1.0
  n_obstacles: 16
  obstacle_spacing: 0.0
  softmin_sharpness: 100.0
  ipopt: {max_iter: 50, tol: 1.0e-06, acceptable_tol: 1.0e-04, acceptable_iter: 5,
          constr_viol_tol: 1.0e-06, acceptable_constr_viol_tol: 1.0e-05, mu_init: 0.01, hessian_approximation: exact, warm_start: true, linear_solver: mumps}
identification:
  cutoff_hz: 1.0
  filter_order: 2
  F_walk_min: 8.0
  v_walk_min: 0.02
  accel: 0.2              # manoeuvre acceleration, m/s^2
  v_hold: 0.7             # manoeuvre cruise speed, m/s
