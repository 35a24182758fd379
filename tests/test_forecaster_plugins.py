"""Outside forecasters: named by import path or entry point, built with the split and their own
keys, their output checked at the boundary (a clear error naming them, never clipped)."""

from __future__ import annotations

import importlib.metadata
import sys
import textwrap
import warnings
from collections.abc import Iterator
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

from predictor import MAX_SAMPLES, ForecasterProtocol, check_forecast
from predictor.plugins import ENTRY_POINT_GROUP, installed_plugins, is_import_path, plugin_factory

pytestmark = pytest.mark.usefixtures("real_data")

MODULE = "outside_forecaster"  # a module the project has never seen, written per test
PATH = f"{MODULE}:make"
ENV_ID = "CrowdNav-ETH-v0"

SOURCE = '''
"""A forecaster from outside: everyone stays put, or one of several faults."""

import numpy as np

CALLS = []  # (split, options) of every factory call


class StandStill:
    def __init__(self, fault, noise=0.0):
        self.fault = fault
        self.noise = noise  # [m] std of each sample's offset

    def predict(self, histories, num_samples, rng, observed=None):
        h = np.asarray(histories, dtype=np.float64)
        out = np.broadcast_to(h[:, -1][:, None, None, :], (len(h), 12, num_samples, 2))
        out = out.astype(np.float32)
        if self.noise:
            out = out + (self.noise * rng.standard_normal(out.shape)).astype(np.float32)
        if self.fault == "shape":
            return out[:, :11]
        if self.fault == "int":
            return out.astype(np.int64)
        if self.fault in ("nan", "inf") and len(out):
            out[0, 3, 0, 1] = np.nan if self.fault == "nan" else np.inf
        if self.fault == "far":
            out = out + np.float32(1000.0)
        return out


def make(split, fault=None, **options):
    CALLS.append((split, dict(options, fault=fault)))
    return StandStill(fault)


def make_noisy(split):
    CALLS.append((split, {}))
    return StandStill(None, noise=0.3)
'''


