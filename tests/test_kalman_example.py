"""The example forecaster package in examples/kalman_forecaster: its filter, its noise fit, and
its installation into a fresh venv, where the entry point finds it."""

from __future__ import annotations

import json
import os
import shutil
import site
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
EXAMPLE = ROOT / "examples" / "kalman_forecaster"
DT = 0.4  # [s] the forecaster's step


@pytest.fixture
def kalman(monkeypatch: pytest.MonkeyPatch):  # noqa: ANN201
    """The example's module, imported from its source folder (not installed)."""
    monkeypatch.syspath_prepend(str(EXAMPLE / "src"))
    monkeypatch.delitem(sys.modules, "kalman_forecaster", raising=False)
    import kalman_forecaster

    return kalman_forecaster


def _line(n: int, velocity: tuple[float, float]) -> np.ndarray:
    """n straight histories (n, 8, 2) [m] at ``velocity`` [m/s], each from another start."""
    start = np.arange(n, dtype=float)[:, None] * np.array([1.0, -2.0])
    return start[:, None, :] + np.arange(8)[None, :, None] * DT * np.array(velocity)


def _simulate(q: float, r: float, tracks: int, length: int, rng: np.random.Generator) -> list[np.ndarray]:
    """Constant-velocity tracks (length, 2) [m] with white acceleration q [m^2/s^3] and
    measurement noise r [m^2], simulated exactly on the 0.4 s grid."""
    f = np.array([[1.0, DT], [0.0, 1.0]])
    chol = np.linalg.cholesky(q * np.array([[DT**3 / 3, DT**2 / 2], [DT**2 / 2, DT]]))
    state = np.stack([rng.uniform(-5, 5, (tracks, 2)), rng.normal(0, 1.0, (tracks, 2))], axis=-1)
    out = np.empty((tracks, length, 2))
    for k in range(length):
        out[:, k] = state[..., 0] + np.sqrt(r) * rng.standard_normal((tracks, 2))
        state = state @ f.T + rng.standard_normal((tracks, 2, 2)) @ chol.T
    return list(out)


def test_a_straight_line_is_predicted_straight_at_its_speed(kalman) -> None:  # noqa: ANN001
    forecaster = kalman.KalmanForecaster(q=0.03, r=1e-4)
    histories = _line(4, (1.2, -0.5))
    samples = forecaster.predict(histories, 2000, np.random.default_rng(0))
    assert samples.shape == (4, 12, 2000, 2) and samples.dtype == np.float32
    expected = histories[:, -1, None, :] + (np.arange(1, 13) * DT)[None, :, None] * np.array([1.2, -0.5])
    # the sample mean follows the line; its error is the sampling noise (spread / sqrt(2000))
    np.testing.assert_allclose(samples.mean(axis=2), expected, atol=0.1)


def test_a_single_frame_pedestrian_stands_and_short_histories_use_only_their_frames(kalman) -> None:  # noqa: ANN001
    forecaster = kalman.KalmanForecaster(q=0.03, r=1e-4)
    histories = _line(2, (1.0, 0.0))
    histories[:, :4] = 99.0  # padding garbage before the last 4 frames: must be ignored
    samples = forecaster.predict(histories, 2000, np.random.default_rng(1), observed=np.array([4, 1]))
    mean = samples.mean(axis=2)
    np.testing.assert_allclose(mean[0, -1], histories[0, -1] + [12 * DT, 0.0], atol=0.15)
    np.testing.assert_allclose(mean[1], np.broadcast_to(histories[1, -1], (12, 2)), atol=0.15)
    # a pedestrian seen once is far less certain than one seen 4 frames
    assert samples[1, -1].std(axis=0).min() > 2 * samples[0, -1].std(axis=0).max()


def test_the_spread_grows_with_the_horizon(kalman) -> None:  # noqa: ANN001
    forecaster = kalman.KalmanForecaster(q=0.03, r=1e-4)
    samples = forecaster.predict(_line(3, (0.8, 0.3)), 500, np.random.default_rng(2))
    spread = samples.std(axis=2).mean(axis=(0, 2))  # (12,)
    assert np.all(np.diff(spread) > 0), spread


