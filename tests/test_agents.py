"""Agents: PPO training smoke test (subprocess), evaluation, ORCA, intervals, shipped policies."""

from __future__ import annotations

import csv
import json
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
# train_ppo.py on the behaviour-cloning recipe (ETH's own is the planner-scored one)
TRAIN_BC = [sys.executable, str(ROOT / "agents" / "train_ppo.py"), "--recipe", "behaviour_cloning"]

from agents.baselines.orca import OrcaParams, OrcaPolicy, orca_line  # noqa: E402
from agents.ppo.pipeline import BASE_KEYS, FORECAST_KEYS, make_env, pipeline_for  # noqa: E402
from agents.ppo.split_vec_env import vec_env_kind  # noqa: E402
from agents.stats import summarize, wilson_interval  # noqa: E402

POLICIES = ROOT / "agents" / "policies"


# --- pure functions ----------------------------------------------------------------------------
def test_wilson_interval_known_values() -> None:
    lo, hi = wilson_interval(5, 10)
    assert lo == pytest.approx(0.2366, abs=1e-4) and hi == pytest.approx(0.7634, abs=1e-4)
    lo, hi = wilson_interval(0, 10)
    assert lo == 0.0 and hi == pytest.approx(0.2775, abs=1e-4)
    lo, hi = wilson_interval(200, 200)
    assert hi == 1.0 and lo == pytest.approx(0.9812, abs=1e-4)
    assert all(math.isnan(v) for v in wilson_interval(0, 0))


def test_summarize_rates_means_and_optional_prediction_metrics() -> None:
    base = {"success": 1.0, "collision": 0.0, "timeout": 0.0, "out_of_bounds": 0.0,
            "time_to_goal": 10.0, "path_length": 9.0, "min_distance": 0.5, "intrusion_ratio": 0.1}
    failed = {**base, "success": 0.0, "collision": 1.0, "time_to_goal": math.inf, "min_distance": -0.1}
    s = summarize([base, failed])
    assert s["success"] == 0.5 and s["collision"] == 0.5 and s["episodes"] == 2
    assert s["time_to_goal"] == 10.0  # inf (failed episode) skipped
    assert s["min_distance"] == pytest.approx(0.2)
    assert s["pred_ade"] is None
    s = summarize([{**base, "pred_ade": 0.4}, {**failed, "pred_ade": 0.6}])
    assert s["pred_ade"] == pytest.approx(0.5)


class _Cfg:
    """The two config fields ORCA reads."""

    class robot:  # noqa: N801
        kinematics = "holonomic"
        max_speed = 1.0

    control_period = 0.4


def _obs(peds: list[list[float]], goal: tuple[float, float] = (8.0, 0.0)) -> dict[str, np.ndarray]:
    k = 10
    p = np.zeros((k, 5), dtype=np.float32)
    mask = np.zeros(k, dtype=np.float32)
    for i, row in enumerate(peds):
        p[i] = row
        mask[i] = 1.0
    robot = np.array([1.0, 0.0, goal[0], goal[1], 0.3, 1.0], dtype=np.float32)
    return {"robot": robot, "pedestrians": p.reshape(-1), "pedestrian_mask": mask}


def test_orca_goes_straight_without_pedestrians() -> None:
    action, _ = OrcaPolicy(_Cfg()).predict(_obs([]))
    np.testing.assert_allclose(action, [1.0, 0.0], atol=1e-6)


def test_orca_avoids_an_oncoming_pedestrian() -> None:
    # someone 3 m ahead, slightly left, walking at us at 1 m/s: ORCA must not keep heading at them
    action, _ = OrcaPolicy(_Cfg(), OrcaParams(time_horizon=3.0, safety_margin=0.1)).predict(
        _obs([[3.0, 0.1, -1.0, 0.0, 0.3]])
    )
    assert np.linalg.norm(action) <= 1.0 + 1e-6
    assert action[1] < -0.2, "should sidestep to the right, away from the pedestrian"
    # the chosen velocity lies on the allowed side of that pedestrian's half-plane
    (px, py), (dx, dy) = orca_line((3.0, 0.1), (2.0, 0.0), (1.0, 0.0), 0.7, 3.0, 0.4)
    assert dx * (py - action[1]) - dy * (px - action[0]) <= 1e-6


