"""The forecaster leaderboard: its statistics against known answers, its entries, and one small run."""

from __future__ import annotations

import json
import math
import re

import numpy as np
import pytest
from scipy.stats import spearmanr

from agents import forecaster_leaderboard as fl
from agents import forecaster_report as report


def test_within_scene_spearman_of_one_scene_is_spearmans_rho() -> None:
    rng = np.random.default_rng(0)
    x, y = rng.normal(size=9), rng.normal(size=9)
    y[3] = y[5]  # a tie: average ranks
    got = report.within_scene_spearman([(x, y)])
    assert got is not None
    assert got["rho"] == pytest.approx(spearmanr(x, y).statistic, abs=1e-12)
    half = 1.959963984540054 * math.sqrt(1.06 / (9 - 3))
    assert got["lo"] == pytest.approx(math.tanh(math.atanh(got["rho"]) - half))
    assert got["hi"] == pytest.approx(math.tanh(math.atanh(got["rho"]) + half))
    assert (got["n"], got["groups"]) == (9, 1)


def test_within_scene_spearman_ignores_how_hard_each_scene_is() -> None:
    # within each scene the metric orders the collision rates perfectly; the scenes' levels differ
    # the other way round, so pooling the raw values would mix the two
    a = (np.array([0.1, 0.2, 0.3]), np.array([0.50, 0.60, 0.70]))
    b = (np.array([1.1, 1.2, 1.3]), np.array([0.00, 0.05, 0.10]))
    c = (np.array([2.1, 2.2, 2.3]), np.array([0.20, 0.21, 0.22]))
    got = report.within_scene_spearman([a, b, c])
    assert got is not None and got["rho"] == pytest.approx(1.0)
    assert (got["n"], got["groups"]) == (9, 3)
    pooled = spearmanr(np.concatenate([a[0], b[0], c[0]]), np.concatenate([a[1], b[1], c[1]])).statistic
    assert pooled < 0.5
    reversed_ = report.within_scene_spearman([(x, -y) for x, y in (a, b, c)])
    assert reversed_ is not None and reversed_["rho"] == pytest.approx(-1.0)


def test_within_scene_spearman_without_variation_is_none() -> None:
    flat = (np.array([1.0, 2.0, 3.0]), np.array([0.2, 0.2, 0.2]))
    assert report.within_scene_spearman([flat, flat, flat]) is None
    assert report.within_scene_spearman([(np.array([1.0]), np.array([0.0]))]) is None


def _entry(key: str, clouds: str, collision: dict[str, str], ade: float) -> dict:
    scenes = {}
    for scene, col in collision.items():
        n = len(col)
        c = sum(int(v) for v in col)
        cell = {"offline": {"ade": ade, "fde": 2 * ade, "amd": ade, "amv": 0.1, "kde": 1.0},
                "online": {"ade": ade, "fde": 2 * ade, "amd": ade, "amv": 0.1, "kde": 1.0,
                           "cover50": 0.5, "cover90": 0.8}}
        for planner in fl.PLANNERS:
            for setting in fl.SETTINGS:
                cell[f"{planner}_{setting}"] = {
                    "success": 1 - c / n, "collision": c / n, "success_lo": 0.0, "success_hi": 1.0,
                    "collision_lo": 0.0, "collision_hi": 1.0,
                    "per_episode": {"collision": col,
                                    "success": "".join("1" if v == "0" else "0" for v in col)}}
        scenes[scene] = cell
    return {"key": key, "label": key, "predictor": key, "clouds": clouds, "scenes": scenes}


def _results() -> dict:
    entries = [
        _entry("ground_truth", "truth", {"eth": "0000", "hotel": "0000"}, 0.0),
        _entry("constant_velocity", "samples", {"eth": "1100", "hotel": "1000"}, 0.6),
        _entry("better", "samples", {"eth": "1000", "hotel": "0000"}, 0.3),
        _entry("worse", "samples", {"eth": "1111", "hotel": "1110"}, 0.9),
    ]
    for scene in ("eth", "hotel"):
        entries[0]["scenes"][scene]["offline"] = entries[0]["scenes"][scene]["online"] = {
            "ade": 0.0, "fde": 0.0, "exact": True}
    return {"command": "python -m agents.forecaster_leaderboard", "episodes": 4, "seed": 0,
            "scenes": ["eth", "hotel"], "max_dist_scenes": 150, "max_online_scenes": 250,
            "reference": "constant_velocity", "entries": entries}