def test_samples_are_coherent_tracks(kalman) -> None:  # noqa: ANN001
    """A sample far ahead at 2.4 s stays ahead at 4.8 s: the steps are correlated."""
    samples = kalman.KalmanForecaster(q=0.03, r=1e-4).predict(_line(1, (1.0, 0.0)), 2000,
                                                               np.random.default_rng(3))
    x = samples[0, :, :, 0]
    assert np.corrcoef(x[5], x[11])[0, 1] > 0.8


def test_seeded_determinism(kalman) -> None:  # noqa: ANN001
    forecaster = kalman.KalmanForecaster(q=0.03, r=1e-4)
    histories = _line(5, (0.5, 0.5))
    observed = np.array([8, 3, 1, 2, 8])
    a = forecaster.predict(histories, 7, np.random.default_rng(42), observed)
    b = forecaster.predict(histories, 7, np.random.default_rng(42), observed)
    c = forecaster.predict(histories, 7, np.random.default_rng(43), observed)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)
    assert forecaster.predict(histories[:0], 7, np.random.default_rng(0)).shape == (0, 12, 7, 2)


@pytest.mark.parametrize(
    ("call", "message"),
    [
        (lambda f, rng: f.predict(np.zeros((2, 7, 2)), 3, rng), "histories must have shape"),
        (lambda f, rng: f.predict(np.full((2, 8, 2), np.nan), 3, rng), "finite"),
        (lambda f, rng: f.predict(np.zeros((2, 8, 2)), 0, rng), "num_samples"),
        (lambda f, rng: f.predict(np.zeros((2, 8, 2)), 3, 0), "numpy.random.Generator"),
        (lambda f, rng: f.predict(np.zeros((2, 8, 2)), 3, rng, np.array([8])), "observed must be"),
        (lambda f, rng: f.predict(np.zeros((2, 8, 2)), 3, rng, np.array([0, 8])), "1..8"),
    ],
)
def test_bad_inputs_are_clear_errors(kalman, call, message: str) -> None:  # noqa: ANN001
    with pytest.raises(ValueError, match=message):
        call(kalman.KalmanForecaster(q=0.03, r=1e-4), np.random.default_rng(0))


def test_bad_factory_arguments_are_clear_errors(kalman) -> None:  # noqa: ANN001
    with pytest.raises(ValueError, match="unknown split"):
        kalman.make_forecaster(split="mars", q=1.0, r=1.0)
    with pytest.raises(ValueError, match="unknown keys"):
        kalman.make_forecaster(split="eth", q=1.0, r=1.0, sigma=2.0)
    with pytest.raises(ValueError, match="r must be"):
        kalman.make_forecaster(split="eth", q=1.0, r=-1.0)
    fixed = kalman.make_forecaster(split="hotel", q=0.5, r=0.02)
    assert (fixed.q, fixed.r) == (0.5, 0.02)


@pytest.mark.parametrize(("q", "r"), [(0.05, 0.01), (0.3, 0.002)])
def test_the_fit_recovers_known_noises(kalman, q: float, r: float) -> None:  # noqa: ANN001
    tracks = _simulate(q, r, tracks=400, length=30, rng=np.random.default_rng(7))
    fit = kalman.fit_noise(tracks)
    assert fit.innovations == 400 * 2 * 28
    assert fit.q == pytest.approx(q, rel=0.1)
    assert fit.r == pytest.approx(r, rel=0.1)


def test_the_fit_refuses_unusable_tracks(kalman) -> None:  # noqa: ANN001
    with pytest.raises(ValueError, match="3 or more"):
        kalman.fit_noise([np.zeros((2, 2))])
    with pytest.raises(ValueError, match="track 0"):
        kalman.fit_noise([np.full((5, 2), np.inf)])


@pytest.mark.usefixtures("real_data")
def test_the_fit_on_the_eth_training_data(kalman) -> None:  # noqa: ANN001
    fit = kalman.fit_split("eth")
    assert fit is kalman.fit_split("eth")  # cached
    for value in (fit.q, fit.r, fit.v0):
        assert np.isfinite(value) and value > 0
    assert fit.innovations > 10_000
    forecaster = kalman.make_forecaster(split="eth")
    assert (forecaster.q, forecaster.r) == (fit.q, fit.r)
    samples = forecaster.predict(_line(2, (1.0, 0.0)), 20, np.random.default_rng(0), np.array([8, 2]))
    assert samples.shape == (2, 12, 20, 2) and np.isfinite(samples).all()


