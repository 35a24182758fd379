"""Planners over forecasts: sampling MPC on the observation's clouds and the privileged upper
bound (true futures from the replay)."""

from agents.planners.mpc import (
    MpcParams,
    MpcPlanner,
    MpcPolicy,
    mpc_params,
    observation_mpc,
)
from agents.planners.privileged import PrivilegedPolicy

__all__ = ["MpcParams", "MpcPlanner", "MpcPolicy", "PrivilegedPolicy", "mpc_params",
           "observation_mpc"]