def test_rates_pool_the_scenes_and_pair_the_episodes() -> None:
    out = _results()
    worse, ref = out["entries"][3], out["entries"][1]
    rate, lo, hi = report.pooled_rate(worse, ["eth", "hotel"], "mpc", "replay", "collision")
    assert rate == pytest.approx(7 / 8) and lo < rate < hi
    # discordant pairs: 4 episodes where only "worse" collides, none the other way: p = 2 x 0.5^4
    assert report.paired_p(worse, ref, ["eth", "hotel"], "mpc", "replay", "collision") == pytest.approx(0.125)
    assert report.paired_p(ref, ref, ["eth"], "mpc", "replay", "collision") is None


def test_metrics_of_the_leaderboard() -> None:
    cell = _results()["entries"][1]["scenes"]["eth"]
    assert report.metric(cell, "offline", "amd_amv") == pytest.approx(0.35)
    assert report.metric(cell, "online", "cover90_error") == pytest.approx(0.1)
    oracle = _results()["entries"][0]["scenes"]["eth"]
    assert report.metric(oracle, "offline", "ade") is None  # exact by construction: not ranked


def test_correlations_leave_the_oracle_out_and_rank_within_scenes() -> None:
    table = report.correlations(_results())
    ade = table["offline ADE"]["MPC, replay"]
    assert ade is not None and ade["n"] == 6 and ade["rho"] == pytest.approx(1.0)


def test_pages_hold_every_entry() -> None:
    out = _results()
    page = report.full_page(out, image="leaderboard.png")
    for e in out["entries"]:
        assert f"| {e['label']} |" in page
    assert "0 / 0 (exact)" in page and "![" in page and "### ETH" in page
    assert "(p 0.125)" in page  # the pooled McNemar of "worse" against constant velocity
    assert not re.search(r"\[\d", report.readme_table(out))  # no intervals in the README


def test_entries_are_checked() -> None:
    assert [e.key for e in fl.entries_for(["constant_velocity", "none"], [])] == ["constant_velocity", "none"]
    with pytest.raises(ValueError, match="unknown entry 'cv'"):
        fl.entries_for(["cv"], [])
    with pytest.raises(ValueError, match="unknown forecaster 'no_such_forecaster'"):
        fl.entries_for(["constant_velocity"], ["no_such_forecaster"])
    with pytest.raises(ValueError, match="already an entry"):
        fl.entries_for(None, ["kalman"])


def test_the_plan_holds_every_cell_and_leaves_the_oracle_unmeasured() -> None:
    entries = fl.entries_for(["ground_truth", "constant_velocity"], [])
    units = fl.plan(entries, ["eth", "univ"], episodes=120, seed=0, max_dist_scenes=10, max_online_scenes=10)
    cells = {u.cell for u in units}
    assert ("ground_truth", "eth", "offline") not in cells
    assert ("constant_velocity", "univ", "online") in cells
    # 120 episodes in chunks of 50: 3 chunks per (entry, scene, planner, setting)
    assert sum(1 for c in cells if c[2] in fl.PLANNERS) == 2 * 2 * 2 * 2 * 3
    assert len({u.key for u in units}) == len(units)
    assert units[0].cell[1] == "univ"  # the costliest first


@pytest.mark.slow
def test_a_small_leaderboard_runs_and_resumes(tmp_path, real_data) -> None:
    argv = ["--entries", "constant_velocity", "none", "--scenes", "hotel", "--episodes", "2",
            "--max-dist-scenes", "2", "--max-online-scenes", "2", "--out", str(tmp_path)]
    out = fl.main(argv)
    for name in ("results.json", "leaderboard.md", "leaderboard.png"):
        assert (tmp_path / name).is_file()
    cv, none = out["entries"]
    cell = cv["scenes"]["hotel"]
    assert cell["offline"]["ade"] > 0 and cell["online"]["cover90"] is not None
    assert none["scenes"]["hotel"]["offline"]["amd"] is None  # deterministic clouds: undefined
    for planner in fl.PLANNERS:
        for setting in fl.SETTINGS:
            assert len(cell[f"{planner}_{setting}"]["per_episode"]["collision"]) == 2
    again = fl.main([*argv, "--resume"])
    strip = lambda d: {k: v for k, v in d.items() if k not in ("wall_s", "command")}  # noqa: E731
    assert json.dumps(strip(again), sort_keys=True) == json.dumps(strip(out), sort_keys=True)
