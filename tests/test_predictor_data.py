"""Windows, npz cache and augmentations of the predictor data pipeline."""

from __future__ import annotations

import numpy as np
import pytest

from predictor import windows as pdata
from predictor.training.data import (
    aug_combine,
    aug_flip,
    aug_jitter,
    aug_reverse,
    aug_rotate,
    aug_speed,
    augment_scene,
)
from predictor.windows import SceneSet, pad_batch, to_relative, windows_of_recording


def _recording() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Ped 1 in steps 0..24, ped 2 in 3..22, ped 5 in 0..9 (never 20 frames)."""
    rows = []
    for s in range(25):
        rows.append((s, 1, s * 0.5, 0.0))
    for s in range(3, 23):
        rows.append((s, 2, 0.0, s * 0.3))
    for s in range(10):
        rows.append((s, 5, 1.0, 1.0))
    arr = np.array(rows)
    order = np.lexsort((arr[:, 1], arr[:, 0]))
    arr = arr[order]
    return arr[:, 0].astype(np.int64), arr[:, 1].astype(np.int64), arr[:, 2:]


def test_windows_keep_agents_present_in_all_20_frames() -> None:
    steps, ids, xy = _recording()
    scenes = windows_of_recording(steps, ids, xy, min_agents=1)
    assert len(scenes) == 25 - 20 + 1  # stride 1
    assert [len(s) for s in scenes] == [1, 1, 1, 2, 1, 1]  # ped 2 only fits the window at 3
    two = scenes[3]
    np.testing.assert_allclose(two[0, :, 0], np.arange(3, 23) * 0.5)  # ordered by id: ped 1
    np.testing.assert_allclose(two[1, :, 1], np.arange(3, 23) * 0.3)
    # the standard loader drops windows with fewer than two agents
    assert [len(s) for s in windows_of_recording(steps, ids, xy)] == [2]
    assert len(windows_of_recording(steps, ids, xy, stride=2, min_agents=1)) == 3


def test_short_recording_gives_no_window() -> None:
    steps, ids, xy = _recording()
    keep = steps < 15
    assert windows_of_recording(steps[keep], ids[keep], xy[keep], min_agents=1) == []


def test_to_relative_first_step_zero() -> None:
    traj = np.cumsum(np.ones((2, 20, 2)), axis=1)
    rel = to_relative(traj)
    assert np.all(rel[:, 0] == 0) and np.allclose(rel[:, 1:], 1.0)


def _scene(seed: int = 0, n: int = 4) -> np.ndarray:
    g = np.random.default_rng(seed)
    return np.cumsum(g.normal(size=(n, 20, 2)) * 0.3, axis=1) + g.uniform(-5, 5, size=(n, 1, 2))


def _pairwise(traj: np.ndarray) -> np.ndarray:
    return np.linalg.norm(traj[:, None] - traj[None], axis=-1)


def _speeds(traj: np.ndarray) -> np.ndarray:
    return np.linalg.norm(np.diff(traj, axis=1), axis=-1)


def test_rotation_keeps_distances_and_speeds() -> None:
    s = _scene()
    r = aug_rotate(s, np.random.default_rng(1))
    np.testing.assert_allclose(_pairwise(r), _pairwise(s), atol=1e-9)
    np.testing.assert_allclose(_speeds(r), _speeds(s), atol=1e-9)
    assert not np.allclose(r, s)


def test_reverse_plays_backwards_and_keeps_speeds() -> None:
    s = _scene()
    r = aug_reverse(s, np.random.default_rng(0))
    np.testing.assert_array_equal(r[:, 0], s[:, -1])
    np.testing.assert_allclose(_speeds(r), _speeds(s)[:, ::-1])


def test_flip_is_a_reflection() -> None:
    s = _scene()
    r = aug_flip(s, np.random.default_rng(0))
    np.testing.assert_array_equal(r[..., 0], s[..., 1])
    np.testing.assert_allclose(_pairwise(r), _pairwise(s))
    np.testing.assert_allclose(_speeds(r), _speeds(s))


def test_jitter_is_small_and_bounded() -> None:
    s = _scene()
    r = aug_jitter(s, np.random.default_rng(0), scale=0.01)
    d = np.abs(r - s)
    assert d.max() <= 0.01 and d.max() > 0


def test_speed_change_scales_every_displacement_equally() -> None:
    s = _scene()
    r = aug_speed(s, np.random.default_rng(0), 0.8, 1.2)
    ratio = _speeds(r) / _speeds(s)
    assert 0.8 <= ratio.min() and ratio.max() <= 1.2
    np.testing.assert_allclose(ratio, ratio.flat[0])
    np.testing.assert_array_equal(r[:, 0], s[:, 0])  # paths keep their start and shape


def test_combine_keeps_every_trajectory() -> None:
    a, b = _scene(0, 3), _scene(1, 2)
    c = aug_combine(a, [b])
    assert c.shape == (5, 20, 2)
    np.testing.assert_array_equal(c[:3], a)
    np.testing.assert_array_equal(c[3:], b)


def test_augment_scene_is_seeded_and_keeps_shape() -> None:
    s = _scene()
    starts = np.array([0, 4, 7])
    pool = SceneSet(np.concatenate([_scene(2, 4), _scene(3, 3)]), starts)
    outs = [augment_scene(s, np.random.default_rng(i), pool) for i in range(40)]
    again = [augment_scene(s, np.random.default_rng(i), pool) for i in range(40)]
    for o, p in zip(outs, again, strict=True):
        np.testing.assert_array_equal(o, p)
        assert o.shape[1:] == (20, 2) and len(o) >= len(s)
        np.testing.assert_allclose(_pairwise(o[: len(s)])[..., 0].shape, (4, 4))
    assert any(len(o) > len(s) for o in outs)  # combine happened


def test_pad_batch() -> None:
    pos, mask = pad_batch([_scene(0, 2), _scene(1, 3)])
    assert pos.shape == (2, 3, 20, 2) and mask.tolist() == [[True, True, False], [True] * 3]
    assert np.all(pos[0, 2] == 0)
    with pytest.raises(ValueError):
        pad_batch([])


def test_eth_test_windows_and_npz_cache(real_data: None, tmp_path, monkeypatch) -> None:
    monkeypatch.setenv("CROWDNAV_CACHE_DIR", str(tmp_path))
    sc = pdata.load_scenes("eth", "test")
    assert len(sc) == 70 and sc.num_agents == 181  # the standard Social-STGCNN loader's count
    files = list((tmp_path / "windows").glob("eth_test_*.npz"))
    assert len(files) == 1
    with np.load(files[0], allow_pickle=False) as z:
        np.testing.assert_array_equal(z["positions"], sc.positions)
    again = pdata.load_scenes("eth", "test")
    np.testing.assert_array_equal(again.starts, sc.starts)
    assert sc.sizes().min() >= 2
