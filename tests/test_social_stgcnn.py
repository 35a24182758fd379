"""Social-STGCNN: the scene graph and the forward of the released checkpoints against the
authors' own outputs (``social_stgcnn_official/reference_forward.npz``), the size, the
checkpoint names, and the sampling forecaster's contract."""

from __future__ import annotations

import os
from functools import cache

import numpy as np
import pytest
import torch

from crowdenv.data import SPLITS, social_stgcnn_checkpoint_path
from predictor.social_stgcnn import SocialStgcnn, SocialStgcnnForecaster, load_social_stgcnn
from predictor.social_stgcnn.graph import scene_graph
from predictor.social_stgcnn.model import CHECKPOINT_NAMES, from_checkpoint_names

SIZES = (2, 3, 6)  #: the scene sizes of the reference file


@cache
def _reference() -> dict[str, np.ndarray]:
    """The authors' outputs, stored beside the checkpoints in the data folder (made once with
    their code; no download: the authors' repository does not hold them)."""
    path = social_stgcnn_checkpoint_path("eth").with_name("reference_forward.npz")
    if not path.is_file():
        message = f"no reference outputs at {path}"
        if os.environ.get("CI", "").lower() in {"1", "true", "yes"}:
            pytest.fail(message)
        pytest.skip(message)
    with np.load(path) as f:
        return {k: f[k] for k in f.files}


@cache
def _forecaster(split: str) -> SocialStgcnnForecaster:
    return load_social_stgcnn(split)


def _random_forecaster(seed: int = 0) -> SocialStgcnnForecaster:
    torch.manual_seed(seed)
    return SocialStgcnnForecaster(SocialStgcnn())


def _histories(n: int, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    start = rng.uniform(-5, 5, (n, 1, 2))
    return start + np.cumsum(rng.normal(0.3, 0.2, (n, 8, 2)), axis=1)


@pytest.mark.parametrize("n", SIZES)
def test_scene_graph_matches_the_authors(real_data: None, n: int) -> None:
    ref = _reference()
    v, a = scene_graph(ref[f"n{n}_positions"])
    assert v.dtype == a.dtype == np.float32
    assert v.shape == (8, n, 2) and a.shape == (8, n, n)
    np.testing.assert_allclose(v, ref[f"n{n}_V"], rtol=0, atol=1e-6)
    np.testing.assert_allclose(a, ref[f"n{n}_A"], rtol=0, atol=1e-6)


@pytest.mark.parametrize("split", SPLITS)
@pytest.mark.parametrize("n", SIZES)
def test_forward_matches_the_authors(real_data: None, split: str, n: int) -> None:
    ref = _reference()
    out = _forecaster(split).distribution(ref[f"n{n}_positions"])  # (N, 12, 5)
    assert out.dtype == np.float32 and out.shape == (n, 12, 5)
    np.testing.assert_allclose(out.transpose(1, 0, 2), ref[f"n{n}_{split}_out"], rtol=0, atol=1e-5)


def test_size_is_the_papers() -> None:
    model = SocialStgcnn()
    trainable = sum(p.numel() for p in model.parameters())
    stored = sum(t.numel() for t in model.state_dict().values())
    assert trainable == 7_563
    assert stored == 7_596  # the paper's count: with the batch norms' running statistics


@pytest.mark.parametrize("split", SPLITS)
def test_checkpoint_names_cover_every_entry(real_data: None, split: str) -> None:
    state = torch.load(social_stgcnn_checkpoint_path(split), map_location="cpu", weights_only=True)
    renamed = from_checkpoint_names(state)
    assert set(renamed) == set(SocialStgcnn().state_dict())
    assert all(any(k.startswith(p) for p in CHECKPOINT_NAMES) for k in state)
    with pytest.raises(ValueError, match="unexpected entry 'extra.weight'"):
        from_checkpoint_names({**state, "extra.weight": torch.zeros(1)})


def test_sampling_is_seeded_and_shaped() -> None:
    fc = _random_forecaster()
    h = _histories(4)
    a = fc.predict(h, 7, np.random.default_rng(3))
    b = fc.predict(h, 7, np.random.default_rng(3))
    c = fc.predict(h, 7, np.random.default_rng(4))
    assert a.shape == (4, 12, 7, 2) and a.dtype == np.float32
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)
    assert fc.predict(h, 1, np.random.default_rng(0), observed=np.full(4, 8)).shape == (4, 12, 1, 2)


