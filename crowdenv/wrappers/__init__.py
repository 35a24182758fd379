"""Wrappers around the CrowdNav envs (recording to rerun lives here, never in the env)."""

from crowdenv.wrappers.rerun_recorder import RerunRecorder

__all__ = ["RerunRecorder"]