def test_orca_batched_matches_single() -> None:
    pol = OrcaPolicy(_Cfg())
    a = _obs([[2.0, 0.5, -0.5, 0.0, 0.3], [1.5, -1.0, 0.0, 0.8, 0.3]])
    b = _obs([[4.0, -0.2, -1.2, 0.1, 0.3]], goal=(3.0, 4.0))
    batch = {k: np.stack([a[k], b[k]]) for k in a}
    out, _ = pol.predict(batch)
    np.testing.assert_allclose(out[0], pol.predict(a)[0], atol=1e-6)
    np.testing.assert_allclose(out[1], pol.predict(b)[0], atol=1e-6)


def test_memo_forecaster_reuses_the_first_draw() -> None:
    from crowdenv.envs.forecasts import MemoForecaster

    class Counting:
        calls = 0

        def predict(self, histories: np.ndarray, num_samples: int, rng: np.random.Generator,
                    observed: np.ndarray | None = None) -> np.ndarray:
            self.calls += 1
            return rng.normal(size=(len(histories), 12, num_samples, 2)).astype(np.float32)

    inner = Counting()
    memo = MemoForecaster(inner)
    h = np.arange(32, dtype=np.float64).reshape(2, 8, 2)
    rng = np.random.default_rng(0)
    a = memo.predict(h, 5, rng)
    b = memo.predict(h.copy(), 5, rng)
    assert inner.calls == 1 and np.array_equal(a, b) and not a.flags.writeable
    memo.predict(h + 1.0, 5, rng)
    assert inner.calls == 2 and memo.hits == 1 and memo.misses == 2


# --- with the real data ---------------------------------------------------------------------------
@pytest.mark.usefixtures("real_data")
def test_pipelines_differ_only_by_the_forecast_inputs() -> None:
    with_forecast = make_env("CrowdNav-ETH-v0", pipeline_for("constant_velocity"))
    without = make_env("CrowdNav-ETH-v0", pipeline_for("none"))
    assert set(without.observation_space.spaces) == set(BASE_KEYS)
    assert set(with_forecast.observation_space.spaces) == set(BASE_KEYS) | set(FORECAST_KEYS)
    obs_f, _ = with_forecast.reset(seed=3)
    obs_n, _ = without.reset(seed=3)
    for key in BASE_KEYS:
        np.testing.assert_array_equal(obs_f[key], obs_n[key])
    assert with_forecast.observation_space.contains(obs_f)
    assert without.observation_space.contains(obs_n)


def _env() -> dict[str, str]:
    """The test's own environment, without PYTHONPATH: scripts run by path find ``agents`` because
    the package is installed."""
    return {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}


def test_exact_mcnemar_known_values() -> None:
    from agents.compare import compare, mcnemar_exact

    assert mcnemar_exact([1] * 6, [0] * 6) == (6, 0, pytest.approx(2 * 0.5**6))
    assert mcnemar_exact([1, 0, 1, 1], [1, 0, 1, 1]) == (0, 0, 1.0)  # no discordant pair
    assert mcnemar_exact([1, 0], [0, 1])[2] == 1.0
    # 10 discordant pairs split 8/2: p = 2 * P(X <= 2), X ~ Bin(10, 1/2) = 2 * 56 / 1024
    a = [1] * 8 + [0] * 2 + [1] * 5
    b = [0] * 8 + [1] * 2 + [1] * 5
    assert mcnemar_exact(a, b)[2] == pytest.approx(112 / 1024)
    rows = {"A": {"per_episode": {"collision": a, "success": b}},
            "B": {"per_episode": {"collision": b, "success": a}}}
    r = compare(rows, ["A"], ["B"])
    assert r["collision"]["only_a"] == 8 and r["success"]["only_b"] == 8
    with pytest.raises(ValueError, match="as many"):
        compare(rows, ["A", "B"], ["B"])


