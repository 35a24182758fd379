# Residual PPO on the five scenes: python agents/sweep.py --config agents/sweeps/five_scenes_residual.yml
# Every trial: the policy corrects the MPC's action (agents/residual.py; the MPC plans on the
# Social-Implicit clouds, or for `none` on the extrapolated velocities), starting as the planner
# (no warm start needed), critic warm-up, then PPO with the budget below, one env process.
scenes: [eth, hotel, univ, zara1, zara2]
predictors: [social_implicit, none]
seeds: [0]
timesteps: 100000
table_episodes: 200
table_seed: 0
baselines: [orca, mpc:social_implicit, mpc:none]
train_args: [--recipe, behaviour_cloning, --residual, "on", --pretrain, none]