@pytest.fixture()
def outside(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Iterator[Path]:
    """``outside_forecaster`` importable from ``tmp_path`` for this test only."""
    (tmp_path / f"{MODULE}.py").write_text(textwrap.dedent(SOURCE), encoding="utf-8")
    monkeypatch.syspath_prepend(str(tmp_path))
    yield tmp_path
    sys.modules.pop(MODULE, None)


@pytest.fixture()
def installed(outside: Path) -> str:
    """``outside_forecaster`` also installed as the entry point ``outside`` (a bare .dist-info)."""
    info = outside / "outside_forecaster-0.1.dist-info"
    info.mkdir()
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: outside-forecaster\nVersion: 0.1\n")
    (info / "entry_points.txt").write_text(f"[{ENTRY_POINT_GROUP}]\noutside = {PATH}\n")
    importlib.invalidate_caches()
    return "outside"


def _calls() -> list:
    return sys.modules[MODULE].CALLS


def test_import_path_in_gym_make_passes_the_env_checker(outside: Path) -> None:
    from gymnasium.utils.env_checker import check_env

    env = gym.make(ENV_ID, predictor={"type": PATH})
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(env.unwrapped, skip_render_check=True)


def test_the_observation_holds_the_plugins_samples(outside: Path) -> None:
    """The stand-still plug-in fills the observation exactly as the built-in ``static`` does."""
    plug = gym.make(ENV_ID, predictor={"type": PATH})
    ref = gym.make(ENV_ID, predictor={"type": "static"})
    for env in (plug, ref):
        assert env.unwrapped.forecaster is not None
    a, _ = plug.reset(seed=3, options={"window": "eval"})
    b, _ = ref.reset(seed=3, options={"window": "eval"})
    for _ in range(5):
        assert all(np.array_equal(a[k], b[k]) for k in b)
        assert np.abs(a["predictions"]).max() > 0  # pedestrians are there
        a, *_ = plug.step(np.array([0.4, 0.1]))
        b, *_ = ref.step(np.array([0.4, 0.1]))


def test_the_factory_gets_the_split_and_the_extra_keys(outside: Path) -> None:
    env = gym.make("CrowdNav-Hotel-v0", predictor={"type": PATH, "num_samples": 5, "width": 0.2,
                                                   "layers": [3, 4]})
    assert _calls() == [("hotel", {"width": 0.2, "layers": [3, 4], "fault": None})]
    assert env.unwrapped.cfg.predictor.options == {"width": 0.2, "layers": [3, 4]}
    obs, _ = env.reset(seed=0)
    assert obs["predictions"].size == env.unwrapped.cfg.observation.max_pedestrians * 12 * 5 * 2


def test_extra_keys_stay_errors_for_built_in_types() -> None:
    with pytest.raises(ValueError, match="predictor.width"):
        gym.make(ENV_ID, predictor={"type": "constant_velocity", "width": 0.2})


def test_an_entry_point_name_works_in_gym_make(installed: str) -> None:
    assert installed in installed_plugins()
    env = gym.make(ENV_ID, predictor={"type": installed, "memoise": True})
    obs, _ = env.reset(seed=1)
    assert env.observation_space.contains(obs)
    assert _calls()[-1][0] == "eth"


def test_entry_points_load_lazily(monkeypatch: pytest.MonkeyPatch) -> None:
    """Listing the plug-ins loads none; building one loads only its own."""
    loaded = []

    class Point:
        def __init__(self, name: str) -> None:
            self.name, self.value = name, f"nowhere:{name}"

        def load(self) -> object:
            loaded.append(self.name)
            return lambda split: object()

    def entry_points(group: str) -> list:
        assert group == ENTRY_POINT_GROUP
        return [Point("a"), Point("b")]

    monkeypatch.setattr(importlib.metadata, "entry_points", entry_points)
    assert sorted(installed_plugins()) == ["a", "b"] and loaded == []
    plugin_factory("b")
    assert loaded == ["b"]


@pytest.mark.parametrize(
    "fault, match",
    [("shape", "shape"), ("int", "dtype int64"), ("nan", "NaN"), ("inf", "inf"),
     ("far", "beyond the \\+-50 m")],
)
def test_bad_output_is_an_error_naming_the_forecaster(outside: Path, fault: str, match: str) -> None:
    env = gym.make(ENV_ID, predictor={"type": PATH, "fault": fault})
    with pytest.raises(ValueError, match=f"forecaster '{PATH}' .*{match}"):
        env.reset(seed=3, options={"window": "eval"})
        for _ in range(20):
            env.step(np.zeros(2))


@pytest.mark.parametrize(
    "samples, match",
    [(np.zeros((3, 12, 4, 2)), "shape"), (np.zeros((2, 12, 4, 2), dtype=np.int32), "dtype"),
     (np.full((2, 12, 4, 2), np.nan), "NaN"), (np.full((2, 12, 4, 2), -np.inf), "inf")],
)
def test_check_forecast_names_what_was_wrong(samples: np.ndarray, match: str) -> None:
    with pytest.raises(ValueError, match=f"forecaster 'mine' .*{match}"):
        check_forecast(samples, 2, 4, "mine")
    good = np.zeros((2, 12, 4, 2), dtype=np.float32)
    assert check_forecast(good, 2, 4, "mine") is good  # checked, never copied or altered


@pytest.mark.parametrize("kind", ["constant_velocity", PATH])
def test_num_samples_beyond_the_cap_is_refused_up_front(outside: Path, kind: str) -> None:
    with pytest.raises(ValueError, match=f"predictor.num_samples.*{MAX_SAMPLES}"):
        gym.make(ENV_ID, predictor={"type": kind, "num_samples": 10**7})
    with pytest.raises(ValueError, match="predictor.num_samples"):
        gym.make(ENV_ID, predictor={"type": kind, "num_samples": MAX_SAMPLES + 1})


def test_an_unknown_name_lists_what_exists(installed: str) -> None:
    with pytest.raises(ValueError, match="predictor.type: unknown forecaster 'kalmann'") as err:
        gym.make(ENV_ID, predictor={"type": "kalmann"})
    assert "social_implicit" in str(err.value) and "'outside'" in str(err.value)
    assert "package.module:factory" in str(err.value)


def test_import_path_errors_name_the_path() -> None:
    with pytest.raises(ValueError, match="cannot import module 'no_such_module_anywhere'"):
        gym.make(ENV_ID, predictor={"type": "no_such_module_anywhere:make"})
    with pytest.raises(ValueError, match="has no 'nothing'"):
        gym.make(ENV_ID, predictor={"type": "predictor.contract:nothing"})
    assert is_import_path("a.b:c") and not is_import_path("a.b") and not is_import_path("a:")


def test_built_in_forecasters_keep_the_protocol() -> None:
    from predictor import ConstantVelocityPredictor, StaticPredictor

    for fc in (ConstantVelocityPredictor(0.3), StaticPredictor()):
        assert isinstance(fc, ForecasterProtocol)
        out = fc.predict(np.zeros((2, 8, 2)), 3, np.random.default_rng(0), observed=np.array([8, 2]))
        check_forecast(out, 2, 3, type(fc).__name__)


def test_mpc_specs_name_plugins(installed: str) -> None:
    from agents.specs import mpc_predictor, policy_label

    assert mpc_predictor(f"mpc:{PATH}") == {"type": PATH}
    assert mpc_predictor(f"mpc:{PATH}@contingency") == {"type": PATH}
    assert mpc_predictor(f"mpc:{installed}") == {"type": installed}
    assert policy_label(f"mpc:{PATH}") == f"MPC ({PATH})"
    with pytest.raises(ValueError, match="unknown forecaster 'kalmann'.*'outside'"):
        mpc_predictor("mpc:kalmann")


def test_evaluate_runs_the_mpc_on_a_plugin(outside: Path, tmp_path: Path) -> None:
    """``agents/evaluate.py --policies mpc:<import path>`` (and its contingency planner)."""
    from agents.evaluate import main

    specs = [f"mpc:{PATH}", f"mpc:{PATH}@contingency"]
    rows = main(["--scenes", "eth", "--episodes", "2", "--out", str(tmp_path / "eval"),
                 "--policies", *specs])
    assert [r["spec"] for r in rows] == specs and all(r["episodes"] == 2 for r in rows)
    assert _calls() and all(split == "eth" for split, _ in _calls())


def test_train_ppo_resolves_a_plugin_predictor(outside: Path) -> None:
    """``train_ppo.py --predictor <import path>``: the run's pipeline observes the plug-in."""
    from agents.ppo.pipeline import make_env
    from agents.train_ppo import parse_args, resolve_run

    run = resolve_run(parse_args(["--recipe", "behaviour_cloning", "--predictor", PATH]))
    assert run.pipeline["predictor"]["type"] == PATH and not run.memo
    env = make_env(run.env_id, run.pipeline, window="eval")
    obs, _ = env.reset(seed=0)
    assert env.observation_space.contains(obs) and "prediction_mean" in obs
    with pytest.raises(SystemExit):
        parse_args(["--predictor", "kalmann"])


@pytest.mark.slow
def test_train_ppo_trains_on_a_plugin(outside: Path, tmp_path: Path) -> None:
    """A short run by path, the plug-in importable in it through PYTHONPATH only."""
    import os
    import subprocess

    import yaml

    root = Path(__file__).resolve().parents[1]
    out = tmp_path / "run"
    cmd = [sys.executable, str(root / "agents" / "train_ppo.py"), "--recipe", "behaviour_cloning",
           "--predictor", PATH, "--timesteps", "512", "--n-envs", "1", "--eval-freq", "512",
           "--eval-episodes", "1", "--pretrain", "none", "--out", str(out), "--no-progress"]
    env = {**os.environ, "PYTHONPATH": str(outside)}
    proc = subprocess.run(cmd, cwd=tmp_path, env=env, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    cfg = yaml.safe_load((out / "config.yml").read_text())
    assert cfg["pipeline"]["predictor"]["type"] == PATH


@pytest.mark.parametrize("protocol", ["table1", "online"])
def test_predictor_evaluate_takes_a_plugin(outside: Path, tmp_path: Path, protocol: str) -> None:
    """``python -m predictor.evaluate --forecaster <import path>``, both protocols."""
    import json

    from predictor.evaluation.cli import main

    name = f"{MODULE}:make_noisy"
    main(["--forecaster", name, "--protocol", protocol, "--split", "hotel", "--bon-samples", "5",
          "--dist-samples", "20", "--max-dist-scenes", "3", "--out", str(tmp_path / "out")])
    result = json.loads(next((tmp_path / "out").glob(f"{protocol}*hotel.json")).read_text())
    res = result["results"]
    row = res[name]["hotel"] if protocol == "table1" else res["hotel"][name]["all"]
    assert 0 < row["ade"] < 5 and np.isfinite(row["kde"])
    assert _calls() == [("hotel", {})]


@pytest.mark.slow
def test_ray_workers_get_the_name_not_the_object(outside: Path, tmp_path: Path,
                                                 monkeypatch: pytest.MonkeyPatch) -> None:
    """``agents/evaluate.py --ray``: each worker builds the plug-in from its name (importable
    there through PYTHONPATH), and the rows equal the serial run's."""
    ray = pytest.importorskip("ray")
    from agents.evaluate import main

    monkeypatch.setenv("PYTHONPATH", str(outside))  # the workers' path; the driver's is set already
    if ray.is_initialized():
        ray.shutdown()
    args = ["--scenes", "eth", "--episodes", "2", "--policies", f"mpc:{PATH}"]
    serial = main([*args, "--out", str(tmp_path / "serial")])
    try:
        sharded = main([*args, "--out", str(tmp_path / "ray"), "--ray", "--num-cpus", "2",
                        "--chunk-episodes", "1"])
    finally:
        ray.shutdown()
    keys = ("success", "collision", "timeout", "episodes")
    assert [[r[k] for k in keys] for r in sharded] == [[r[k] for k in keys] for r in serial]


def test_the_option_grammar() -> None:
    from predictor.plugins import parse_forecaster_name, split_outside_brackets

    assert parse_forecaster_name("kalman") == ("kalman", {})
    assert parse_forecaster_name("kalman[q=0.04,r=1e-4]") == ("kalman", {"q": 0.04, "r": 1e-4})
    assert parse_forecaster_name("a.b:make[layers=[3, 4],name=wide,on=true]") == (
        "a.b:make", {"layers": [3, 4], "name": "wide", "on": True})
    assert split_outside_brackets("ours,k[a=1,b=[2,3]],x") == ["ours", "k[a=1,b=[2,3]]", "x"]
    for bad, match in [("k[q]", "not key=value"), ("k[q=1", "options last"), ("k[q=1]x", "options last"),
                       ("k[q=1,q=2]", "given twice"), ("k[2q=1]", "not key=value"),
                       ("k[a=[1]", "unbalanced brackets")]:
        with pytest.raises(ValueError, match=match):
            parse_forecaster_name(bad)


def test_options_in_the_name_reach_the_factory_in_gym_make(outside: Path) -> None:
    env = gym.make(ENV_ID, predictor={"type": f"{PATH}[width=0.2,layers=[3,4]]", "width": 0.5})
    assert _calls() == [("eth", {"width": 0.5, "layers": [3, 4], "fault": None})]  # keys win
    obs, _ = env.reset(seed=0)
    assert env.observation_space.contains(obs)
    with pytest.raises(ValueError, match="predictor.type: .*options in brackets are for plug-in"):
        gym.make(ENV_ID, predictor={"type": "constant_velocity[noise_std=0.1]"})
    with pytest.raises(ValueError, match="given twice"):
        gym.make(ENV_ID, predictor={"type": f"{PATH}[width=1,width=2]"})


def test_options_in_the_name_everywhere_a_name_goes(installed: str, tmp_path: Path) -> None:
    """``mpc:<name>[...]``, ``train_ppo.py --predictor``, ``predictor.evaluate --forecaster`` and
    the sweep's ``--predictors`` take the same grammar."""
    from agents.specs import mpc_predictor, policy_label
    from agents.tools.sweep import parse_args as sweep_args
    from agents.tools.sweep import resolve_grid
    from agents.train_ppo import parse_args, resolve_run
    from predictor.evaluation.cli import main

    named = f"{installed}[width=0.2]"
    assert mpc_predictor(f"mpc:{named}@contingency") == {"type": named}
    assert mpc_predictor(f"mpc:{PATH}[width=0.2]") == {"type": f"{PATH}[width=0.2]"}
    assert policy_label(f"mpc:{named}") == f"MPC ({named})"
    with pytest.raises(ValueError, match=r"policy 'mpc:outside\[width': .*options last"):
        mpc_predictor("mpc:outside[width")
    run = resolve_run(parse_args(["--recipe", "behaviour_cloning", "--predictor", named]))
    assert run.pipeline["predictor"]["type"] == named
    grid = resolve_grid(*sweep_args(["--predictors", "none", named, "--out", str(tmp_path / "sweep")]))
    assert grid["predictors"] == ["none", named]
    with pytest.raises(SystemExit, match="unknown forecaster 'kalmann'"):
        resolve_grid(*sweep_args(["--predictors", "kalmann"]))
    main(["--forecaster", f"{PATH}[width=0.2,layers=[3,4]]", "--forecaster", installed, "--split",
          "hotel", "--bon-samples", "2", "--dist-samples", "0", "--out", str(tmp_path / "out")])
    assert _calls() == [("hotel", {"width": 0.2, "layers": [3, 4], "fault": None}),
                        ("hotel", {"fault": None})]
