# PPO recipes (stable-baselines3), rl-baselines3-zoo style: keyed by env id. A setting resolves as
# `default`, then the named recipe under `recipes`, then the env id's entry (its plain keys apply to
# every recipe, a mapping named after a recipe to that recipe only), then train_ppo.py's flags.
# The env id's `recipe` is what `python agents/train_ppo.py` trains; `--recipe NAME` picks another.
# n_timesteps is the default --timesteps; n_envs the default --n-envs (0: one per CPU core).
default:
  recipe: behaviour_cloning  # the recipe of env ids that name none
  n_timesteps: 200000    # PPO env steps after the warm start
  n_envs: 0
  policy: MultiInputPolicy
  n_steps: 512            # per env, per rollout
  batch_size: 256
  n_epochs: 5
  learning_rate: lin_3.0e-4  # linear decay to 0 over the run (rl-zoo "lin_" syntax)
  gamma: 0.99
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.0
  vf_coef: 0.5
  max_grad_norm: 0.5
  policy_kwargs:
    net_arch: [128, 128]
    log_std_init: -0.5
    features_extractor: pedestrian_encoder  # agents/encoder.py (``flatten``: SB3's default)
    share_features_extractor: false         # the critic warm-up trains the critic alone
  pretrain:               # warm start (agents/imitation.py); method none: PPO from scratch
    method: bc
    expert: mpc           # mpc (on the env's forecast clouds), mpc_constant_velocity (on CV clouds),
                          # mpc_ground_truth (on the observed people's true futures) or
                          # privileged (everyone's true futures)
    rounds: 4             # DAgger rounds; round i follows the expert with probability beta ** i
    steps_per_round: 20000
    beta: 0.5
    epochs: 6             # passes over all data so far, after every round
    batch_size: 256
    learning_rate: 1.0e-3
    log_std: -1.0         # policy log std after cloning
  critic_warmup: 10       # PPO rollouts with the actor frozen after the warm start
  residual: false         # true: the policy corrects the MPC's action (agents/residual.py)
  residual_log_std: -1.5  # residual policies without a warm start: initial log std of the correction
  actions: continuous     # or fan: one of the MPC's candidate velocities (agents/fan_actions.py)
  planner_costs: false    # fan only: the policy scores the candidates from the MPC's terms
                          # (agents/planner_costs.py, agents/scored_fan.py), starting as the MPC
  scored_fan:             # its policy's settings (defaults: agents/scored_fan.py)
    init_weights: {progress: -4.0, risk: -32.0, feasible: 12.0, chosen: 3.0, fallback: 40.0}
    weight_scale: 20.0
  planner: {}             # settings of the pipeline's MPC (residual or planner_costs only;
                          # agents.planners.MpcParams fields); --planner-set items go on top
  eval_freq: 20000        # env steps (all envs together) between evaluations
  n_eval_episodes: 50     # on the evaluation windows, fixed seeds
recipes:
  # continuous velocities, warm-started by behaviour cloning of the MPC (DAgger), then PPO
  behaviour_cloning: {}
  # the planner-scored policy: it picks one of the MPC's candidate velocities, scoring them from
  # the MPC's terms; it starts as the MPC (no warm start), and PPO trains it at a third of the rate
  planner_scored:
    n_envs: 2             # its rollouts: 2 x n_steps, whatever the machine
    actions: fan
    planner_costs: true
    pretrain: {method: none}
    learning_rate: lin_1.0e-4
# Per env id: only what differs from the recipe's settings.
CrowdNav-ETH-v0:
  # the recipe of agents/policies/eth_social_implicit_scored_tuned_s6{,_seed1}
  recipe: planner_scored
  planner_scored:
    planner: {safety_margin: 0.2, chance_threshold: 0.0}  # chosen on ETH's training windows
CrowdNav-Hotel-v0: {}
CrowdNav-Univ-v0: {}
CrowdNav-Zara1-v0: {}
CrowdNav-Zara2-v0: {}
