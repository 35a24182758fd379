"""A recording is written and read back with rerun's own reader."""

from __future__ import annotations

from pathlib import Path

import pytest

from agents.record import record

pytestmark = pytest.mark.usefixtures("real_data")

def _read(path: Path) -> dict[str, list]:
    from rerun.chunk import RrdReader

    rows: dict[str, list] = {}
    for chunk in RrdReader(path).stream():
        batch = chunk.to_record_batch()
        names = batch.schema.names
        for name in names:
            if name.endswith(":positions") or name.endswith(":strips") or name.endswith(":scalars"):
                times = batch.column("sim_time").to_pylist() if "sim_time" in names else [None] * len(batch)
                values = batch.column(name).to_pylist()
                rows.setdefault(chunk.entity_path, []).extend(zip(times, values, strict=True))
    return rows

def test_recording_has_the_scene_and_sample_clouds(tmp_path: Path) -> None:
    out = record("CrowdNav-Zara2-v0", "mpc:constant_velocity", 2, tmp_path / "zara2.rrd", seed=1)
    rows = _read(out)
    for entity in (
        "/world/bounds",
        "/world/pedestrians",
        "/world/histories",
        "/world/robot",
        "/world/robot/path",
        "/world/goal",
        "/world/predictions/t01",
        "/world/predictions/t12",
        "/metrics/step/reward",
        "/metrics/episode/success",
    ):
        assert entity in rows, f"{entity} missing from the recording"
    peds = {t: len(v) for t, v in rows["/world/pedestrians"] if v is not None}
    checked = 0
    for t, points in rows["/world/predictions/t06"]:
        if points is not None and t in peds and peds[t]:
            assert len(points) == 20 * peds[t]  # S = 20 samples per agent and step
            checked += 1
    assert checked > 3
    assert len(rows["/metrics/episode/success"]) == 2  # one summary per episode
    times = [t for t, _ in rows["/world/robot"]]
    assert times == sorted(times)  # episodes laid end to end on sim_time

def test_record_cli_rejects_unknown_policy_and_env(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="policy folder"):
        record("CrowdNav-ETH-v0", str(tmp_path / "missing"), 1, tmp_path / "x.rrd")
    with pytest.raises(ValueError, match="--env"):
        record("CrowdNav-Mars-v0", "goal", 1, tmp_path / "x.rrd")


def test_record_loads_a_shipped_policy_folder(tmp_path: Path) -> None:
    """A shipped PPO folder drives the recording with its own pipeline (forecasts in the scene)."""
    from agents.record import main

    out = tmp_path / "eth.rrd"
    main(["--env", "CrowdNav-ETH-v0", "--policy", "agents/policies/eth_social_implicit_seed0",
          "--episodes", "1", "--seed", "3", "--out", str(out)])
    rows = _read(out)
    assert len(rows["/metrics/episode/success"]) == 1 and "/world/predictions/t01" in rows


def test_reset_clears_the_last_episodes_scene_entity_by_entity() -> None:
    """Every scene entity logged in an episode gets a flat ``Clear`` at the next reset (rerun
    deprecates the recursive clear of ``world``); metrics are kept."""
    import gymnasium as gym
    import numpy as np
    import rerun as rr

    from crowdenv.wrappers.rerun_recorder import RerunRecorder

    class Capture:
        def __init__(self) -> None:
            self.calls: list[tuple[str, object]] = []

        def log(self, path: str, data: object) -> None:
            self.calls.append((path, data))

        def set_time(self, *args: object, **kwargs: object) -> None:
            pass

        def flush(self) -> None:
            pass

    cap = Capture()
    env = RerunRecorder(gym.make("CrowdNav-Zara2-v0", predictor="constant_velocity"), recording=cap)
    env.reset(seed=1)
    for _ in range(5):
        env.step(np.zeros(2, dtype=np.float32))
    logged = {p for p, d in cap.calls if p.startswith("world") and not isinstance(d, rr.Clear)}
    start = len(cap.calls)
    env.reset(seed=2)
    cleared = [p for p, d in cap.calls[start:] if isinstance(d, rr.Clear)]
    assert logged and set(cleared) == logged and "world" not in cleared
    assert "world/predictions/t12" in logged and not any(p.startswith("metrics") for p in cleared)