def test_samples_follow_the_bivariate_gaussian_per_step() -> None:
    fc = _random_forecaster(1)
    fc.max_speed = None  # the authors' sampling, unbounded
    h = _histories(3, seed=1)
    params = fc.distribution(h).astype(np.float64)  # (N, 12, 5)
    s = 20_000
    out = fc.predict(h, s, np.random.default_rng(0)).astype(np.float64)
    steps = np.diff(np.concatenate([np.repeat(h[:, -1, None, None], s, axis=2), out], 1), axis=1)
    mu, sigma, rho = params[..., :2], np.exp(params[..., 2:4]), np.tanh(params[..., 4])
    se = sigma / np.sqrt(s)
    assert np.all(np.abs(steps.mean(axis=2) - mu) < 5 * se + 1e-4)
    np.testing.assert_allclose(steps.std(axis=2), sigma, rtol=0.05, atol=1e-4)
    corr = np.array([[np.corrcoef(steps[i, t, :, 0], steps[i, t, :, 1])[0, 1]
                      for t in range(12)] for i in range(3)])
    np.testing.assert_allclose(corr, rho, atol=0.05)
    # the steps of one sample are independent draws
    lag = np.corrcoef(steps[0, 0, :, 0], steps[0, 1, :, 0])[0, 1]
    assert abs(lag) < 0.05


def test_the_speed_bound_shortens_only_the_samples_beyond_it() -> None:
    fc = _random_forecaster(1)
    h = _histories(3, seed=1)
    fc.max_speed = None
    free = fc.predict(h, 2000, np.random.default_rng(0)).astype(np.float64) - h[:, -1, None, None]
    fc.max_speed = 1.0  # [m/s]: low enough that some samples reach beyond it
    bound = fc.predict(h, 2000, np.random.default_rng(0)).astype(np.float64) - h[:, -1, None, None]
    reach = 1.0 * 0.4 * np.arange(1, 13)[None, :, None]
    d_free, d_bound = np.linalg.norm(free, axis=-1), np.linalg.norm(bound, axis=-1)
    far = d_free > reach
    assert far.any() and (~far).any()
    np.testing.assert_allclose(bound[~far], free[~far], atol=1e-5)  # the others as drawn
    np.testing.assert_allclose(d_bound[far], np.broadcast_to(reach, far.shape)[far], rtol=1e-5)
    cos = (bound[far] * free[far]).sum(-1) / (d_bound[far] * d_free[far])
    assert np.all(cos > 1 - 1e-5)  # along their own direction
    with pytest.raises(ValueError, match="max_speed"):
        SocialStgcnnForecaster(fc.model, max_speed=0.0)


def test_empty_and_single_agent_scenes() -> None:
    fc = _random_forecaster()
    empty = fc.predict(np.zeros((0, 8, 2)), 5, np.random.default_rng(0))
    assert empty.shape == (0, 12, 5, 2) and empty.dtype == np.float32
    one = fc.predict(_histories(1), 5, np.random.default_rng(0), observed=[3])
    assert one.shape == (1, 12, 5, 2) and np.isfinite(one).all()
    v, a = scene_graph(_histories(1))
    assert v.shape == (8, 1, 2) and np.array_equal(a, np.zeros((8, 1, 1), np.float32))


def test_bad_input_is_named() -> None:
    fc = _random_forecaster()
    rng = np.random.default_rng(0)
    h = _histories(3)
    bad = h.copy()
    bad[1, 4, 0] = np.nan
    with pytest.raises(ValueError, match=r"NaN or inf \(agents \[1\]\)"):
        fc.predict(bad, 5, rng)
    with pytest.raises(ValueError, match=r"histories must have shape \(N, 8, 2\), got \(3, 7, 2\)"):
        fc.predict(h[:, 1:], 5, rng)
    with pytest.raises(ValueError, match="histories must have shape"):
        fc.predict(h[0], 5, rng)
    for n in (0, -1, 2.5, True):
        with pytest.raises(ValueError, match="num_samples must be a positive integer"):
            fc.predict(h, n, rng)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="rng must be a numpy.random.Generator"):
        fc.predict(h, 5, 0)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match=r"observed must be \(3,\) frame counts"):
        fc.predict(h, 5, rng, observed=[8, 0, 8])
    with pytest.raises(ValueError, match=r"observed must be \(3,\)"):
        fc.predict(h, 5, rng, observed=[8, 8])
    with pytest.raises(ValueError, match="positions contain NaN"):
        scene_graph(bad)
    with pytest.raises(ValueError, match=r"v must have shape \(8, N, 2\)"):
        fc.model(torch.zeros(7, 3, 2), torch.zeros(8, 3, 3))
    with pytest.raises(ValueError, match=r"a must have shape \(8, 3, 3\)"):
        fc.model(torch.zeros(8, 3, 2), torch.zeros(8, 2, 2))
    with pytest.raises(ValueError, match="unknown split 'sdd'"):
        social_stgcnn_checkpoint_path("sdd")
