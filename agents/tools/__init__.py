"""Maintainer tooling: shipping policy folders, tuning the MPC, sweeps (grid, trials, report).
Not needed to use or evaluate a policy."""