CHECK_ENTRY_POINT = """
import importlib.metadata, sys, numpy as np
(point,) = [p for p in importlib.metadata.entry_points(group="crowdenv.forecasters") if p.name == "kalman"]
assert point.value == "kalman_forecaster:make_forecaster", point.value
where = str(point.dist.locate_file(""))
assert where.startswith(sys.prefix), where  # the fresh venv's copy, not a source folder
forecaster = point.load()(split="eth")
histories = np.cumsum(np.full((3, 8, 2), 0.4), axis=1)
samples = forecaster.predict(histories, 5, np.random.default_rng(0), observed=np.array([8, 2, 1]))
assert samples.shape == (3, 12, 5, 2) and samples.dtype == np.float32 and np.isfinite(samples).all()
import kalman_forecaster
assert kalman_forecaster.__file__.startswith(sys.prefix), kalman_forecaster.__file__
print("kalman ok", forecaster)
"""

CHECK_GYM_MAKE = """
import gymnasium as gym, numpy as np, crowdenv
env = gym.make("CrowdNav-ETH-v0", predictor={"type": "kalman", "q": 0.04, "r": 1e-4})
assert env.unwrapped.cfg.predictor.options == {"q": 0.04, "r": 1e-4}, env.unwrapped.cfg.predictor
obs, _ = env.reset(seed=0, options={"window": "eval"})
for _ in range(5):
    obs, *_ = env.step(np.zeros(2, dtype=np.float32))
assert env.observation_space.contains(obs)
assert np.isfinite(obs["predictions"]).all() and np.abs(obs["predictions"]).max() > 0
print("gym.make ok")
"""


@dataclass(frozen=True)
class FreshVenv:
    """A venv holding only the example package, installed from a copy of its folder; it sees
    this environment's packages (crowdenv, numpy, pip, setuptools) through a .pth file."""

    python: str
    folder: Path

    def run(self, args: list[str], timeout: float = 300) -> subprocess.CompletedProcess:
        """``python <args>`` in the venv, in its own folder, with no PYTHONPATH: the example is
        reachable only as the installed package."""
        env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV")}
        if "CROWDNAV_DATA_DIR" in env:  # the command runs in another folder
            env["CROWDNAV_DATA_DIR"] = str(Path(env["CROWDNAV_DATA_DIR"]).resolve())
        proc = subprocess.run([self.python, *args], cwd=self.folder, env=env, capture_output=True,
                              text=True, timeout=timeout)
        assert proc.returncode == 0, f"{args}\n{proc.stdout[-2000:]}\n{proc.stderr[-3000:]}"
        return proc


@pytest.fixture(scope="module")
def fresh_venv(tmp_path_factory: pytest.TempPathFactory) -> FreshVenv:
    """Install a copy of the example (no build files left in the checkout) into a fresh venv."""
    folder = tmp_path_factory.mktemp("kalman_venv")
    source = folder / "kalman_forecaster"
    shutil.copytree(EXAMPLE, source, ignore=shutil.ignore_patterns("build", "*.egg-info", "__pycache__"))
    venv = folder / "venv"
    # without its own pip and setuptools (an old bundled setuptools would shadow this env's)
    subprocess.run([sys.executable, "-m", "venv", "--system-site-packages", "--without-pip", str(venv)],
                   check=True, timeout=120)
    py = str(venv / "bin" / "python")
    # --system-site-packages reaches the base interpreter, not this venv: add this one's
    # site-packages (with its .pth files, so that the editable crowdenv is found); its pip then
    # installs into the fresh venv, offline (setuptools comes from this environment)
    purelib = subprocess.run([py, "-c", "import sysconfig; print(sysconfig.get_path('purelib'))"],
                             check=True, capture_output=True, text=True).stdout.strip()
    parents = [p for p in site.getsitepackages() if Path(p).is_dir()]
    Path(purelib, "parent_env.pth").write_text(
        "".join(f"import site; site.addsitedir({p!r})\n" for p in parents)
    )
    subprocess.run([py, "-m", "pip", "install", "-q", "--disable-pip-version-check", "--no-deps",
                    "--no-build-isolation", "--no-index", str(source)], check=True, timeout=300,
                   cwd=folder)
    return FreshVenv(py, folder)


