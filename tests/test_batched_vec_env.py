"""agents.ppo.batched_vec_env: SB3's VecEnv over the native vector env, with the results of the
same pipeline over single envs, and seeded training through it reproducible."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from agents.ppo.batched_vec_env import BatchedVecEnv
from agents.ppo.pipeline import env_factory, pipeline_for
from agents.ppo.split_vec_env import SplitVecEnv
from tests.test_vector_env import assert_same

pytestmark = pytest.mark.usefixtures("real_data")

ENV = "crowdenv:CrowdNav-ETH-v0"
ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.parametrize("pipeline", [
    pipeline_for("constant_velocity"),
    pipeline_for("constant_velocity", "candidates", planner_costs=True),  # the shipped recipe's
    pipeline_for("social_implicit"),
], ids=["continuous", "planner_scored", "social_implicit"])
def test_steps_resets_and_infos_equal_local_vec_env(pipeline: dict) -> None:
    """Observations, rewards, dones, infos (terminal observations too) and reset infos of the
    ``local`` vector env over the same pipeline, across resets (exact but for Social-Implicit's
    samples: :data:`tests.test_vector_env.SAMPLE_ATOL`)."""
    n, overrides = 3, {"time_limit": 6.0}
    fns = [env_factory(ENV, pipeline, "train", False, None, overrides) for _ in range(n)]
    ref = SplitVecEnv(fns, local=n)
    vec = BatchedVecEnv(ENV, n, pipeline, "train", False, None, overrides)
    tolerant = pipeline["predictor"]["type"] == "social_implicit"
    assert vec.observation_space == ref.observation_space and vec.action_space == ref.action_space
    ref.seed(7)
    vec.seed(7)
    assert_same(vec.reset(), ref.reset(), "reset", tolerant)
    assert_same(vec.reset_infos, ref.reset_infos, "reset infos", tolerant)
    vec.action_space.seed(1)
    ended = 0
    for t in range(35):
        action = np.stack([vec.action_space.sample() for _ in range(n)])
        got, want = vec.step(action), ref.step(action)
        assert_same(list(got), list(want), f"step {t}", tolerant)
        assert_same(vec.reset_infos, ref.reset_infos, f"reset infos {t}", tolerant)
        ended += int(got[2].sum())
    assert ended >= n
    assert vec.get_attr("observation_space") == ref.get_attr("observation_space")
    assert vec.env_method("ground_truth_forecast", indices=[1])[0].keys() == \
        ref.env_method("ground_truth_forecast", indices=[1])[0].keys()
    vec.close()
    ref.close()


def _train(seed: int) -> dict:
    """A tiny seeded PPO run through the batched vector env: its final weights."""
    from stable_baselines3 import PPO

    vec = BatchedVecEnv(ENV, 2, pipeline_for("social_implicit"), "train", True)
    model = PPO("MultiInputPolicy", vec, seed=seed, device="cpu", n_steps=64, batch_size=64,
                n_epochs=1, verbose=0)
    model.learn(256)
    vec.close()
    return {k: v.clone() for k, v in model.policy.state_dict().items()}


def test_seeded_training_is_reproducible() -> None:
    import torch

    a, b = _train(3), _train(3)
    assert a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)


@pytest.mark.slow
def test_train_ppo_with_batched_vec_env(tmp_path: Path) -> None:
    """``agents/train_ppo.py --vec-env batched`` trains (the shipped planner-scored recipe) and
    records the vector env it used."""
    import yaml

    out = tmp_path / "run"
    cmd = [sys.executable, str(ROOT / "agents" / "train_ppo.py"), "--timesteps", "1024",
           "--n-envs", "2", "--predictor", "constant_velocity", "--eval-freq", "1024",
           "--eval-episodes", "1", "--vec-env", "batched", "--out", str(out), "--no-progress"]
    proc = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    cfg = yaml.safe_load((out / "config.yml").read_text())
    assert cfg["vec_env"] == "batched" and (out / "final_model.zip").is_file()
