"""Many independent scenes in one forecaster call (``predict_scenes``): each scene's samples are
those of ``predict`` on it alone with its own generator."""

from __future__ import annotations

import numpy as np
import pytest

from predictor.constant_velocity import ConstantVelocityPredictor
from predictor.inference import load_official, load_pretrained

#: Social-Implicit's batched matrix products sum in another order than one scene's (BLAS blocks
#: by the row count): samples agree to this [m]
ATOL = 1e-4


def _scenes(seed: int) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """Histories (n, 8, 2) [m] and observed-frame counts of scenes of mixed sizes (one empty,
    single agents, walkers, runners above the speed reference, one-frame newcomers)."""
    rng = np.random.default_rng(seed)
    hists, observed = [], []
    for n in (5, 0, 1, 12, 3, 30):
        speed = rng.choice([0.0, 0.1, 0.5, 1.2], size=(n, 1, 1))  # [m per 0.4 s]
        h = np.cumsum(np.abs(rng.normal(size=(n, 8, 2))) * speed, axis=1) + rng.uniform(-8, 8, (n, 1, 2))
        obs = rng.integers(1, 9, size=n)
        h[obs == 1] = h[obs == 1][:, -1:]  # a single frame stands still
        hists.append(h)
        observed.append(obs)
    return hists, observed


@pytest.mark.usefixtures("real_data")
@pytest.mark.parametrize("use_numba", [True, False])
@pytest.mark.parametrize("loader", ["ours", "official"])
def test_each_scene_as_predicted_alone(loader: str, use_numba: bool, monkeypatch: pytest.MonkeyPatch) -> None:
    import predictor.sampler

    monkeypatch.setattr(predictor.sampler, "USE_NUMBA", use_numba)
    fc = load_pretrained("eth") if loader == "ours" else load_official("eth")
    hists, observed = _scenes(3)
    sizes = [len(h) for h in hists]
    together = fc.predict_scenes(np.concatenate(hists), sizes, 20,
                                 [np.random.default_rng(100 + e) for e in range(len(sizes))],
                                 observed=np.concatenate(observed))
    assert together.shape == (sum(sizes), 12, 20, 2) and together.dtype == np.float32
    first = np.concatenate([[0], np.cumsum(sizes)])
    for e, (h, obs) in enumerate(zip(hists, observed, strict=True)):
        alone = fc.predict(h, 20, np.random.default_rng(100 + e), observed=obs)
        np.testing.assert_allclose(together[first[e]:first[e + 1]], alone, rtol=0, atol=ATOL)


@pytest.mark.usefixtures("real_data")
def test_a_scene_does_not_depend_on_the_others() -> None:
    fc = load_pretrained("univ")
    hists, observed = _scenes(5)
    a = fc.predict_scenes(np.concatenate(hists[:2]), [5, 0], 20,
                          [np.random.default_rng(1), np.random.default_rng(2)],
                          observed=np.concatenate(observed[:2]))
    others, other_obs = _scenes(9)
    b = fc.predict_scenes(np.concatenate([hists[0], *others]), [5, *map(len, others)], 20,
                          [np.random.default_rng(1)] + [np.random.default_rng(7)] * len(others),
                          observed=np.concatenate([observed[0], *other_obs]))
    np.testing.assert_allclose(a[:5], b[:5], rtol=0, atol=ATOL)


@pytest.mark.usefixtures("real_data")
def test_bad_scene_sizes_are_refused() -> None:
    fc = load_pretrained("eth")
    with pytest.raises(ValueError, match="sizes"):
        fc.predict_scenes(np.zeros((3, 8, 2)), [1, 1], 4, [np.random.default_rng(0)] * 2)
    with pytest.raises(ValueError, match="sizes"):
        fc.predict_scenes(np.zeros((3, 8, 2)), [3], 4, [np.random.default_rng(0)] * 2)


def test_constant_velocity_scenes_equal_each_alone_bit_for_bit() -> None:
    cv = ConstantVelocityPredictor(noise_std=0.3)
    hists, _ = _scenes(2)
    sizes = [len(h) for h in hists]
    together = cv.predict_scenes(np.concatenate(hists), sizes, 20,
                                 [np.random.default_rng(e) for e in range(len(sizes))])
    first = np.concatenate([[0], np.cumsum(sizes)])
    for e, h in enumerate(hists):
        np.testing.assert_array_equal(together[first[e]:first[e + 1]],
                                      cv.predict(h, 20, np.random.default_rng(e)))
