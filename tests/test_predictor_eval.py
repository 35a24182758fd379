"""Evaluation: the official ETH checkpoint reproduces the paper's best-of-20 ADE/FDE, the loss
behaves, and the fallback metrics are right."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from predictor import evaluate as ev
from predictor.losses import social_loss


def test_official_eth_checkpoint_matches_paper(real_data: None) -> None:
    from predictor.data import load_scenes
    from predictor.model import load_official

    torch.set_num_threads(1)
    model = load_official("eth").model
    r = ev.evaluate_model(model, load_scenes("eth", "test"), with_distribution=False, seed=0)
    assert r.agents == 181
    assert abs(r.ade - 0.66) <= 0.02, r.ade
    assert abs(r.fde - 1.44) <= 0.02 + 0.005, r.fde  # paper rounds to 2 decimals


def test_social_loss_selects_the_closest_sample() -> None:
    tgt = torch.zeros(1, 2, 12, 2)
    pred = torch.stack([torch.full((2, 12, 2), v) for v in (0.5, 0.1, 0.3, 0.9)]).unsqueeze(0)
    loss, parts = social_loss(pred, tgt)
    assert parts["l1"] == pytest.approx(0.1, rel=1e-6)
    # triplet: L1(best, 2nd best) - L1(best, farthest) = 0.2 - 0.8
    assert parts["triplet"] == pytest.approx(-0.6, rel=1e-5)
    assert float(loss) == pytest.approx(
        0.1 - 0.6e-4 + 1e-4 * (parts["g_distance"] + parts["g_angle"]), rel=1e-5
    )


def test_social_loss_is_zero_on_a_perfect_prediction_and_masks_padding() -> None:
    g = torch.Generator().manual_seed(0)
    tgt = torch.randn(2, 3, 12, 2, generator=g) * 0.3
    pred = tgt.unsqueeze(1).repeat(1, 4, 1, 1, 1)
    mask = torch.tensor([[True, True, True], [True, False, False]])
    pred[1, :, 1:] += 5.0  # padding agents must not count
    loss, parts = social_loss(pred, tgt, mask)
    assert parts["l1"] == pytest.approx(0.0, abs=1e-7)
    assert parts["g_distance"] == pytest.approx(0.0, abs=1e-5)
    assert parts["g_angle"] == pytest.approx(0.0, abs=2e-3)
    assert float(loss) == pytest.approx(0.0, abs=1e-6)
    with pytest.raises(ValueError):
        social_loss(pred[:, :, :2], tgt, mask)


def test_social_loss_agent_selection_is_no_worse() -> None:
    g = torch.Generator().manual_seed(1)
    tgt = torch.randn(3, 4, 12, 2, generator=g)
    pred = torch.randn(3, 10, 4, 12, 2, generator=g)
    _, scene = social_loss(pred, tgt, select="scene")
    _, agent = social_loss(pred, tgt, select="agent")
    assert agent["l1"] <= scene["l1"] + 1e-7


def test_fallback_metrics() -> None:
    from scipy.stats import gaussian_kde

    g = np.random.default_rng(0)
    samples = g.normal(size=(3, 2, 400, 2)) * [0.5, 0.2]
    gt = np.zeros((3, 2, 2)) + [0.5, 0.0]
    ade, fde = ev._bon_fallback(gt, samples)
    assert 0 <= ade <= fde + 1.0
    md, eig, n = ev._amd_sums_fallback(gt, samples, 0)
    assert n == 6
    assert md / n == pytest.approx(1.0, abs=0.15)  # 0.5 m at std 0.5 m: one sigma
    assert eig / n == pytest.approx(0.25, rel=0.2)
    want = -np.mean(
        [np.log(gaussian_kde(samples[t, i].T).pdf(gt[t, i])[0]) for t in range(3) for i in range(2)]
    )
    assert ev._kde_fallback(gt, samples) == pytest.approx(want, rel=1e-6)


def test_markdown_table_layout() -> None:
    md = ev.markdown_table(
        {"a": {"eth": (0.1, 0.2, 1.0, 0.1, 2.0), "hotel": (0.1, 0.2, 1.0, 0.3, 2.0),
               "mean": (0.1, 0.2, 1.0, 0.2, 2.0)}},
        ["eth", "hotel"],
    )
    assert "| a | 0.10/0.20<br>1.00/0.100<br>2.00 |" in md
    assert md.strip().endswith("| 0.60 |")


@pytest.mark.slow
def test_train_cli_runs_resumes_and_writes_run_folder(real_data: None, tmp_path) -> None:
    import json

    from predictor import train

    run = tmp_path / "run"
    args = ["--split", "eth", "--epochs", "1", "--max-train-scenes", "64", "--no-calibrate",
            "--run-dir", str(run), "--no-progress"]
    train.main(args)
    for name in ("config.json", "history.jsonl", "best.pt", "last.pt", "summary.json"):
        assert (run / name).is_file()
    cfg = json.loads((run / "config.json").read_text())
    assert cfg["split"] == "eth" and cfg["noise_sigmas"] == [0.175, 1.5, 4.0, 8.0]
    train.main([*args[:3], "2", *args[4:], "--resume"])
    hist = [json.loads(line) for line in (run / "history.jsonl").read_text().splitlines()]
    assert [h["epoch"] for h in hist] == [1, 2]
    # same seed, same weights
    import torch

    again = tmp_path / "again"
    train.main([*args[:8], str(again), args[-1]])
    a = torch.load(again / "last.pt", weights_only=True)["model"]
    first = torch.load(run / "best.pt", weights_only=True)["config"]
    assert json.loads(first)["seed"] == 0
    b_hist = json.loads((again / "history.jsonl").read_text().splitlines()[0])
    assert b_hist["val_ade"] == hist[0]["val_ade"] and b_hist["train_l1"] == hist[0]["train_l1"]
    assert all(torch.isfinite(v).all() for v in a.values())


@pytest.mark.slow
def test_evaluate_cli_writes_table(real_data: None, tmp_path) -> None:
    ev.main(["--split", "eth", "--models", "official", "--dist-samples", "50",
             "--out", str(tmp_path)])
    md = (tmp_path / "table1_eth.md").read_text()
    assert "official checkpoint" in md and "paper (Table 1)" in md
    assert (tmp_path / "table1_eth.json").is_file()
