"""Stage 10 (``agents/select_full_history.py``): the rule that picks the full-history (bin 8)
recentring and drift from the val forecasts and the MPC's training-window success, the
per-setting table of ``predictor.full_spread.full_history_rows`` and the meta it writes."""

from __future__ import annotations

import shutil

import numpy as np
import pytest

from agents.select_full_history import accurate_enough, choose, point_name, setting_of
from predictor.checkpoint import read_meta
from predictor.full_spread import (
    full_history_rows,
    full_history_setting,
    write_full_history_setting,
)
from predictor.inference import load_pretrained
from predictor.train import WEIGHTS_DIR


def _row(w: float, k: float, ade: float, fde: float, amd: float, success: float | None) -> dict:
    return {"anchor": w, "base": 0.0, "per_speed": k, "success": success,
            "bin8": {"ade": ade, "fde": fde, "amd": amd}}


INCUMBENT = (0.0, 0.0, 0.0)


def test_choice_is_the_lowest_amd_that_costs_no_accuracy_and_no_success() -> None:
    rows = [
        _row(0, 0, 0.30, 0.50, 1.00, 0.70),     # the incumbent
        _row(1, 0.2, 0.29, 0.49, 0.40, 0.60),   # best AMD, but the MPC loses 0.10
        _row(1, 0.1, 0.31, 0.49, 0.50, 0.80),   # loses ADE
        _row(0, 0.2, 0.29, 0.51, 0.50, 0.80),   # loses FDE
        _row(0.5, 0.1, 0.29, 0.50, 0.70, None),  # MPC not run
        _row(0.5, 0.05, 0.30, 0.50, 0.80, 0.695),  # ties in accuracy, 0.005 less success
        _row(1, 0.05, 0.28, 0.48, 0.90, 0.75),
    ]
    best = choose(rows, INCUMBENT)
    assert (best["anchor"], best["per_speed"]) == (0.5, 0.05)
    # without a tolerance the 0.005 loss rules it out
    best = choose(rows, INCUMBENT, tolerance=0.0)
    assert (best["anchor"], best["per_speed"]) == (1, 0.05)


def test_the_incumbent_is_kept_when_nothing_is_better() -> None:
    rows = [_row(0, 0, 0.30, 0.50, 1.00, 0.70), _row(1, 0.1, 0.31, 0.50, 0.50, 0.90),
            _row(1, 0.2, 0.29, 0.49, 0.40, 0.50)]
    assert choose(rows, INCUMBENT) is rows[0]
    # ties in AMD go to the smaller ADE + FDE
    rows.append(_row(0.5, 0, 0.29, 0.50, 1.00, 0.70))
    assert choose(rows, INCUMBENT) is rows[-1]


def test_a_missing_incumbent_is_an_error() -> None:
    with pytest.raises(ValueError, match="incumbent"):
        choose([_row(1, 0.1, 0.3, 0.5, 1.0, 0.7)], INCUMBENT)
    with pytest.raises(ValueError, match="incumbent"):
        choose([_row(0, 0, 0.3, 0.5, 1.0, None)], INCUMBENT)


def test_point_names() -> None:
    assert point_name((1.0, 0.0, 0.15)) == "w1_b0_k0.15"


def test_rows_score_each_setting_and_leave_the_forecaster_as_it_was() -> None:
    """Each row equals the online evaluation of a forecaster set to that bin-8 setting by hand;
    the forecaster's own settings (objects included) come back, so its samples are unchanged."""
    from predictor.online import evaluate_online, load_points

    fc = load_pretrained("univ")
    pts = load_points("univ", "val").every_nth_scene(400)  # a few scenes
    entry = (fc.observed_anchor, fc.observed_drift)
    own = full_history_setting(WEIGHTS_DIR / "univ.pt")
    ref, rows = full_history_rows(fc, pts, [own, (1.0, 0.0, 0.2)], target_scenes=pts.num_scenes)
    assert fc.observed_anchor is entry[0] and fc.observed_drift is entry[1]
    by_hand = load_pretrained("univ")
    by_hand.observed_anchor = by_hand.observed_anchor.copy()
    by_hand.observed_drift = by_hand.observed_drift.copy()
    by_hand.observed_anchor[-1], by_hand.observed_drift[-1] = 1.0, (0.0, 0.2)
    r = evaluate_online(pts, by_hand.predict)
    assert rows[1]["bin8"]["amd"] == pytest.approx(r["8"]["amd"])
    assert rows[1]["ratio_fde"] == pytest.approx(r["8"]["fde"] / ref["bin8"]["fde"])
    plain = evaluate_online(pts, fc.predict)
    assert rows[0]["bin8"]["ade"] == pytest.approx(plain["8"]["ade"])
    # a wider full-history cloud (own: 0.05 x speed): lower AMD, bins 1..7 untouched
    assert rows[1]["bin8"]["amd"] < rows[0]["bin8"]["amd"]
    short = [b for b in "1234567" if plain[b]["count"] > 0]
    assert short
    for b in short:
        assert r[b]["ade"] == pytest.approx(plain[b]["ade"])


def test_writing_a_setting_changes_bin_8_only(tmp_path) -> None:
    src = WEIGHTS_DIR / "hotel.pt"
    dst = tmp_path / "hotel.pt"
    shutil.copy(src, dst)
    write_full_history_setting(dst, (0.5, 0.0, 0.1), {"note": 1})
    before, after = read_meta(src), read_meta(dst)
    assert full_history_setting(dst) == (0.5, 0.0, 0.1)
    assert after["observed_anchor"][:7] == before["observed_anchor"][:7]
    assert after["observed_drift"][:7] == before["observed_drift"][:7]
    assert after["observed_noise"] == before["observed_noise"] and after["note"] == 1
    fc = load_pretrained("hotel", path=dst)
    assert fc.observed_anchor[-1] == 0.5
    np.testing.assert_array_equal(fc.observed_drift[-1], [0.0, 0.1])


