"""Evaluation: the official ETH checkpoint reproduces the paper's best-of-20 ADE/FDE, the loss
behaves, and the fallback metrics are right."""

from __future__ import annotations

import pytest
import torch

from predictor.evaluation import table1 as ev
from predictor.training.losses import social_loss


def test_official_eth_checkpoint_matches_paper(real_data: None) -> None:
    from predictor.inference import load_official
    from predictor.windows import load_scenes

    torch.set_num_threads(1)
    model = load_official("eth").model
    r = ev.evaluate_model(model, load_scenes("eth", "test"), with_distribution=False)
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


def test_each_model_gets_its_own_published_row() -> None:
    from predictor.evaluation.paper import SOCIAL_IMPLICIT_TABLE1, SOCIAL_STGCNN_TABLE1, paper_rows

    stgcnn, implicit = SOCIAL_STGCNN_TABLE1.label, SOCIAL_IMPLICIT_TABLE1.label
    splits = ["eth", "hotel", "univ", "zara1", "zara2"]
    rows = paper_rows(["social_stgcnn"], splits)
    assert list(rows) == [stgcnn]
    assert rows[stgcnn]["eth"] == (0.64, 1.11, 3.73, 0.094, 6.83)
    assert rows[stgcnn]["mean"] == (0.44, 0.75, 2.39, 0.104, 3.32)  # the paper's own mean
    # the import path the entry point names finds the same row
    assert list(paper_rows(["predictor.social_stgcnn:load_social_stgcnn"], ["eth"])) == [stgcnn]
    assert list(paper_rows(["ours", "official", "social_stgcnn"], ["eth"])) == [implicit, stgcnn]
    assert paper_rows(["some_module:make"], splits) == {}  # an unknown plug-in: no published row
    two = paper_rows(["official"], ["hotel", "zara1"])[implicit]
    assert two["mean"] == pytest.approx((0.225, 0.43, 1.15, 0.244, 0.915))
    assert list(paper_rows(["official"], ["sdd"])) == ["paper (Table 2): Social-Implicit"]
    assert paper_rows(["social_stgcnn"], ["sdd"]) == {}


def test_the_table_prints_the_s_stgcnn_row_beside_it(
    real_data: None, tmp_path, capsys: pytest.CaptureFixture[str]  # noqa: ANN001
) -> None:
    """``--forecaster social_stgcnn`` prints the paper's S-STGCNN row, not Social-Implicit's."""
    from predictor.evaluate import main

    main(["--forecaster", "social_stgcnn", "--split", "hotel", "--bon-samples", "2",
          "--dist-samples", "0", "--out", str(tmp_path)])
    out = capsys.readouterr().out
    assert "| paper (Table 1): S-STGCNN | 0.49/0.85<br>1.67/0.297<br>1.56 | 0.98 |" in out
    assert "Social-Implicit" not in out


def _run(seed: int, ade: float) -> dict:
    row = {"ade": ade, "fde": 2 * ade, "amd": 1.0, "amv": 0.1, "kde": 2.0, "agents": 7}
    return {"seed": seed, "bon_samples": 20, "dist_samples": 1000, "metrics": "predictor.metrics",
            "results": {"social_stgcnn": {"eth": row, "hotel": {**row, "ade": ade + 1}}}}


def test_the_seed_spread_pools_runs_into_mean_and_sd() -> None:
    from predictor.evaluation.seed_spread import markdown, pool

    pooled = pool([_run(0, 0.5), _run(1, 0.7), _run(2, 0.9)], "social_stgcnn")
    assert pooled["seeds"] == [0, 1, 2] and pooled["splits"] == ["eth", "hotel"]
    assert pooled["cells"]["eth"]["ade"]["mean"] == pytest.approx(0.7)
    assert pooled["cells"]["eth"]["ade"]["sd"] == pytest.approx(0.2)  # the sample sd (ddof 1)
    assert pooled["cells"]["mean"]["ade"]["values"] == pytest.approx([1.0, 1.2, 1.4])
    assert pooled["cells"]["eth"]["amd"]["sd"] == 0.0
    assert list(pooled["paper"]) == ["paper (Table 1): S-STGCNN"]
    table = markdown(pooled)
    assert "| ETH | 0.700 ± 0.200 / 1.400 ± 0.400 | 0.64/1.11 | 1.000 ± 0.000 / 0.100 ± 0.000 |" in table
    assert "| mean | 1.200 ± 0.200 " in table  # the paper's mean of these two splits beside it
    with pytest.raises(ValueError, match="seeds repeat"):
        pool([_run(0, 0.5), _run(0, 0.7)], "social_stgcnn")
    with pytest.raises(ValueError, match="2 or more"):
        pool([_run(0, 0.5)], "social_stgcnn")
    with pytest.raises(ValueError, match="'kalman' is not in a run"):
        pool([_run(0, 0.5), _run(1, 0.7)], "kalman")


def test_the_committed_social_stgcnn_table_is_the_committed_runs() -> None:
    """docs/forecaster.md's Social-STGCNN table is what docs/results/table1_social_stgcnn.json
    gives (regenerate: the command in predictor/evaluation/seed_spread.py)."""
    from pathlib import Path

    from predictor.evaluation.seed_spread import main

    root = Path(__file__).resolve().parents[1]
    assert main([str(root / "docs" / "results" / "table1_social_stgcnn.json"), "--from-pooled",
                 "--model", "social_stgcnn", "--doc", str(root / "docs" / "forecaster.md"),
                 "--check"]) == 0
