"""The full-history selection (:mod:`predictor.training.calibrate`, run with the robot by
``agents/tools/select_full_history.py``): the rule that picks bin 8's recentring and velocity
noise from the val forecasts and the MPC's training-window success, the per-setting table of
:func:`~predictor.training.calibrate.full_history_rows` and the meta it writes."""

from __future__ import annotations

import shutil

import numpy as np
import pytest

from predictor.inference import WEIGHTS_DIR, load_pretrained
from predictor.training.calibrate import (
    FULL_HISTORY_SELECTION_KEY,
    accurate_enough,
    choose_full_history,
    full_history_rows,
    full_history_setting,
    full_setting_of,
    write_full_history_setting,
)
from predictor.training.checkpoint import read_meta


def _row(w: float, k: float, ade: float, fde: float, amd: float, success: float | None) -> dict:
    return {"recentre_weight": w, "base": 0.0, "per_speed": k, "success": success,
            "bin8": {"ade": ade, "fde": fde, "amd": amd}}


BEFORE = (0.0, 0.0, 0.0)


def test_choice_is_the_lowest_amd_that_costs_no_accuracy_and_no_success() -> None:
    rows = [
        _row(0, 0, 0.30, 0.50, 1.00, 0.70),     # the file's own setting
        _row(1, 0.2, 0.29, 0.49, 0.40, 0.60),   # best AMD, but the MPC loses 0.10
        _row(1, 0.1, 0.31, 0.49, 0.50, 0.80),   # loses ADE
        _row(0, 0.2, 0.29, 0.51, 0.50, 0.80),   # loses FDE
        _row(0.5, 0.1, 0.29, 0.50, 0.70, None),  # MPC not run
        _row(0.5, 0.05, 0.30, 0.50, 0.80, 0.695),  # ties in accuracy, 0.005 less success
        _row(1, 0.05, 0.28, 0.48, 0.90, 0.75),
    ]
    best = choose_full_history(rows, BEFORE)
    assert (best["recentre_weight"], best["per_speed"]) == (0.5, 0.05)
    # without a tolerance the 0.005 loss rules it out
    best = choose_full_history(rows, BEFORE, tolerance=0.0)
    assert (best["recentre_weight"], best["per_speed"]) == (1, 0.05)


def test_the_own_setting_is_kept_when_nothing_is_better() -> None:
    rows = [_row(0, 0, 0.30, 0.50, 1.00, 0.70), _row(1, 0.1, 0.31, 0.50, 0.50, 0.90),
            _row(1, 0.2, 0.29, 0.49, 0.40, 0.50)]
    assert choose_full_history(rows, BEFORE) is rows[0]
    # ties in AMD go to the smaller ADE + FDE
    rows.append(_row(0.5, 0, 0.29, 0.50, 1.00, 0.70))
    assert choose_full_history(rows, BEFORE) is rows[-1]


def test_a_missing_own_setting_is_an_error() -> None:
    with pytest.raises(ValueError, match="own setting"):
        choose_full_history([_row(1, 0.1, 0.3, 0.5, 1.0, 0.7)], BEFORE)
    with pytest.raises(ValueError, match="own setting"):
        choose_full_history([_row(0, 0, 0.3, 0.5, 1.0, None)], BEFORE)


def test_rows_score_each_setting_and_leave_the_forecaster_as_it_was() -> None:
    """Each row equals the online evaluation of a forecaster set to that bin-8 setting by hand;
    the forecaster's own settings (objects included) come back, so its samples are unchanged."""
    from predictor.evaluation.online import evaluate_online, load_points

    fc = load_pretrained("univ")
    pts = load_points("univ", "val").every_nth_scene(400)  # a few scenes
    entry = (fc.recentre_weight, fc.velocity_noise)
    own = full_history_setting(WEIGHTS_DIR / "univ.pt")
    ref, rows = full_history_rows(fc, pts, [own, (1.0, 0.0, 0.2)], target_scenes=pts.num_scenes)
    assert fc.recentre_weight is entry[0] and fc.velocity_noise is entry[1]
    by_hand = load_pretrained("univ")
    by_hand.recentre_weight = by_hand.recentre_weight.copy()
    by_hand.velocity_noise = by_hand.velocity_noise.copy()
    by_hand.recentre_weight[-1], by_hand.velocity_noise[-1] = 1.0, (0.0, 0.2)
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
    assert after["recentre_weight"][:7] == before["recentre_weight"][:7]
    assert after["velocity_noise"][:7] == before["velocity_noise"][:7]
    assert after["observed_noise"] == before["observed_noise"] and after["note"] == 1
    fc = load_pretrained("hotel", path=dst)
    assert fc.recentre_weight[-1] == 0.5
    np.testing.assert_array_equal(fc.velocity_noise[-1], [0.0, 0.1])


def test_writing_needs_the_per_bin_lists(tmp_path) -> None:
    import json

    import torch

    ck = torch.load(WEIGHTS_DIR / "hotel.pt", map_location="cpu", weights_only=True)
    meta = json.loads(ck["meta"])
    del meta["recentre_weight"]
    ck["meta"] = json.dumps(meta)
    torch.save(ck, tmp_path / "hotel.pt")
    assert full_history_setting(tmp_path / "hotel.pt")[0] == 0.0
    with pytest.raises(ValueError, match="recentre_weight"):
        write_full_history_setting(tmp_path / "hotel.pt", (1.0, 0.0, 0.1))


SELECTED = {"eth": (1.0, 0.0, 0.1), "hotel": (1.0, 0.0, 0.15), "univ": (1.0, 0.0, 0.05),
            "zara1": (0.5, 0.0, 0.05)}


def test_shipped_files_carry_their_full_history_selection() -> None:
    """ETH, Hotel, Univ and Zara1 end with the full-history selection: the stored table's rule
    gives the stored choice, bin 8 is set to it, and bin 8 was as trained before (no
    recentring, no velocity noise). Zara2 ends with the full-history spread and has no table."""
    for split in ("eth", "hotel", "univ", "zara1", "zara2"):
        meta = read_meta(WEIGHTS_DIR / f"{split}.pt")
        table = meta.get(FULL_HISTORY_SELECTION_KEY)
        if split == "zara2":
            assert table is None
            continue
        assert tuple(table["before"]) == BEFORE and table["changed"]
        assert len(table["rows"]) == 15 and table["episodes"] == 300
        chosen = full_setting_of(choose_full_history(table["rows"], BEFORE, table["success_tolerance"]))
        assert chosen == tuple(table["chosen"]) == SELECTED[split]
        assert full_history_setting(WEIGHTS_DIR / f"{split}.pt") == chosen
        fc = load_pretrained(split)
        assert fc.recentre_weight[-1] == chosen[0] and fc.observed_noise[-1] == 1.0
        # the MPC ran on every point whose bin-8 ADE and FDE were no worse than as trained
        inc = next(r for r in table["rows"] if r["recentre_weight"] == r["per_speed"] == 0.0)
        for r in table["rows"]:
            assert (r["success"] is not None) == accurate_enough(r, inc)
