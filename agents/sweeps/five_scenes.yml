# A five-scene PPO grid: python -m agents.tools.sweep --config agents/sweeps/five_scenes.yml
# Every trial: the behaviour_cloning recipe of agents/hyperparams/ppo.yml (pedestrian encoder, BC/DAgger
# warm start from the MPC, critic warm-up, PPO) with the PPO budget below, one env process.
scenes: [eth, hotel, univ, zara1, zara2]
predictors: [social_implicit, none]
seeds: [0]
scene_seeds: {eth: [0, 1]}
timesteps: 100000
table_episodes: 200
table_seed: 0
baselines: [goal, orca, mpc:social_implicit]
train_args: [--recipe, behaviour_cloning]
