# Defaults of every scenario: each <scene>.yaml here holds only what differs (scene, recordings,
# start-time windows, sampling region) and is deep-merged onto this file; gym.make(id, config=...,
# **keywords) is merged last, with the same rule.
# Units: metres [m], seconds [s], metres per second [m/s].
window: train               # windows reset() samples from unless options={"window": ...}
bounds_margin: 1.0          # [m] out of bounds beyond the extent of the recorded positions plus this
pedestrian_radius: 0.3      # [m]
control_period: 0.4         # [s] one annotation frame
time_limit: 40.0            # [s] 100 control steps, then truncated
intrusion_distance: 0.5     # [m] between surfaces; intrusion ratio = share of steps with someone closer
walls: []                   # static segments [x0, y0, x1, y1] [m]
robot:
  radius: 0.3               # [m]
  max_speed: 1.0            # [m/s]
  preferred_speed: 1.0      # [m/s]
  kinematics: holonomic     # holonomic (vx, vy) or unicycle (v, omega)
  max_angular_speed: 1.5708 # [rad/s], unicycle only
sampling:
  min_start_goal_distance: 8.0   # [m]
  clearance: 0.2            # [m] free space between robot and pedestrians at the start and the goal
  max_tries: 1000
reward:                     # CrowdNav-style; kept after the ablation on ETH's training windows
                            # (collision -1.0 and/or discomfort 0 or 2.0 within noise: docs/findings.md)
  success: 1.0
  collision: -0.25
  out_of_bounds: -0.25
  discomfort_distance: 0.2  # [m] between surfaces
  discomfort_scale: 0.5     # reward += (d_min - 0.2) * 0.5 * dt when d_min < 0.2 m
  progress: 0.1             # per [m] of reduced distance to the goal (potential-based shaping)
observation:
  max_pedestrians: 10       # K nearest within the sensing range
  sensing_range: 8.0        # [m] centre to centre
  history_steps: 8          # positions 0.4 s apart, the current one last
  position_limit: 50.0      # [m] relative positions clipped to +-50
  velocity_limit: 10.0      # [m/s]
predictor:
  type: social_implicit     # social_implicit, official (the authors' checkpoint), constant_velocity,
                            # static, ground_truth (the replay's true future) or none (no predictions key)
  num_samples: 20           # S sample trajectories per pedestrian
  horizon: 12               # future steps, 0.4 s apart
  noise_std: 0.3            # [m/s] constant_velocity only: per-sample velocity noise
  online_metrics: true      # ADE/FDE/AMD/AMV of each forecast once the replay reveals its future
  online_max_components: 1  # online AMD/AMV: one Gaussian per point (S = 20 is too few for a
                            # stable multi-component BIC fit); up to 4 = the paper's full rule
  summary: false            # add per-step sample mean and covariance to the observation
  weights: ""               # social_implicit only: a weights file (.pt) instead of the shipped
                            # predictor/weights/<scene>.pt (trained with the scene held out)
  memoise: false            # training speed: the replay repeats, so reuse the first draw for a
                            # repeated input (each step's S samples then fixed for the whole run)
  truth_for_observed: []    # diagnostic oracle: people observed for these frame counts (1..8)
                            # get their recorded future instead of the forecast
  truth_weight: 1.0         # the oracle's samples: truth + (1 - w) x (forecast sample - truth),
                            # each sample's error scaled by 1 - w (1: the recorded future)
pedestrians:
  model: replay             # replay: the recorded tracks exactly; reactive: pedestrians near the
                            # robot avoid it (sampled velocity obstacles, RVO penalty) and rejoin
                            # their tracks; everyone else replays exactly. Keys below: reactive only
  interaction_radius: 4.0   # [m] centre to centre: pedestrians this close to the robot are simulated
  rejoin_time: 1.2          # [s] preferred velocity = recorded velocity + (recorded - own position) / this
  max_speed: 2.0            # [m/s] cap on a simulated pedestrian's speed
  time_horizon: 3.0         # [s] predicted contacts further ahead carry no penalty
  neighbour_distance: 3.0   # [m] centre to centre: other pedestrians a simulated one avoids
  robot_margin: 0.2         # [m] extra clearance a pedestrian keeps from the robot's surface
  avoidance_weight: 1.0     # [m] w of the penalty w / time-to-collision [s] + |v - v_pref| [m/s]
  rejoin_tolerance: 0.01    # [m] outside the radius, replayed again once this close to its recording
  displace_arrivals: true   # a track beginning closer to the robot than contact distance plus
                            # robot_margin starts pushed out radially to that distance, then rejoins
arrivals:                   # pedestrians whose track begins during the episode; 0 = off
  start_goal_clearance: 0.0 # [m] start and goal at least this far from where such tracks begin
  intangible_time: 0.0      # [s] contacts within a track's first seconds are counted
                            # (intangible_contacts), not collisions
map:                        # the scene's static obstacles (scenarios/maps/<scene>.yaml); on in -v1
  enabled: false            # obstacles in the simulator and the sampling, the map observation entry
  obstacle_clearance: 0.2   # [m] start and goal at least robot radius + this from every obstacle
  grid_resolution: 0.1      # [m] occupancy grid on which the goal must be reachable at the robot's radius
  lidar_beams: 32           # observation "map": range readings to obstacles only (not people),
  lidar_range: 8.0          # [m] evenly spaced from the robot frame's x axis, capped at this
