# The planner-scored recipe's tuning per scene, for the shipped leaderboard policies
# (agents/policies/, whose config.yml says `recipe: planner_scored`). rl-baselines3-zoo style: keyed
# by env id, then by the forecaster the policy observes (social_implicit, official or none). Each
# entry holds the PPO budget (n_timesteps), the learning rate and the MPC settings of the pipeline
# (planner), on top of agents/hyperparams/ppo.yml's `default` and `recipes.planner_scored`
# (candidate actions, planner features, no warm start). One seed per shipped folder (seed<k>):
#   python agents/train_ppo.py --env <id> --predictor <forecaster> --seed <k>
CrowdNav-ETH-v0:
  social_implicit:
    n_timesteps: 200000
    learning_rate: lin_1.0e-4
    planner: {safety_margin: 0.2, chance_threshold: 0.0}
  none:
    n_timesteps: 200000
    learning_rate: lin_3.0e-4
    planner: {safety_margin: 0.2, risk_tau: 1.0, chance_horizon: 3.0}
CrowdNav-Hotel-v0:
  social_implicit: {n_timesteps: 100000, learning_rate: lin_3.0e-4, planner: {}}
  none: {n_timesteps: 100000, learning_rate: lin_3.0e-4, planner: {}}
CrowdNav-Univ-v0:
  official: {n_timesteps: 100000, learning_rate: lin_3.0e-4, planner: {}}
  none:
    n_timesteps: 100000
    learning_rate: lin_3.0e-4
    planner: {safety_margin: 0.2, risk_weight: 2.0, risk_tau: 2.0, chance_horizon: 3.0}
CrowdNav-Zara1-v0:
  social_implicit: {n_timesteps: 100000, learning_rate: lin_3.0e-4, planner: {}}
  none: {n_timesteps: 100000, learning_rate: lin_3.0e-4, planner: {}}
CrowdNav-Zara2-v0:
  social_implicit: {n_timesteps: 100000, learning_rate: lin_3.0e-4, planner: {}}
  none: {n_timesteps: 100000, learning_rate: lin_3.0e-4, planner: {}}