def test_writing_needs_the_per_bin_lists(tmp_path) -> None:
    import json

    import torch

    ck = torch.load(WEIGHTS_DIR / "hotel.pt", map_location="cpu", weights_only=True)
    meta = json.loads(ck["meta"])
    del meta["observed_anchor"]
    ck["meta"] = json.dumps(meta)
    torch.save(ck, tmp_path / "hotel.pt")
    assert full_history_setting(tmp_path / "hotel.pt")[0] == 0.0
    with pytest.raises(ValueError, match="observed_anchor"):
        write_full_history_setting(tmp_path / "hotel.pt", (1.0, 0.0, 0.1))


STAGE_10 = {"eth": (1.0, 0.0, 0.1), "hotel": (1.0, 0.0, 0.15), "univ": (1.0, 0.0, 0.05),
            "zara1": (0.5, 0.0, 0.05)}


def test_shipped_files_carry_their_stage_10_choice() -> None:
    """ETH, Hotel, Univ and Zara1 carry stage 10 (predictor/weights/README.md, "Stage 10"):
    the stored table's rule gives the stored choice, bin 8 is set to it, and the incumbent was
    bin 8 as trained (no recentring, no drift). Zara2 keeps stage 9 and has no stage-10 table."""
    from predictor.full_spread import FULL_HISTORY_SELECTION_KEY

    for split in ("eth", "hotel", "univ", "zara1", "zara2"):
        meta = read_meta(WEIGHTS_DIR / f"{split}.pt")
        table = meta.get(FULL_HISTORY_SELECTION_KEY)
        if split == "zara2":
            assert table is None
            continue
        assert tuple(table["incumbent"]) == INCUMBENT and table["changed"]
        assert len(table["rows"]) == 15 and table["episodes"] == 300
        chosen = setting_of(choose(table["rows"], INCUMBENT, table["success_tolerance"]))
        assert chosen == tuple(table["chosen"]) == STAGE_10[split]
        assert full_history_setting(WEIGHTS_DIR / f"{split}.pt") == chosen
        fc = load_pretrained(split)
        assert fc.observed_anchor[-1] == chosen[0] and fc.observed_noise[-1] == 1.0
        # the MPC ran on every point whose bin-8 ADE and FDE were no worse than as trained
        inc = next(r for r in table["rows"] if r["anchor"] == r["per_speed"] == 0.0)
        for r in table["rows"]:
            assert (r["success"] is not None) == accurate_enough(r, inc)


def test_the_command_runs_the_mpc_on_the_accurate_points_and_writes_its_choice(
        tmp_path, monkeypatch) -> None:
    """``main`` with the forecast table and the episodes stubbed: the MPC runs only the
    incumbent and the accuracy-admissible points (each with its own weights file), the choice
    follows the rule, and ``--write`` stores it with the table in the weights file's meta."""
    from agents import select_full_history
    from agents.stats import RATE_KEYS
    from agents.tools import tune_mpc
    from predictor import full_spread
    from predictor.full_spread import FULL_HISTORY_SELECTION_KEY

    src = tmp_path / "hotel.pt"
    shutil.copy(WEIGHTS_DIR / "hotel.pt", src)
    write_full_history_setting(src, INCUMBENT)
    amd = {(1.0, 0.0, 0.1): 0.5, (0.5, 0.0, 0.05): 0.7}  # the rest: 1.0

    def rows(fc, points, settings, **kwargs):
        assert settings[0] == INCUMBENT and len(settings) == 15
        out = []
        for w, base, k in settings:
            worse = (w, base, k) == (1.0, 0.0, 0.2)  # loses accuracy, best AMD
            out.append({"anchor": w, "base": base, "per_speed": k,
                        "bin8": {"ade": 0.31 if worse else 0.30, "fde": 0.5,
                                 "amd": 0.1 if worse else amd.get((w, base, k), 1.0)}})
        return {"bin8": {"ade": 0.4, "fde": 0.7, "amd": 0.5}}, out

    ran = []

    def episodes(specs, scene, params, seed, n, use_ray=False):
        ran.extend(specs)
        for spec in specs:  # every point's file exists and carries its setting
            assert (tmp_path / "out" / "hotel" / "points").as_posix() in spec
        success = [0.9 if s.endswith("w1_b0_k0.1") else 0.8 for s in specs]
        return [[{**{key: 0.0 for key in RATE_KEYS}, "success": float(i < v * n)}
                 for i in range(n)] for v in success]

    monkeypatch.setattr(full_spread, "full_history_rows", rows)
    monkeypatch.setattr(tune_mpc, "outcomes", episodes)
    result = select_full_history.main(["--split", "hotel", "--weights", str(src), "--episodes",
                                       "10", "--out", str(tmp_path / "out"), "--write"])
    assert len(ran) == 14  # all but the inaccurate point
    assert result["chosen"] == [1.0, 0.0, 0.1] and result["changed"]
    assert full_history_setting(src) == (1.0, 0.0, 0.1)
    table = read_meta(src)[FULL_HISTORY_SELECTION_KEY]
    assert table["chosen"] == [1.0, 0.0, 0.1] and table["episodes"] == 10
    assert (tmp_path / "out" / "hotel" / "selection.json").is_file()
