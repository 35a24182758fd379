"""Online forecast scoring: known answers and the documented rules for cut futures."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import crowdenv  # noqa: F401
from crowdenv.data import Recording
from crowdenv.envs.forecast_metrics import BATCH, OnlineForecastMetrics
from crowdenv.sim import PedestrianReplay
from predictor.constant_velocity import ConstantVelocityPredictor


def _walkers(lengths: list[int]) -> PedestrianReplay:
    """Pedestrian j walks along x at 1 m/s (0.4 m per step) for ``lengths[j]`` steps."""
    steps, ids, xy = [], [], []
    for j, n in enumerate(lengths):
        for k in range(n):
            steps.append(k)
            ids.append(j)
            xy.append((0.4 * k, 2.0 * j))
    return PedestrianReplay.from_recording(
        Recording("synthetic", np.array(steps), np.array(ids), np.array(xy, dtype=float))
    )


def _forecast(replay: PedestrianReplay, k: int, cols: np.ndarray, noise: float) -> np.ndarray:
    hist, _ = replay.history(cols, k, 8)
    rng = np.random.default_rng(k)
    return ConstantVelocityPredictor(noise_std=noise).predict(hist, 20, rng)


def test_perfect_forecasts_score_zero_error() -> None:
    replay = _walkers([60, 60, 60])
    m = OnlineForecastMetrics(horizon=12)
    cols = np.arange(3)
    for k in range(8, 30):
        m.reveal(k, replay)
        jitter = 1e-3 * np.random.default_rng(k).standard_normal((3, 12, 20, 2))
        m.add(k, cols, _forecast(replay, k, cols, noise=0.0) + jitter.astype(np.float32))
    m.finish()
    v = m.values()
    assert v["pred_count"] == 30 - 8 - 12
    assert v["pred_ade"] < 2e-3 and v["pred_fde"] < 3e-3
    assert v["pred_amv"] < 1e-5  # samples within 1 mm of the truth
    assert v["pred_dropped"] == 12  # made within the last horizon: future not revealed


def test_amd_grows_with_a_biased_forecast() -> None:
    replay = _walkers([60, 60])
    cols = np.arange(2)

    def run(shift: float) -> dict[str, float]:
        m = OnlineForecastMetrics(horizon=12)
        for k in range(8, 8 + BATCH + 12):
            m.reveal(k, replay)
            samples = _forecast(replay, k, cols, noise=0.1) + np.float32(shift)
            m.add(k, cols, samples)
        return m.values()

    base, shifted = run(0.0), run(0.5)
    assert base["pred_count"] == BATCH  # scored in one batch, before the episode end
    assert shifted["pred_amd"] > base["pred_amd"] + 0.5
    assert shifted["pred_amv"] == pytest.approx(base["pred_amv"], rel=0.05)
    assert shifted["pred_ade"] > base["pred_ade"]


def test_pedestrians_leaving_within_the_horizon_are_dropped() -> None:
    replay = _walkers([60, 20])  # the second leaves at step 20
    m = OnlineForecastMetrics(horizon=12)
    cols = np.arange(2)
    m.add(10, cols, _forecast(replay, 10, cols, 0.0))  # 10 + 12 > 19: second not scorable
    m.add(9, cols[1:], _forecast(replay, 9, cols[1:], 0.0))  # only the leaver: dropped whole
    m.pending.sort(key=lambda f: f.step)
    m.reveal(22, replay)
    m.finish()
    assert m.values()["pred_count"] == 1 and m.values()["pred_dropped"] == 1
    assert m._agents == 1


def test_env_reports_online_metrics() -> None:
    pytest.importorskip("predictor.metrics")
    env = gym.make(
        "CrowdNav-Zara2-v0",
        predictor="constant_velocity",
        observation={"sensing_range": 60.0},
        bounds_margin=40.0,
    )
    obs, info = env.reset(seed=0, options={"start": [-30.0, -30.0], "goal": [-21.0, -30.0]})
    assert info["pred_count"] == 0.0 and "pred_ade" not in info
    for _ in range(100):
        obs, _, terminated, truncated, info = env.step(np.zeros(2))
        if terminated or truncated:
            break
    m = info["episode_metrics"]
    assert truncated and m["pred_count"] > 50
    assert 0.0 < m["pred_ade"] < m["pred_fde"] < 5.0
    assert np.isfinite(m["pred_amd"]) and m["pred_amv"] > 0
    assert m["pred_count"] + m["pred_dropped"] == 100  # one forecast per 0.4 s step
