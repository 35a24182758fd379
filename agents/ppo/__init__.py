"""The learned robot's pieces: the observation pipeline, the pedestrian encoder, candidate
actions, planner features, the planner-scored policy, the imitation warm start, the split vector
env, the training callbacks and the learning curves."""
