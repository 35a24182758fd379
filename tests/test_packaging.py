"""What a user installs: the package list, no machine paths in tracked files, and the built wheel
in a fresh venv outside the checkout."""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest
import tomllib

from crowdenv.ids import ENV_IDS

ROOT = Path(__file__).resolve().parents[1]
# an absolute path of a build machine (pieces joined so that this file does not match itself)
_TOPS = "|".join(["tmp", "work", "root", "home", "Users"])
MACHINE_PATH = re.compile(r"(^|[^A-Za-z0-9_.~])/(" + _TOPS + r")/[A-Za-z0-9_.-]")


def _tracked_files() -> list[Path]:
    out = subprocess.run(["git", "ls-files", "-z"], cwd=ROOT, capture_output=True, check=True)
    return [ROOT / name for name in out.stdout.decode().split("\0") if name]


def test_no_machine_path_in_tracked_files() -> None:
    hits = []
    for path in _tracked_files():
        if not path.is_file():
            continue
        data = path.read_bytes()
        if b"\0" in data[:4096]:  # binary (weights, zipped policies)
            continue
        for lineno, line in enumerate(data.decode("utf-8", "replace").splitlines(), start=1):
            if MACHINE_PATH.search(line):
                hits.append(f"{path.relative_to(ROOT)}:{lineno}: {line.strip()[:100]}")
    assert not hits, "absolute machine paths in tracked files:\n" + "\n".join(hits)


def test_every_package_folder_is_in_the_wheel_list() -> None:
    config = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]
    listed = set(config["packages"])
    mapped = {ROOT / d: name for name, d in config.get("package-dir", {}).items()}
    found = set()
    for init in ROOT.glob("**/__init__.py"):
        folder = init.parent
        if any(part.startswith(".") or part in ("tests", "build") for part in folder.relative_to(ROOT).parts):
            continue
        found.add(mapped.get(folder, ".".join(folder.relative_to(ROOT).parts)))
    assert found == listed, f"missing from pyproject: {found - listed}; stale: {listed - found}"


SMOKE = """
import gymnasium as gym
import crowdenv
for env_id in crowdenv.ENV_IDS:
    env = gym.make(env_id)
    obs, info = env.reset(seed=0)
    for _ in range(20):
        obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
        if terminated or truncated:
            obs, info = env.reset()
    assert env.observation_space.contains(obs), env_id
    assert env.unwrapped.forecaster.name.startswith("ours-"), env_id
    print(env_id, "ok")
import agents, crowdenv.scenarios, predictor
for module in (crowdenv, agents, predictor, crowdenv.scenarios):
    assert "site-packages" in module.__file__, module.__file__
"""


@pytest.mark.slow
@pytest.mark.usefixtures("real_data")
def test_wheel_installs_and_runs_outside_the_checkout(tmp_path: Path) -> None:
    """Build the wheel, install it (torch pinned first) into a fresh venv in a temporary folder,
    and there make every env with its default forecaster and run 20 steps."""
    wheels = tmp_path / "wheels"
    subprocess.run(
        [sys.executable, "-m", "pip", "wheel", "-q", "--no-deps", "--no-build-isolation",
         "-w", str(wheels), str(ROOT)],
        check=True, cwd=tmp_path, timeout=300,
    )
    (wheel,) = wheels.glob("crowdenv-*.whl")
    venv = tmp_path / "venv"
    subprocess.run([sys.executable, "-m", "venv", str(venv)], check=True, timeout=120)
    py = str(venv / "bin" / "python")
    pip = [py, "-m", "pip", "install", "-q", "--disable-pip-version-check"]
    subprocess.run([*pip, "torch==2.13.0"], check=True, timeout=600)
    subprocess.run([*pip, str(wheel)], check=True, timeout=600)
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV")}
    if "CROWDNAV_DATA_DIR" in env:  # the smoke run works in another folder
        env["CROWDNAV_DATA_DIR"] = str(Path(env["CROWDNAV_DATA_DIR"]).resolve())
    run = subprocess.run([py, "-c", SMOKE], cwd=tmp_path, env=env, capture_output=True, text=True,
                         timeout=600)
    assert run.returncode == 0, run.stderr[-3000:]
    assert run.stdout.count(" ok") == len(ENV_IDS)
    helps = subprocess.run([py, "-m", "agents.train_ppo", "--help"], cwd=tmp_path, env=env,
                           capture_output=True, text=True, timeout=300)
    assert helps.returncode == 0 and "--timesteps" in helps.stdout, helps.stderr[-2000:]
