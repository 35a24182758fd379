# PPO hyperparameters (stable-baselines3), rl-baselines3-zoo style: keyed by env id, `default`
# applies to any id without its own entry; an id's entry is merged onto `default`.
# n_timesteps is the default --timesteps; n_envs the default --n-envs (0: one per CPU core).
default:
  n_timesteps: 800000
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
  eval_freq: 20000        # env steps (all envs together) between evaluations
  n_eval_episodes: 50     # on the evaluation windows, fixed seeds
CrowdNav-ETH-v0: {}
