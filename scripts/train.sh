#!/usr/bin/env bash
# Set up (if needed) and run the main job: PPO on CrowdNav-ETH-v0 with the recipe that
# agents/hyperparams/ppo.yml names for it (planner_scored), into runs/ppo/CrowdNav-ETH-v0_social_implicit_seed0.
# Extra arguments go to agents/train_ppo.py (e.g. --recipe behaviour_cloning, --seed 1).
set -euo pipefail
. "$(dirname "$0")/absolute_data_dirs.sh"
cd "$(dirname "$0")/.."
bash scripts/setup.sh none  # the package alone: the tests' extras are not needed here
. .venv/bin/activate
python agents/train_ppo.py "$@"
