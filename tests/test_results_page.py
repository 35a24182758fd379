"""The results pages are generated from the committed runs, and pool seeds as documented."""

from __future__ import annotations

from agents.tools import results_page as rp


def _row(scene: str, spec: str, success: list[int]) -> dict:
    collision = [1 - s for s in success]
    return {"scene": scene, "spec": spec, "per_episode": {"success": success, "collision": collision}}


def test_ppo_folders_pool_over_seeds_and_pair_seed_with_seed() -> None:
    rows = [
        _row("eth", "agents/policies/eth_social_implicit_seed1", [1, 1, 1, 1]),
        _row("eth", "agents/policies/eth_social_implicit_seed0", [1, 1, 0, 0]),
        _row("eth", "agents/policies/eth_none_seed0", [0, 0, 0, 0]),
        _row("eth", "agents/policies/eth_none_seed1", [0, 0, 0, 0]),
        _row("eth", "mpc:constant_velocity", [1, 0, 0, 0]),
    ]
    with_fc = rp.members(rows, "eth", rp.ENTRIES[8])
    assert [r["spec"][-5:] for r in with_fc] == ["seed0", "seed1"]
    assert rp.pooled(with_fc, "success") == [1, 1, 0, 0, 1, 1, 1, 1]
    table = rp.leaderboard(rows, intervals=False)
    assert "| PPO with forecasts | 0.750 / 0.250 (2 seeds) |" in table
    assert "| PPO without forecasts | 0.000 / 1.000 (2 seeds) |" in table
    assert "| MPC on constant velocity | 0.250 / 0.750 |" in table
    # 6 discordant pairs, all one way: p = 2 * 0.5**6
    assert "| p, PPO with vs without forecasts (success) | 0.031 |" in table


def test_committed_pages_match_the_committed_runs() -> None:
    assert rp.main(["--check"]) == 0, "run `python -m agents.tools.results_page` and commit the pages"
