# PPO recipes (stable-baselines3), rl-baselines3-zoo style. A setting resolves as `default`, then
# the recipe's settings under `recipes`, then the env id's entry, then the recipe's tuning for the
# env id and the forecaster the policy observes (agents/hyperparams/<recipe>.yml, where it has an
# entry), then train_ppo.py's flags. `recipe` names what `python agents/train_ppo.py` trains
# (an env id's entry may name another); `--recipe NAME` picks one.
# n_timesteps is the default --timesteps; n_envs the default --n-envs (0: one per CPU core).
default:
  recipe: planner_scored  # the recipe of the shipped policies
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
    features_extractor: pedestrian_encoder  # agents/ppo/encoder.py (``flatten``: SB3's default)
    share_features_extractor: false         # the critic warm-up trains the critic alone
  pretrain:               # warm start (agents/ppo/imitation.py); method none: PPO from scratch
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
  actions: continuous     # or candidates: one of the MPC's candidate velocities
                          # (agents/ppo/candidate_actions.py)
  planner_costs: false    # candidates only: the policy scores the candidates from the MPC's terms
                          # (agents/ppo/planner_features.py, agents/ppo/planner_scored.py), starting
                          # as the MPC
  planner_scored:         # its policy's settings (defaults: agents/ppo/planner_scored.py)
    init_weights: {progress: -4.0, risk: -32.0, feasible: 12.0, chosen: 3.0, fallback: 40.0}
    weight_scale: 20.0
  planner: {}             # settings of the pipeline's MPC (planner_costs only; agents.planners.MpcParams
                          # fields); --planner-set items go on top
  eval_freq: 20000        # env steps (all envs together) between evaluations
  n_eval_episodes: 50     # on the evaluation windows, fixed seeds
recipes:
  # continuous velocities, warm-started by behaviour cloning of the MPC (DAgger), then PPO
  behaviour_cloning: {}
  # the planner-scored policy: it picks one of the MPC's candidate velocities, scoring them from
  # the MPC's terms; it starts as the MPC (no warm start). Per scene and forecaster: budget,
  # learning rate and MPC settings in agents/hyperparams/planner_scored.yml
  planner_scored:
    n_envs: 2             # its rollouts: 2 x n_steps, whatever the machine
    actions: candidates
    planner_costs: true
    pretrain: {method: none}
# Per env id: only what differs for every recipe.
CrowdNav-ETH-v0: {}
CrowdNav-Hotel-v0: {}
CrowdNav-Univ-v0: {}
CrowdNav-Zara1-v0: {}
CrowdNav-Zara2-v0: {}
