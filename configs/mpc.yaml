# Two-stage MPC of the paper: the one home of its values (mpc_baseline/params.py and loop_params.py
# declare the types only). SI units, angles in radians. A config file of your own is merged onto
# this one, every key optional there; unknown keys are errors. The loader sets the rest from
# env.yaml: the footprint, the robot's velocity and acceleration limits, the rope's stiffness
# (human.K) and human.F_max; human.robot_limits from those limits and D_walking.
geometry:                 # shared by both stages; the robot's d_cf and body circles are env.yaml's
  footprint_margin: 0.035 # m added to env.yaml's body_circle_radius: covers the Laikago chassis (0.58 x 0.39 m) from +-0.18 m
  r_h: 0.3                # human circle radius
  d_s: 0.1                # safety margin
  d_s_gentle: 0.05        # the robot's on a gentle route (ReferencePath.gentle), the person keeping d_s
  r_obs: 0.025            # obstacle point radius: half the grid resolution
  rope_clearance: 0.05    # rope segment to obstacle point, besides r_obs
human:                    # stage 1: human motion planner
  N: 15
  T: 0.2
  F_min: 2.0
  F_th: 8.0
  delta_F: 15.0           # N/s
  guard_margin: 0.05      # N between planned forces and switching thresholds
  F_rise_max: 20.0        # N/s a planned pull rises at most (over delta_F: a standing person can still be started)
  l_min: 0.9
  l_max: 1.6
  phi_F: 0.5235987755982988      # 30 deg per step
  phi_theta: 1.0471975511965976  # 60 deg
  phi_theta_gentle: 1.5707963267948966  # 90 deg, on a route only gentle pulls pass (env.yaml's planner.gentle_yaw_deg) ...
  gentle_force: 3.0       # N above F_th: ... for pulls up to F_th + this
  Q_t: [20.0, 20.0]
  Q_h: [10.0, 10.0]
  Q_F: [0.05, 0.05]
  w_dtheta: 2.0
  w_l: 0.002
  w_reach: 3000.0         # per (m or rad per step)^2 of a planned robot step beyond the robot section's limits x D_walking
  n_obstacles: 16
  obstacle_spacing: 0.06
  softmin_sharpness: 100.0  # 1/m
  w_slack: 10000.0        # per m of clearance given up (soft obstacle rows) ...
  slack_max: 0.05         # ... at most: half of d_s
  max_schedule_tries: 2     # NLP solves per 5 Hz call at most (p99 time) ...
  probe_max_iter: 40        # ... the second capped at this many IPOPT iterations
  capped_feasibility_tol: 1.0e-3  # a capped solve whose last iterate keeps every row to this is a plan
  ipopt: {max_iter: 100, tol: 1.0e-06, acceptable_tol: 1.0e-04, acceptable_iter: 5,
          constr_viol_tol: 1.0e-06, acceptable_constr_viol_tol: 1.0e-05, mu_init: 0.01, warm_mu_init: 1.0e-04, hessian_approximation: exact, warm_start: true, linear_solver: mumps,
          compiled: true}   # NLP functions from C compiled once per machine (mpc_baseline/solver.py)
robot:                    # stage 2: robot tracking MPC
  M: 10
  T: 0.05
  Q_d: [20.0, 20.0, 2.0]
  R_d: [0.5, 0.5, 0.1]
  D_walking: [0.85, 0.85, 0.9]  # stage 1 plans robot steps within env.yaml's robot limits times these
  n_obstacles: 16
  obstacle_spacing: 0.0
  softmin_sharpness: 100.0
  ipopt: {max_iter: 50, tol: 1.0e-06, acceptable_tol: 1.0e-04, acceptable_iter: 5,
          constr_viol_tol: 1.0e-06, acceptable_constr_viol_tol: 1.0e-05, mu_init: 0.01, warm_mu_init: 1.0e-04, hessian_approximation: exact, warm_start: true, linear_solver: mumps,
          compiled: true}   # NLP functions from C compiled once per machine (mpc_baseline/solver.py)