def test_compare_on_collision_kinds_and_their_union() -> None:
    """``outcomes`` tests any per-episode key; ``k1+k2`` is 1 where either is."""
    from agents.compare import compare

    a = {"collision": [1, 1, 1, 0], "success": [0, 0, 0, 1], "robot": [1, 0, 0, 0],
         "ped": [0, 1, 0, 0], "new": [0, 0, 1, 0]}
    b = {"collision": [0, 0, 1, 1], "success": [1, 1, 0, 0], "robot": [0, 0, 0, 0],
         "ped": [0, 0, 0, 1], "new": [0, 0, 1, 0]}
    rows = {"A": {"per_episode": a}, "B": {"per_episode": b}}
    r = compare(rows, ["A"], ["B"], ["robot+ped", "new"])
    assert sorted(r) == ["new", "robot+ped"]
    # A: robot or ped in episodes 0, 1; B: ped in episode 3 -> 2 A-only, 1 B-only
    assert (r["robot+ped"]["a"], r["robot+ped"]["b"]) == (0.5, 0.25)
    assert (r["robot+ped"]["only_a"], r["robot+ped"]["only_b"]) == (2, 1)
    assert r["new"]["only_a"] == r["new"]["only_b"] == 0 and r["new"]["p"] == 1.0
    with pytest.raises(KeyError, match="'fault'.*evaluate again"):
        compare(rows, ["A"], ["B"], ["robot+fault"])
    assert compare(rows, ["A"], ["B"]).keys() == {"collision", "success"}  # the default


def test_compare_command_line_outcomes(tmp_path: Path) -> None:
    from agents.compare import main

    rows = [{"scene": "eth", "policy": p, "per_episode": {"collision": c, "success": [1 - x for x in c],
                                                           "collision_robot_fault": c}}
            for p, c in (("A", [1, 1, 0]), ("B", [0, 0, 0]))]
    path = tmp_path / "results.json"
    path.write_text(json.dumps({"rows": rows}))
    text = main(["--results", str(path), "--a", "A", "--b", "B", "--outcomes", "collision_robot_fault"])
    assert text.splitlines()[:2] == ["| comparison (eth) | collision_robot_fault |", "|---|---|"]
    assert "0.667 vs 0.000, p = 0.500" in text
    default = main(["--results", str(path), "--a", "A", "--b", "B"])
    assert default.splitlines()[0] == "| comparison (eth) | collision | success |"


def test_linear_schedules_from_hyperparams() -> None:
    from agents.train_ppo import load_hyperparams, resolve_schedules

    kw = resolve_schedules({"learning_rate": "lin_3.0e-4", "clip_range": 0.2, "n_steps": 512})
    assert kw["learning_rate"](1.0) == pytest.approx(3e-4)
    assert kw["learning_rate"](0.25) == pytest.approx(7.5e-5)
    assert kw["clip_range"] == 0.2 and kw["n_steps"] == 512
    with pytest.raises(ValueError, match="'clip_range'"):
        resolve_schedules({"clip_range": "cosine_0.2"})
    hp = load_hyperparams("CrowdNav-ETH-v0")  # the shipped file resolves
    assert callable(resolve_schedules(hp)["learning_rate"])


