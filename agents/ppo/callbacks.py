"""Training callback: periodic evaluation on the scenario's evaluation windows."""

from __future__ import annotations

import csv
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import gymnasium as gym
from stable_baselines3.common.callbacks import BaseCallback

from agents.stats import run_episodes, summarize

CURVE_FIELDS = (
    "timesteps", "wall_s", "success", "collision", "timeout", "out_of_bounds",
    "time_to_goal", "min_distance", "intrusion_ratio", "train_ep_reward", "env_steps_per_s",
)


class EvalOnWindows(BaseCallback):
    """Every ``eval_freq`` calls (per-env steps), run ``n_episodes`` deterministic episodes of the
    evaluation windows with seeds ``seed, seed+1, ...``; append a row to ``evaluations.csv`` and
    save ``best_model.zip`` on a higher success rate (or equal success and fewer collisions)."""

    def __init__(
        self,
        eval_env: gym.Env,
        out: Path,
        eval_freq: int,
        n_episodes: int,
        seed: int,
        log: Callable[[str], None] = print,
        rerun_path: Path | None = None,
    ) -> None:
        super().__init__()
        self.eval_env = eval_env
        self.out = out
        self.eval_freq = eval_freq
        self.n_episodes = n_episodes
        self.seed = seed
        self.log = log
        self.best: dict[str, Any] | None = None
        self._last: tuple[int, dict[str, Any]] | None = None  # (timesteps, summary) evaluated last
        self.eval_time = 0.0  # [s] spent evaluating
        self._t0 = time.perf_counter()
        self._csv = out / "evaluations.csv"
        with open(self._csv, "w", newline="", encoding="utf-8") as f:
            csv.writer(f).writerow(CURVE_FIELDS)
        self._rr: Any = None
        if rerun_path is not None:
            import rerun as rr

            self._rr = rr.RecordingStream("crowdenv_train_ppo")
            self._rr.save(str(rerun_path))

    def _on_step(self) -> bool:
        if self.n_calls % self.eval_freq == 0:
            self.evaluate_now(self.num_timesteps)
        return True

    def evaluate_now(self, timesteps: int, final: bool = False) -> dict[str, Any]:
        """Evaluate and append a row to the curve; a final call at the step count of the last
        periodic evaluation reuses it (no duplicate row)."""
        if final and self._last is not None and self._last[0] == timesteps:
            return self._last[1]
        start = time.perf_counter()
        seeds = range(self.seed, self.seed + self.n_episodes)
        summary = summarize(run_episodes(self.eval_env, self.model, seeds, window="eval"))
        self.eval_time += time.perf_counter() - start
        wall = time.perf_counter() - self._t0
        buffer = getattr(self.model, "ep_info_buffer", None) or []
        train_reward = sum(e["r"] for e in buffer) / len(buffer) if buffer else float("nan")
        rate = timesteps / max(wall - self.eval_time, 1e-9)
        row = {
            "timesteps": timesteps, "wall_s": round(wall, 1), "train_ep_reward": train_reward,
            "env_steps_per_s": round(rate, 1),
            **{k: summary[k] for k in CURVE_FIELDS if k in summary},
        }
        with open(self._csv, "a", newline="", encoding="utf-8") as f:
            csv.writer(f).writerow([_fmt(row.get(k)) for k in CURVE_FIELDS])
        better = self.best is None or (summary["success"], -summary["collision"]) > (
            self.best["success"], -self.best["collision"]
        )
        if better:
            self.best = {"timesteps": timesteps, "success": summary["success"],
                         "collision": summary["collision"]}
            self.model.save(self.out / "best_model.zip")
        self.log(
            f"{'final' if final else 'eval'} @ {timesteps} steps ({wall:.0f} s, {rate:.0f} env steps/s): "
            f"success {summary['success']:.2f} collision {summary['collision']:.2f} "
            f"timeout {summary['timeout']:.2f} train ep reward {train_reward:.3f}"
            + ("  [best]" if better else "")
        )
        if self._rr is not None:
            import rerun as rr

            self._rr.set_time("timesteps", sequence=int(timesteps))
            for key in ("success", "collision", "timeout"):
                self._rr.log(f"eval/{key}", rr.Scalars(float(summary[key])))
            self._rr.log("train/episode_reward", rr.Scalars(float(train_reward)))
            self._rr.log("train/env_steps_per_s", rr.Scalars(float(rate)))
            self._rr.flush()
        self._last = (timesteps, summary)
        return summary

    def restart_clock(self) -> None:
        """Measure wall time and env steps per second from now (after a warm start)."""
        self._t0 = time.perf_counter()
        self.eval_time = 0.0

    def close(self) -> None:
        """Flush the rerun recording (call after the final evaluation)."""
        if self._rr is not None:
            self._rr.flush()


def _fmt(value: Any) -> Any:
    if isinstance(value, float):
        return f"{value:.6g}"
    return "" if value is None else value


class FreezeActor(BaseCallback):
    """Critic warm-up after a warm start: the actor's parameters (with ``log_std``) take no
    gradient for the first ``rollouts`` PPO rollouts, so the cloned policy is not pushed around
    by a value function that has not learnt its returns yet. Needs ``share_features_extractor=False``."""

    def __init__(self, rollouts: int, log: Callable[[str], None] = print) -> None:
        super().__init__()
        self.rollouts = rollouts
        self.log = log
        self._done = 0
        self._frozen: list[Any] = []

    def _on_training_start(self) -> None:
        from agents.ppo.imitation import is_actor_parameter

        policy = self.model.policy
        if getattr(policy, "share_features_extractor", False):
            raise ValueError("critic warm-up needs policy_kwargs.share_features_extractor: false")
        self._frozen = [p for name, p in policy.named_parameters()
                        if is_actor_parameter(name) or name == "log_std"]
        for p in self._frozen:
            p.requires_grad_(False)
        self.log(f"critic warm-up: actor frozen for {self.rollouts} rollouts")

    def _on_rollout_end(self) -> None:
        self._done += 1
        if self._done == self.rollouts + 1 and self._frozen:
            for p in self._frozen:
                p.requires_grad_(True)
            self._frozen = []
            self.log(f"critic warm-up done at {self.num_timesteps} steps: actor unfrozen")

    def _on_step(self) -> bool:
        return True
