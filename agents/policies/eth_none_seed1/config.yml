algo: ppo
recipe: planner_scored
env_id: CrowdNav-ETH-v0
scene: eth
seed: 1
timesteps: 200000
n_envs: 2
eval_freq: 20000
n_eval_episodes: 50
eval_seed: 1000000
policy: agents.scored_fan:PlannerScoredFanPolicy
hyperparams:
  n_steps: 512
  batch_size: 256
  n_epochs: 5
  learning_rate: lin_3.0e-4
  gamma: 0.99
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.0
  vf_coef: 0.5
  max_grad_norm: 0.5
  policy_kwargs:
    net_arch:
    - 128
    - 128
    log_std_init: -0.5
    features_extractor: pedestrian_encoder
    share_features_extractor: false
scored_fan:
  init_weights:
    progress: -4.0
    risk: -32.0
    feasible: 12.0
    chosen: 3.0
    fallback: 40.0
  weight_scale: 20.0
pretrain: null
expert_forecaster_weights: null
critic_warmup: 10
init_from: null
env_set: {}
pipeline:
  predictor:
    type: none
  keys:
  - robot
  - pedestrians
  - pedestrian_mask
  - planner_costs
  - planner_choice
  scales:
    robot:
    - 1.0
    - 1.0
    - 0.1
    - 0.1
    - 1.0
    - 1.0
    pedestrians:
    - 0.2
    - 0.2
    - 1.0
    - 1.0
    - 1.0
  planner_costs: velocity
  planner:
    safety_margin: 0.2
    risk_tau: 1.0
    chance_horizon: 3.0
  actions: fan
memo_forecasts: false
forecaster_weights: null
cli:
  env: CrowdNav-ETH-v0
  timesteps: null
  seed: 1
  n_envs: null
  predictor: none
  out: runs/scored_ps/eth_none_s1
  eval_freq: null
  eval_episodes: null
  memo_forecasts: auto
  forecaster_weights: null
  pretrain: none
  expert: null
  pretrain_rounds: null
  pretrain_steps: null
  critic_warmup: null
  residual: auto
  actions: fan
  planner_costs: 'on'
  init_from: null
  planner_set:
  - safety_margin=0.2
  - risk_tau=1.0
  - chance_horizon=3.0
  env_set: null
  hyperparams: agents/hyperparams/ppo.yml
  no_progress: true
  rerun: false
env_config:
  scene: eth
  recordings:
  - biwi_eth
  windows:
    train:
    - recording: biwi_eth
      start: 3.2
      end: 280.0
    eval:
    - recording: biwi_eth
      start: 328.0
      end: 419.2
  window: train
  bounds_margin: 1.0
  pedestrian_radius: 0.3
  control_period: 0.4
  time_limit: 40.0
  intrusion_distance: 0.5
  walls: []
  robot:
    radius: 0.3
    max_speed: 1.0
    preferred_speed: 1.0
    kinematics: holonomic
    max_angular_speed: 1.5708
  sampling:
    region:
    - -2.8
    - 2.0
    - 12.8
    - 8.4
    min_start_goal_distance: 8.0
    clearance: 0.2
    max_tries: 1000
  reward:
    success: 1.0
    collision: -0.25
    out_of_bounds: -0.25
    discomfort_distance: 0.2
    discomfort_scale: 0.5
    progress: 0.1
  observation:
    max_pedestrians: 10
    sensing_range: 8.0
    history_steps: 8
    position_limit: 50.0
    velocity_limit: 10.0
  predictor:
    type: none
    num_samples: 20
    horizon: 12
    noise_std: 0.3
    online_metrics: true
    online_max_components: 1
    summary: false
    weights: ''
    memoise: false
  pedestrians:
    model: replay
    interaction_radius: 4.0
    rejoin_time: 1.2
    max_speed: 2.0
    time_horizon: 3.0
    neighbour_distance: 3.0
    robot_margin: 0.2
    avoidance_weight: 1.0
    rejoin_tolerance: 0.01
    displace_arrivals: true
  arrivals:
    start_goal_clearance: 0.0
    intangible_time: 0.0
  extra: {}
machine:
  python: 3.11.7
  packages:
    numpy: 2.4.6
    torch: 2.13.0+cpu
    stable-baselines3: 2.9.2
    gymnasium: 1.4.0
    numba: 0.68.1
    pymunk: 7.4.0
    scipy: 1.17.1
  cpu: Intel(R) Xeon(R) Processor
  blas: openblas 0.3.31.188.0 SkylakeX
  cpu_count: 2
result:
  env_steps: 200704
  wall_s: 381.8
  eval_s: 19.4
  env_steps_per_s: 525.6
  env_steps_per_s_excluding_eval: 553.8
  pretrain_s: 0.0
  best:
    timesteps: 120000
    success: 0.62
    collision: 0.38
shipped:
  from_run: runs/scored_ps/eth_none_s1
  checkpoint: final_model.zip