@pytest.mark.slow
@pytest.mark.usefixtures("real_data")
def test_train_ppo_smoke(tmp_path: Path) -> None:
    out = tmp_path / "run"
    cmd = [*TRAIN_BC, "--timesteps", "2048", "--n-envs", "2",
           "--predictor", "constant_velocity", "--seed", "3", "--eval-freq", "512", "--eval-episodes", "2",
           "--pretrain-rounds", "2", "--pretrain-steps", "200", "--critic-warmup", "1",
           "--env-set", "reward.collision=-1.0", "--out", str(out), "--no-progress", "--rerun"]
    proc = subprocess.run(cmd, cwd=ROOT, env=_env(), capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-3000:]
    for name in ("config.yml", "evaluations.csv", "best_model.zip", "final_model.zip", "train_log",
                 "curves.rrd", "curves.png", "pretrain.csv", "pretrained_model.zip"):
        assert (out / name).is_file(), name
    import yaml

    cfg = yaml.safe_load((out / "config.yml").read_text())
    assert cfg["seed"] == 3 and cfg["env_id"] == "CrowdNav-ETH-v0" and cfg["recipe"] == "behaviour_cloning"
    assert cfg["vec_env"] == vec_env_kind("auto", 2)  # the default, resolved for this machine
    assert cfg["pipeline"]["predictor"]["type"] == "constant_velocity"
    assert "n_steps" in cfg["hyperparams"] and cfg["env_config"]["scene"] == "eth"
    assert cfg["result"]["env_steps"] >= 512 and cfg["result"]["env_steps_per_s"] > 0
    with open(out / "evaluations.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert rows and all(0.0 <= float(r["success"]) <= 1.0 for r in rows)
    log = (out / "train_log").read_text()
    assert "env steps/s" in log and "critic warm-up done" in log and "pretrain round 1" in log
    assert float(rows[0]["timesteps"]) == 0  # the warm-started policy, before PPO
    assert cfg["pretrain"]["rounds"] == 2 and cfg["pretrain"]["expert"] == "mpc"
    assert cfg["env_set"] == {"reward": {"collision": -1.0}}
    assert cfg["expert_forecaster_weights"] is None  # the mpc expert planned on the policy's own clouds
    with open(out / "pretrain.csv", newline="") as f:
        rounds = list(csv.DictReader(f))
    assert [float(r["beta"]) for r in rounds] == [1.0, 0.5]
    assert [int(r["samples"]) for r in rounds] == [200, 400]
    # a second run starts from the first one's warm start, without one of its own
    again = tmp_path / "again"
    cmd = [*TRAIN_BC, "--timesteps", "512", "--n-envs", "1",
           "--predictor", "constant_velocity", "--eval-freq", "512", "--eval-episodes", "1",
           "--init-from", str(out / "pretrained_model.zip"), "--out", str(again), "--no-progress"]
    proc = subprocess.run(cmd, cwd=ROOT, env=_env(), capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert not (again / "pretrain.csv").exists()
    assert "initialised from" in (again / "train_log").read_text()


@pytest.mark.slow
@pytest.mark.usefixtures("real_data")
def test_train_ppo_on_the_official_checkpoint_copies_no_data(tmp_path: Path) -> None:
    """``--predictor official``: the authors' checkpoint is read from the data folder, its
    forecasts are memoised like ours, and nothing of it is copied into the run (data files are
    never shipped); a weights file for it is refused."""
    import yaml

    from agents.specs import policy_label

    out = tmp_path / "run"
    base = [*TRAIN_BC, "--timesteps", "256", "--n-envs", "1",
            "--predictor", "official", "--pretrain", "none", "--critic-warmup", "0", "--eval-freq", "256",
            "--eval-episodes", "1", "--no-progress", "--out", str(out)]
    proc = subprocess.run(base, cwd=ROOT, env=_env(), capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-3000:]
    cfg = yaml.safe_load((out / "config.yml").read_text())
    assert cfg["pipeline"]["predictor"] == {"type": "official", "summary": True}
    assert cfg["memo_forecasts"] is True and cfg["forecaster_weights"] is None
    assert not (out / "forecaster.pt").exists()
    assert not [f for f in out.iterdir() if f.suffix in (".pt", ".pth")]
    assert policy_label(str(out)).startswith("PPO (official, seed 0")
    proc = subprocess.run([*base, "--forecaster-weights", "w.pt"], cwd=ROOT, env=_env(),
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode != 0 and "--forecaster-weights" in proc.stderr


@pytest.mark.slow
@pytest.mark.usefixtures("real_data")
def test_training_is_bit_reproducible_on_one_machine(tmp_path: Path) -> None:
    """Three runs with the same seed (2 envs, Social-Implicit forecasts, a warm start, periodic
    evaluations) give the same curve and the same weights, bit for bit: both envs in the
    training process (``local``, what the default ``auto`` is on 2 cores), env 0 there and env 1
    in a worker (``split``, agents/ppo/split_vec_env.py), and SB3's SubprocVecEnv (both envs in
    worker processes)."""
    import torch
    from stable_baselines3 import PPO

    runs = []
    for name in ("local", "split", "subproc"):
        out = tmp_path / name
        cmd = [*TRAIN_BC, "--timesteps", "2048", "--n-envs", "2",
               "--predictor", "social_implicit", "--seed", "5", "--eval-freq", "1024", "--eval-episodes", "3",
               "--pretrain-rounds", "2", "--pretrain-steps", "300", "--critic-warmup", "1",
               "--vec-env", name, "--out", str(out), "--no-progress"]
        proc = subprocess.run(cmd, cwd=tmp_path, env=_env(), capture_output=True, text=True, timeout=600)
        assert proc.returncode == 0, proc.stderr[-3000:]
        with open(out / "evaluations.csv", newline="") as f:
            timing = ("wall_s", "env_steps_per_s")
            rows = [{k: v for k, v in r.items() if k not in timing} for r in csv.DictReader(f)]
        params = PPO.load(out / "final_model.zip", device="cpu").policy.state_dict()
        runs.append((rows, params))
    (rows_a, params_a), *others = runs
    assert len(rows_a) == 3  # after the warm start, at 1024 and at 2048 steps
    for rows_b, params_b in others:
        assert rows_a == rows_b
        assert params_a.keys() == params_b.keys()
        assert all(torch.equal(params_a[k], params_b[k]) for k in params_a)


def _specs() -> list[str]:
    from agents.specs import policy_folders

    return ["goal", "orca", *(str(p) for p in policy_folders() if p.name.startswith("eth_"))]


@pytest.mark.usefixtures("real_data")
def test_shipped_policies_exist_for_eth_with_and_without_forecasts() -> None:
    import yaml

    kinds = set()
    for folder in POLICIES.iterdir():
        if (folder / "config.yml").is_file():
            cfg = yaml.safe_load((folder / "config.yml").read_text())
            assert (folder / "model.zip").is_file()
            if cfg["scene"] == "eth":
                kinds.add(cfg["pipeline"]["predictor"]["type"])
    assert "none" in kinds and kinds - {"none"}, kinds


@pytest.mark.usefixtures("real_data")
def test_evaluate_few_episodes_writes_tables(tmp_path: Path) -> None:
    from agents.evaluate import main
    from agents.stats import FAULT_KEYS as kinds
    from agents.stats import PER_EPISODE_KEYS

    rows = main(["--scenes", "eth", "--episodes", "3", "--out", str(tmp_path), "--policies", *_specs()])
    assert len(rows) == len(_specs())
    labels = {r["policy"] for r in rows}
    assert labels >= {"goal-seeking", "ORCA"}
    assert any(label.startswith("PPO (none, seed 0") for label in labels), labels
    collided = 0
    for r in rows:
        assert r["episodes"] == 3
        assert abs(r["success"] + r["collision"] + r["timeout"] + r["out_of_bounds"] - 1.0) < 1e-9
        assert r["collision_lo"] <= r["collision"] <= r["collision_hi"]
        # the per-episode kinds: exclusive, one per collision, and averaging to the row's shares
        per = r["per_episode"]
        assert [sum(k) for k in zip(*(per[k] for k in kinds), strict=True)] == per["collision"]
        for k in PER_EPISODE_KEYS:
            assert len(per[k]) == 3 and sum(per[k]) / 3 == pytest.approx(r[k])
        collided += sum(per["collision"])
    assert collided > 0  # the check above saw at least one collision's kind
    data = json.loads((tmp_path / "results.json").read_text())
    assert len(data["rows"]) == len(rows)
    assert (tmp_path / "results.csv").is_file()
    assert "| eth | ORCA |" in (tmp_path / "results.md").read_text()


@pytest.mark.usefixtures("real_data")
def test_evaluation_is_reproducible_under_a_fixed_seed() -> None:
    from agents.evaluate import evaluate

    def run(seed: int) -> list[dict]:
        rows = evaluate(_specs(), ["eth"], 4, seed, log=lambda m: None)
        return [{k: v for k, v in r.items() if k != "wall_s"} for r in rows]

    first, second = run(11), run(11)
    assert first == second
    assert run(12) != first


def test_the_public_api_is_imported_on_first_use() -> None:
    """``import agents`` loads neither torch nor stable-baselines3; the public names resolve."""
    code = ("import sys, agents\n"
            "assert not {'torch', 'stable_baselines3', 'gymnasium'} & set(sys.modules), sorted(sys.modules)\n"
            "from agents import GoalSeekingPolicy, load_policy, mcnemar_exact, run_episodes\n"
            "assert mcnemar_exact([1, 0], [1, 0]) == (0, 0, 1.0) and callable(run_episodes)\n"
            "assert set(agents.__all__) <= set(dir(agents))\n")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr[-2000:]
