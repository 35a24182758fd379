"""A relative ``$CROWDNAV_DATA_DIR`` means the folder it named where it was given, in every subprocess."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from crowdenv.data import data_path

pytestmark = pytest.mark.usefixtures("real_data")

CHILD = "from crowdenv.data import data_path; print(data_path('eth_ucy/raw/biwi_eth.txt', download=False))"
PARENT = f"""
import subprocess, sys
import crowdenv.data  # resolves the folder variables once
out = subprocess.run([sys.executable, "-c", {CHILD!r}], cwd={{elsewhere!r}}, capture_output=True, text=True)
sys.stdout.write(out.stdout); sys.stderr.write(out.stderr); sys.exit(out.returncode)
"""


def test_relative_data_dir_holds_in_a_subprocess_with_another_working_directory(tmp_path: Path) -> None:
    real = data_path("eth_ucy/raw/biwi_eth.txt", download=False).resolve()
    root = real.parents[2]  # <data dir>/eth_ucy/raw/biwi_eth.txt
    given_in = tmp_path / "given_in"
    elsewhere = tmp_path / "a" / "b" / "elsewhere"  # another depth: the relative path misses there
    given_in.mkdir()
    elsewhere.mkdir(parents=True)
    env = {**os.environ, "CROWDNAV_DATA_DIR": os.path.relpath(root, given_in)}
    proc = subprocess.run([sys.executable, "-c", PARENT.format(elsewhere=str(elsewhere))], cwd=given_in,
                          env=env, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert Path(proc.stdout.strip()).resolve() == real