identification:           # manoeuvre + fit of v = alpha F + beta
  enabled: true           # false: skip it and plan with alpha, beta below
  alpha: 0.019            # m/(s N), used when skipped or when the fit fails
  beta: 0.008             # m/s
  settle_time: 1.0        # s the UKF says walking before the ramp and the fit's samples start
  F_start_rate: 8.0       # N/s: the tension reference rises at this ...
  F_start: 11.0           # N ... to F_start, held until the person has walked settle_time, ...
  F_rate: 2.0             # N/s ... then ramps it at F_rate ...
  F_end: 27.0             # N ... to F_end, then holds it hold_time
  reel_gain: 1.0          # 1/s per m of reel travel off mid-travel ...
  reel_integral_gain: 0.3 # ... and 1/s^2 of its integral
  hold_time: 1.0          # s
  max_time: 12.0          # s, at the latest (a turn of the path ahead ends it earlier)
  lags: [0.35, 0.35]      # s: force-to-speed lags searched (on a slow ramp lag and beta trade off: the nominal one)
  alpha_range: [0.004, 0.06]  # a fit outside these keeps alpha, beta above
  beta_range: [-0.15, 0.15]
  turn_limit: 0.4363323129985824  # 25 deg of path heading change ahead ends the manoeuvre
  clearance_min: 0.45     # m: so does a place this close to a wall on the person's path ahead (a 0.9 m door; a 1.0 m corridor's centre has 0.475)
  lateral_gain: 1.5       # path following while identifying
  yaw_gain: 2.0
# The controller's parts (mpc_baseline/loop_params.py)
route:                    # the reference path and the map points (Route, MapPoints)
  replan_deviation: 0.5   # m: a person this far from the path gets a new one ...
  replan_interval: 2.0    # s ... at most once per this long
  route_width: 1.0        # m: plans and reposition poses keep the robot this near the path ...
  route_free_near_goal: 3.0  # m ... while more than this of it is left
  plan_obstacle_radius: 5.0  # m: map points this near the person or robot go to stage 1 ...
  robot_obstacle_radius: 1.5  # m ... this near the robot to stage 2
  human_clearance: 0.05   # m beyond r_h + r_d stage 2 keeps from the estimated person
  stop_cost: 2.0          # m: the A*'s stop edge where the chain cannot follow the env's path ...
  stop_lead: 0.2          # m ... and the force eases down once the person is this close to a stop (their stopping distance)
guidance:                 # stage 1 at 5 Hz, stage 2 tracking its plan (Guidance)
  plan_every: 4           # control steps per stage-1 plan (20 Hz / 4 = 5 Hz)
  ref_force: 22.0         # N: the reference path's speed is alpha*ref_force + beta ...
  ref_speed: [0.25, 0.7]  # m/s ... clipped to this range
  goal_extension: 0.3     # m the reference continues past the path's end
  max_planner_failures: 3 # failed plans in a row before the safe stop
  max_robot_failures: 3   # failed stage-2 solves in a row before the safe stop
  force_continuity: 3.0   # N: plans start from the commanded force while the load cell is this close
  reel_margin: 0.03       # m the planned rope lengths keep from the reel's travel limits
  fixed_rope_w_l: 1.0     # 1/N^2: w_l with a fixed string (elastic, inelastic), ties K dl to dF
  min_valid_plan: 1.2     # s of a plan that must keep clear of the whole map for it to be taken
safe_stop:                # force eased down, robot repositioned (SafeStop, SightPose)
  stop_force_rate: 30.0   # N/s the force drops at (over delta_F: a walking person stops at once) ...
  stop_force: 4.0         # N ... to this, below F_th: the person stands, the rope stays taut
  reposition_speed: 0.3   # m/s ...
  reposition_yaw_rate: 0.6  # rad/s ... of the repositioning
  reposition_radial_speed: 0.1  # m/s the fixed point may move away from the person in a planned stop (the reel pays out within F_th)
  sight_lead: 2.0         # m: the sight pose pulls towards the farthest path point this near that the person can walk to straight
  sight_room: 0.1         # m of clearance beyond r_d + d_s that takes the first sight pose in preference order
  reposition_tolerance: 0.12  # m (and rad / 2) from the pose before plans resume ...
  reposition_timeout: 4.0 # s ... or after this long repositioning (plus a route's time)
  retarget_distance: 0.2  # m the person may move before the pose is chosen anew
shield:                   # a walking person heading into a wall is stopped at once (Shield)
  horizon: 0.5            # s of their estimated track checked (reaction delay plus a 0.2 s step)
  margin: 0.03            # m beyond r_h that track must keep from the map ...
  approach: 0.05          # m ... unless it nears the wall by less over the horizon (0.1 m/s: the UKF's
                          # lateral velocity noise, 0.02-0.08 m/s, tripped it along 1.0 m corridors)
arrival:                  # the straight pull to a goal by a wall (Arrival)
  radius: 1.0             # m: a standing person this near the goal ...
  force: 10.0             # N ... is pulled at this (over F_th) ...
  rope: 0.8               # m ... while the straight walk reaches the goal before the rope is this short