@pytest.mark.slow
@pytest.mark.usefixtures("real_data")
def test_the_package_installs_into_a_fresh_venv_with_its_entry_point(fresh_venv: FreshVenv) -> None:
    assert "kalman ok" in fresh_venv.run(["-c", CHECK_ENTRY_POINT]).stdout


@pytest.mark.slow
@pytest.mark.usefixtures("real_data")
def test_the_entry_point_in_gym_make_with_extra_keys(fresh_venv: FreshVenv) -> None:
    """``gym.make(id, predictor={"type": "kalman", ...})``, its extra keys reaching the factory."""
    assert "gym.make ok" in fresh_venv.run(["-c", CHECK_GYM_MAKE]).stdout


@pytest.mark.slow
@pytest.mark.usefixtures("real_data")
def test_the_entry_point_in_predictor_evaluate(fresh_venv: FreshVenv) -> None:
    """``python -m predictor.evaluate --forecaster kalman --split eth`` (a small sample budget),
    both protocols."""
    out = fresh_venv.folder / "predictor_eval"
    for protocol in ("table1", "online"):
        fresh_venv.run(["-m", "predictor.evaluate", "--forecaster", "kalman", "--split", "eth",
                        "--protocol", protocol, "--bon-samples", "5", "--dist-samples", "20",
                        "--max-dist-scenes", "3", "--out", str(out)])
    table1 = json.loads((out / "table1_eth.json").read_text())["results"]["kalman"]["eth"]
    assert table1["agents"] == 181 and 0 < table1["ade"] < 5 and np.isfinite(table1["kde"])
    online = json.loads(next(out.glob("online*eth.json")).read_text())["results"]["eth"]["kalman"]
    assert 0 < online["all"]["ade"] < 5


@pytest.mark.slow
@pytest.mark.usefixtures("real_data")
def test_the_entry_point_in_the_mpc_evaluation(fresh_venv: FreshVenv) -> None:
    """``python agents/evaluate.py --policies mpc:kalman --scenes eth --episodes 2``."""
    out = fresh_venv.folder / "mpc_eval"
    fresh_venv.run([str(ROOT / "agents" / "evaluate.py"), "--policies", "mpc:kalman",
                    "--scenes", "eth", "--episodes", "2", "--out", str(out)])
    (row,) = json.loads((out / "results.json").read_text())["rows"]
    assert row["spec"] == "mpc:kalman" and row["episodes"] == 2


@pytest.mark.slow
@pytest.mark.usefixtures("real_data")
def test_the_entry_point_in_train_ppo(fresh_venv: FreshVenv) -> None:
    """``python agents/train_ppo.py --predictor kalman``, a few hundred steps."""
    import yaml

    out = fresh_venv.folder / "ppo"
    fresh_venv.run([str(ROOT / "agents" / "train_ppo.py"), "--recipe", "behaviour_cloning",
                    "--predictor", "kalman", "--timesteps", "256", "--n-envs", "1", "--eval-freq",
                    "256", "--eval-episodes", "1", "--pretrain", "none", "--out", str(out),
                    "--no-progress"])
    assert yaml.safe_load((out / "config.yml").read_text())["pipeline"]["predictor"]["type"] == "kalman"


@pytest.mark.usefixtures("real_data")
def test_the_example_fills_the_env_observation_by_import_path(kalman) -> None:  # noqa: ANN001
    """The example as a plug-in of ``gym.make``, its extra keys reaching the factory."""
    import warnings

    import gymnasium as gym
    from gymnasium.utils.env_checker import check_env

    import crowdenv  # noqa: F401

    env = gym.make("CrowdNav-ETH-v0", predictor={"type": "kalman_forecaster:make_forecaster",
                                                 "q": 0.04, "r": 1e-4})
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(env.unwrapped, skip_render_check=True)
    obs, _ = env.reset(seed=0, options={"window": "eval"})
    for _ in range(5):
        obs, *_ = env.step(np.zeros(2, dtype=np.float32))
    assert np.isfinite(obs["predictions"]).all() and np.abs(obs["predictions"]).max() > 0
