"""Classical baselines: goal seeking (``crowdenv.baselines``) and ORCA (:mod:`agents.baselines.orca`)."""

from agents.baselines.orca import OrcaParams, OrcaPolicy

__all__ = ["OrcaParams", "OrcaPolicy"]
