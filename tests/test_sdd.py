"""The Stanford Drone Dataset split: its files parse on their 12-frame grid, ETH/UCY files stay
on the 10-frame grid, and ``--split sdd`` prints the official checkpoint beside the paper's
Table 2."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from crowdenv.data import (
    EVAL_SPLITS,
    FRAME_STEP,
    SDD_FRAME_STEP,
    SDD_SPLIT,
    SPLITS,
    DataFormatError,
    frame_step_of,
    read_trajectories,
    split_files,
)


def test_frame_steps_per_split() -> None:
    assert (FRAME_STEP, SDD_FRAME_STEP) == (10, 12)
    assert [frame_step_of(s) for s in SPLITS] == [FRAME_STEP] * 5
    assert frame_step_of(SDD_SPLIT) == SDD_FRAME_STEP
    assert SDD_SPLIT not in SPLITS and EVAL_SPLITS == (*SPLITS, SDD_SPLIT)
    with pytest.raises(ValueError, match="unknown split 'nope'"):
        frame_step_of("nope")
    with pytest.raises(ValueError, match="unknown split 'nope'"):
        split_files("nope", "test")


def test_sdd_files_parse_on_the_12_frame_grid(real_data: None) -> None:
    for part in ("train", "val", "test"):
        files = split_files(SDD_SPLIT, part)
        assert files and all(f.parent.name == part and f.parent.parent.name == "sdd" for f in files)
    for f in split_files(SDD_SPLIT, "test"):
        rec = read_trajectories(f, frame_step=SDD_FRAME_STEP)
        assert len(rec.steps) > 0 and np.all(np.isfinite(rec.xy))
    with pytest.raises(DataFormatError, match="is not a multiple of 10") as info:
        read_trajectories(split_files(SDD_SPLIT, "test")[0])
    assert info.value.line is not None


def test_eth_ucy_file_off_the_10_frame_grid_names_file_and_line(tmp_path: Path) -> None:
    path = tmp_path / "scene.txt"
    path.write_text("0\t1\t1.0\t2.0\n10\t1\t1.5\t2.5\n24\t1\t2.0\t3.0\n")
    with pytest.raises(DataFormatError, match="frame id 24 is not a multiple of 10") as info:
        read_trajectories(path)
    assert f"{path}:3:" in str(info.value)
    path.write_text("0\t1\t1.0\t2.0\n12\t1\t1.5\t2.5\n30\t1\t2.0\t3.0\n")
    with pytest.raises(DataFormatError, match="frame id 30 is not a multiple of 12") as info:
        read_trajectories(path, frame_step=SDD_FRAME_STEP)
    assert f"{path}:3:" in str(info.value)
    with pytest.raises(ValueError, match="frame_step must be a positive integer"):
        read_trajectories(path, frame_step=0)


def test_split_sdd_prints_official_and_paper_rows(
    real_data: None, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from predictor.evaluate import main

    main(["--split", "sdd", "--scene-stride", "400", "--out", str(tmp_path)])
    out = capsys.readouterr().out
    assert "| official checkpoint | " in out
    assert "| paper (Table 2): Social-Implicit | 0.47/0.89<br>2.83/0.077<br>3.89 | 1.45 |" in out
    assert "ours" not in out.split("metrics:")[1].split("Cells:")[0]
    row = json.loads((tmp_path / "table1_sdd.json").read_text())["results"]["official"][SDD_SPLIT]
    assert row["agents"] == 738 and row["test_scenes"] == 292
    # best-of-20 ADE/FDE use every test scene: the paper's 0.47/0.89 within the sampling noise
    assert abs(row["ade"] - 0.47) <= 0.02 and abs(row["fde"] - 0.89) <= 0.03, row


@pytest.mark.parametrize(
    "argv, message",
    [
        (["--split", "sdd", "--models", "ours"], "evaluates the authors' checkpoint only"),
        (["--split", "sdd", "--models", "official,ours"], "evaluates the authors' checkpoint only"),
        (["--split", "eth,sdd"], "on its own and with --protocol table1 only"),
        (["--split", "sdd", "--protocol", "online"], "on its own and with --protocol table1 only"),
        (["--split", "mars"], "unknown split 'mars'"),
    ],
)
def test_split_sdd_refuses_what_does_not_exist(argv: list[str], message: str, tmp_path: Path) -> None:
    from predictor.evaluate import main

    with pytest.raises(SystemExit, match=message):
        main([*argv, "--out", str(tmp_path)])
