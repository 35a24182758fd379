"""Sweeps and sharded evaluation on a local Ray with 2 CPUs (real but tiny trials)."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import pytest

from agents.files import POLICIES_DIR

ROOT = Path(__file__).resolve().parents[1]
# a tiny trial of the behaviour-cloning recipe: a 2 x 100-step warm start, one PPO rollout (512
# steps, n_steps of ppo.yml), 2 training-time evaluation episodes
TINY = ["--recipe", "behaviour_cloning", "--timesteps", "256", "--table-episodes", "2",
        "--eval-episodes", "2", "--eval-freq", "100000",
        "--pretrain-rounds", "2", "--pretrain-steps", "100", "--critic-warmup", "1",
        "--num-cpus", "2", "--no-progress"]


# --- pure parts ---------------------------------------------------------------------------------
def test_chunks_cover_the_seeds_in_order() -> None:
    from agents.ray_tasks import chunks

    assert chunks(3, 5, 2) == [[3, 4], [5, 6], [7]]
    assert chunks(0, 4, 50) == [[0, 1, 2, 3]]
    with pytest.raises(ValueError, match="per chunk"):
        chunks(0, 4, 0)


def test_grid_from_yaml_and_flags_with_clear_errors(tmp_path: Path) -> None:
    from agents.tools.sweep import parse_args, resolve_grid
    from agents.tools.sweep_grid import trial_specs

    grid_file = tmp_path / "grid.yml"
    grid_file.write_text("scenes: [eth, hotel]\nseeds: [0, 1]\ntrain_args: ['--eval-freq', '4000']\n")
    args, rest = parse_args(["--config", str(grid_file), "--seeds", "2", "--n-envs", "2"])
    grid = resolve_grid(args, rest)
    assert grid["scenes"] == ["eth", "hotel"] and grid["seeds"] == [2]  # the flag wins
    specs = trial_specs(grid)
    assert [s["name"] for s in specs] == ["eth_social_implicit_seed2", "eth_none_seed2",
                                          "hotel_social_implicit_seed2", "hotel_none_seed2"]
    assert specs[0]["train_args"][-4:] == ["--eval-freq", "4000", "--n-envs", "2"]
    args, rest = parse_args(["--hyperparams", "ppo.yml", "--forecaster-weights=w.pt"])
    assert resolve_grid(args, rest)["train_args"] == ["--hyperparams", str(Path("ppo.yml").resolve()),
                                                      f"--forecaster-weights={Path('w.pt').resolve()}"]
    grid_file.write_text("scenes: [eth]\nepisodes: 3\n")
    with pytest.raises(SystemExit, match="unknown key"):
        resolve_grid(*parse_args(["--config", str(grid_file)]))
    with pytest.raises(SystemExit, match="set by the sweep"):
        resolve_grid(*parse_args(["--seed", "3"]))
    grid_file.write_text("scenes: [eth, hotel]\nseeds: [0]\nscene_seeds: {eth: [0, 1]}\n"
                         "baselines: [orca, 'mpc:social_implicit']\n")
    grid = resolve_grid(*parse_args(["--config", str(grid_file)]))
    assert [s["name"] for s in trial_specs(grid)] == [
        "eth_social_implicit_seed0", "eth_social_implicit_seed1", "eth_none_seed0", "eth_none_seed1",
        "hotel_social_implicit_seed0", "hotel_none_seed0"]
    from agents.tools.sweep_grid import baseline_specs

    assert [b["name"] for b in baseline_specs(grid)][:2] == ["eth_orca", "eth_mpc-social_implicit"]
    for bad in ("scene_seeds: {zara1: [0]}\n", "scene_seeds: {eth: []}\n", "baselines: [mpc:oracle]\n"):
        grid_file.write_text("scenes: [eth]\n" + bad)
        with pytest.raises(SystemExit, match="scene_seeds|forecaster|baseline"):
            resolve_grid(*parse_args(["--config", str(grid_file)]))
    with pytest.raises(SystemExit):  # not a train_ppo.py option: argparse names it
        resolve_grid(*parse_args(["--learning-rat", "3"]))


def test_finished_task_with_other_settings_is_an_error(tmp_path: Path) -> None:
    from agents.tools.sweep import prepare

    folder = tmp_path / "t"
    assert prepare(folder, {"a": 1}) is True
    (folder / "result.json").write_text("{}")
    assert prepare(folder, {"a": 1}) is False  # finished: skipped
    with pytest.raises(SystemExit, match="other settings"):
        prepare(folder, {"a": 2})


# --- on Ray ---------------------------------------------------------------------------------------
@pytest.mark.slow
@pytest.mark.usefixtures("real_data")
def test_two_trial_sweep_completes_then_rerun_skips(local_ray: Any, tmp_path: Path,
                                                    capsys: pytest.CaptureFixture[str]) -> None:
    from agents.tools.sweep import main

    out = tmp_path / "sweep"
    argv = ["--scenes", "eth", "--predictors", "none", "--seeds", "0", "1", "--baselines", "orca",
            "--out", str(out), *TINY]
    first = main(argv)
    assert first["failed"] == [] and first["done"] == 3 and first["skipped"] == 0  # 2 trials + ORCA
    results = sorted(out.glob("*/*/result.json"))
    assert [p.parent.name for p in results] == ["eth_orca", "eth_none_seed0", "eth_none_seed1"]
    trial = json.loads((out / "trials" / "eth_none_seed0" / "result.json").read_text())
    assert len(trial["episodes"]) == 2 and trial["train"]["env_steps"] >= 256
    assert (out / "trials" / "eth_none_seed0" / "trial.log").is_file()
    assert (out / "curves_eth.png").stat().st_size > 1000
    table = (out / "results.md").read_text()
    assert "| eth | ORCA | - | 2 |" in table and "| eth | PPO (none) | 0, 1 | 4 |" in table
    stamps = [p.stat().st_mtime_ns for p in results]

    again = main(argv)
    assert again["done"] == 0 and again["skipped"] == 3 and again["failed"] == []
    assert [p.stat().st_mtime_ns for p in results] == stamps  # nothing retrained
    capsys.readouterr()
    main(["--report", str(out)])
    assert capsys.readouterr().out.strip() == table.strip()


@pytest.mark.slow
@pytest.mark.usefixtures("real_data")
def test_failing_trial_is_reported_and_the_other_completes(
    local_ray: Any, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from agents.tools.sweep import main
    from agents.train_ppo import HYPERPARAMS

    broken = tmp_path / "ppo.yml"  # a hyperparameter that fails for the Hotel trial only
    broken.write_text(HYPERPARAMS.read_text() + "CrowdNav-Hotel-v0:\n  learning_rate: cosine_1e-3\n")
    out = tmp_path / "sweep"
    with pytest.raises(SystemExit) as exit_info:
        main(["--scenes", "eth", "hotel", "--predictors", "none", "--seeds", "0", "--baselines",
              "--hyperparams", str(broken), "--out", str(out), *TINY])
    assert exit_info.value.code == 1
    err = capsys.readouterr().err
    assert "FAILED hotel_none_seed0" in err and "learning_rate" in err  # with the end of its log
    assert (out / "trials" / "eth_none_seed0" / "result.json").is_file()
    assert not (out / "trials" / "hotel_none_seed0" / "result.json").exists()
    assert "cosine_1e-3" in (out / "trials" / "hotel_none_seed0" / "trial.log").read_text()
    assert "Not finished (missing from the table): hotel_none_seed0." in (out / "results.md").read_text()


def _same(a: Any, b: Any) -> bool:
    """Exact equality, NaN equal to NaN."""
    if isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b):
        return True
    if isinstance(a, dict) and isinstance(b, dict):
        return a.keys() == b.keys() and all(_same(a[k], b[k]) for k in a)
    if isinstance(a, list) and isinstance(b, list):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b, strict=True))
    return a == b


@pytest.mark.slow
@pytest.mark.usefixtures("real_data")
def test_sharded_evaluation_equals_serial(local_ray: Any) -> None:
    from agents.evaluate import episode_results, evaluate, evaluate_on_ray, markdown
    from agents.ray_tasks import chunks

    ppo = str(POLICIES_DIR / "eth_social_implicit_seed0")
    # episodes do not depend on what the env ran before: one env for all seeds == fresh env per chunk
    for spec in ("orca", ppo):
        serial = episode_results(spec, "eth", range(5))
        chunked = [r for part in chunks(0, 5, 2) for r in episode_results(spec, "eth", part)]
        assert _same(serial, chunked), spec
    specs = ["goal", "orca", ppo]
    quiet = lambda m: None  # noqa: E731
    serial_rows = evaluate(specs, ["eth"], 5, 0, log=quiet)
    ray_rows = evaluate_on_ray(specs, ["eth"], 5, 0, chunk_episodes=2, log=quiet, progress=False)
    drop = lambda rows: [{k: v for k, v in r.items() if k != "wall_s"} for r in rows]  # noqa: E731
    assert _same(drop(serial_rows), drop(ray_rows))
    assert markdown(serial_rows, 5, 0) == markdown(ray_rows, 5, 0)
