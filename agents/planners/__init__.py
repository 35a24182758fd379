"""Planners over forecasts: sampling MPC on the observation's clouds, the privileged upper bound
(true futures from the replay) and the inert robot."""

from agents.planners.mpc import (
    MpcParams,
    MpcPlanner,
    MpcPolicy,
    StandStillPolicy,
    mpc_params,
    observation_mpc,
)
from agents.planners.privileged import PrivilegedPolicy

__all__ = ["MpcParams", "MpcPlanner", "MpcPolicy", "PrivilegedPolicy", "StandStillPolicy", "mpc_params",
           "observation_mpc"]
