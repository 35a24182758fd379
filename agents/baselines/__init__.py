"""Baselines: goal seeking (:mod:`agents.baselines.goal`), standing still
(:mod:`agents.baselines.stand_still`) and ORCA (:mod:`agents.baselines.orca`)."""

from agents.baselines.goal import GoalSeekingPolicy
from agents.baselines.orca import OrcaParams, OrcaPolicy
from agents.baselines.stand_still import StandStillPolicy

__all__ = ["GoalSeekingPolicy", "OrcaParams", "OrcaPolicy", "StandStillPolicy"]
