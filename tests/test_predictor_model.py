"""Social-Implicit model: parameter count, state-dict names, zones, equivalence of the conv and
matmul implementations with a plain per-zone loop, batching, and the inference API."""

from __future__ import annotations

import numpy as np
import pytest
import torch
import torch.nn.functional as F

from predictor.inference import Forecaster, load_official
from predictor.model import (
    SocialImplicit,
    displacements_to_positions,
    noise_sigmas_for,
    zone_of,
)
from predictor.training.losses import social_loss


def _random_model(zones: str = "paper", seed: int = 0) -> SocialImplicit:
    torch.manual_seed(seed)
    m = SocialImplicit(zones=zones).double()
    with torch.no_grad():
        for c in m.implicit_cells:  # the zero-initialised scalars would hide every bug
            c.noise_w.fill_(0.3)
            c.global_w.uniform_(0.5, 1.0)
            c.local_w.uniform_(-0.5, 0.5)
    return m


def _plain_cell(c, v: torch.Tensor, eps: torch.Tensor, sigma: float) -> torch.Tensor:
    """A direct transcription of one Social-Cell on one sub-scene: v (2, T, n), eps (K, 2)."""
    v = v.unsqueeze(0) + c.noise_w * sigma * eps.view(-1, 2, 1, 1)  # (K, 2, T, n)
    k, p, t, n = v.shape
    loc = v.permute(0, 3, 1, 2).reshape(k * n, p, t)
    loc = F.relu(c.ped.feat(loc)) + c.ped.highway_input(loc)
    loc = loc.transpose(1, 2)
    loc = c.ped.tpcnn(loc) + c.ped.highway(loc)  # (K*n, 12, 2)
    loc = loc.reshape(k, n, 12, p)
    g = F.relu(c.feat(v)) + c.highway_input(v)
    g = g.transpose(1, 2)
    g = c.tpcnn(g) + c.highway(g)  # (K, 12, 2, n)
    g = g.permute(0, 3, 1, 2)
    return c.global_w * g + c.local_w * loc  # (K, n, 12, 2)


def _plain_forward(m: SocialImplicit, rel: torch.Tensor, eps: torch.Tensor) -> torch.Tensor:
    """(K, N, 12, 2) for one scene rel (N, 8, 2), by slicing each zone like the authors."""
    z = zone_of(rel, m.zones)
    out = torch.zeros(eps.shape[0], rel.shape[0], 12, 2, dtype=rel.dtype)
    for i, c in enumerate(m.implicit_cells):
        sel = z == i
        if sel.any():
            out[:, sel] = _plain_cell(c, rel[sel].permute(2, 1, 0), eps, float(m.noise_sigmas[i]))
    return out


def _scene(n: int, seed: int) -> torch.Tensor:
    g = np.random.default_rng(seed)
    speeds = g.choice([0.001, 0.02, 0.2, 0.5, 0.8], size=(n, 1, 1))  # [m/step]: all zones
    rel = g.normal(size=(n, 8, 2)) * speeds
    rel[:, 0] = 0.0
    return torch.from_numpy(rel)


def test_parameter_count_and_names() -> None:
    m = SocialImplicit()
    assert m.num_parameters() == 5836
    keys = set(m.state_dict())
    for i in range(4):
        for name in ("noise_w", "global_w", "local_w", "feat.weight", "highway_input.weight",
                     "highway.weight", "tpcnn.weight", "ped.feat.weight", "ped.tpcnn.bias"):
            assert f"implicit_cells.{i}.{name}" in keys
    assert m.implicit_cells[0].tpcnn.weight.shape == (12, 8, 3, 3)
    assert m.implicit_cells[0].ped.tpcnn.weight.shape == (12, 8, 3)


def test_learned_scalars_start_at_zero_and_output_is_zero() -> None:
    m = SocialImplicit()
    for c in m.implicit_cells:
        assert c.noise_w.item() == c.global_w.item() == c.local_w.item() == 0.0
    with torch.no_grad():
        out = m(_scene(4, 0).float().unsqueeze(0), num_samples=3)
    assert out.shape == (1, 3, 4, 12, 2)
    assert torch.count_nonzero(out) == 0


def test_zone_thresholds() -> None:
    # max speed = displacement / 0.4 s: 0.002 -> 0.005 m/s, 0.02 -> 0.05, 0.2 -> 0.5, 0.6 -> 1.5
    rel = torch.zeros(1, 5, 8, 2, dtype=torch.float64)
    for i, d in enumerate([0.002, 0.02, 0.2, 0.6, 0.004]):
        rel[0, i, 3, 0] = d
    assert zone_of(rel).tolist() == [[0, 1, 2, 3, 1]]
    assert zone_of(rel, "reference").tolist() == [[0, 0, 0, 0, 0]]
    with pytest.raises(ValueError, match="zones"):
        zone_of(rel, "bogus")  # type: ignore[arg-type]


@pytest.mark.parametrize("zones", ["paper", "reference"])
def test_conv_and_matmul_match_plain_per_zone_loop(zones: str) -> None:
    m = _random_model(zones)
    rel = _scene(9, 1)
    eps = torch.randn(6, 2, dtype=torch.float64)
    ref = _plain_forward(m, rel, eps)
    with torch.no_grad():
        fast = m(rel.unsqueeze(0), noise=eps.unsqueeze(0))[0]
    conv = m(rel.unsqueeze(0), noise=eps.unsqueeze(0))[0]  # grad enabled: conv path
    assert torch.allclose(fast, ref, atol=1e-12)
    assert torch.allclose(conv, ref, atol=1e-12)


def test_batching_with_padding_changes_nothing() -> None:
    m = _random_model("paper", seed=3)
    scenes = [_scene(n, s) for s, n in enumerate([3, 7, 1, 5])]
    nmax = max(len(s) for s in scenes)
    rel = torch.zeros(4, nmax, 8, 2, dtype=torch.float64)
    mask = torch.zeros(4, nmax, dtype=torch.bool)
    for i, s in enumerate(scenes):
        rel[i, : len(s)] = s
        mask[i, : len(s)] = True
    eps = torch.randn(4, 5, 2, dtype=torch.float64)
    for grad in (False, True):
        with torch.set_grad_enabled(grad):
            out = m(rel, mask, noise=eps)
        for i, s in enumerate(scenes):
            ref = _plain_forward(m, s, eps[i])
            assert torch.allclose(out[i, :, : len(s)], ref, atol=1e-12)


def test_training_path_is_differentiable() -> None:
    m = _random_model()
    rel = _scene(5, 2).unsqueeze(0)
    tgt = torch.randn(1, 5, 12, 2, dtype=torch.float64) * 0.3
    loss, parts = social_loss(m(rel, num_samples=8), tgt)
    loss.backward()
    assert torch.isfinite(loss)
    assert all(np.isfinite(v) for v in parts.values())
    grads = [p.grad for p in m.parameters()]
    assert all(g is not None and torch.isfinite(g).all() for g in grads)


def test_displacements_to_positions() -> None:
    disp = torch.ones(2, 12, 2) * 0.5
    pos = displacements_to_positions(disp, torch.tensor([[1.0, 2.0], [0.0, 0.0]]))
    assert torch.allclose(pos[0, 0], torch.tensor([1.5, 2.5]))
    assert torch.allclose(pos[1, -1], torch.tensor([6.0, 6.0]))


def _forecaster() -> Forecaster:
    return Forecaster(_random_model("paper", seed=5))


def test_forecaster_shapes_dtype_and_edge_cases() -> None:
    fc = _forecaster()
    h = np.cumsum(np.full((6, 8, 2), 0.4), axis=1)
    out = fc.predict(h, 7, np.random.default_rng(0))
    assert out.shape == (6, 12, 7, 2) and out.dtype == np.float32
    assert fc.predict(np.zeros((0, 8, 2)), 4, 0).shape == (0, 12, 4, 2)
    one = fc.predict(h[:1], 3, 0)
    assert one.shape == (1, 12, 3, 2) and np.isfinite(one).all()


def test_forecaster_is_reproducible() -> None:
    fc = _forecaster()
    h = np.cumsum(np.random.default_rng(1).normal(size=(4, 8, 2)) * 0.3, axis=1)
    a = fc.predict(h, 10, np.random.default_rng(42))
    b = fc.predict(h, 10, np.random.default_rng(42))
    c = fc.predict(h, 10, np.random.default_rng(43))
    np.testing.assert_array_equal(a, b)
    assert not np.allclose(a, c)
    g1, g2 = torch.Generator().manual_seed(7), torch.Generator().manual_seed(7)
    np.testing.assert_array_equal(fc.predict(h, 5, g1), fc.predict(h, 5, g2))
    np.testing.assert_array_equal(fc.predict(h, 5, 3), fc.predict(h, 5, 3))


def test_forecaster_positions_start_from_last_observation() -> None:
    m = SocialImplicit()  # all-zero fused weights: zero displacement
    fc = Forecaster(m)
    h = np.cumsum(np.full((3, 8, 2), 0.3), axis=1)
    out = fc.predict(h, 2, 0)
    np.testing.assert_allclose(out, np.broadcast_to(h[:, -1][:, None, None], out.shape), atol=1e-6)


@pytest.mark.parametrize(
    ("bad", "match"),
    [
        (np.zeros((3, 7, 2)), "shape"),
        (np.zeros((3, 8)), "shape"),
        (np.zeros((3, 8, 3)), "shape"),
        (np.full((2, 8, 2), np.nan), "NaN"),
        (np.full((2, 8, 2), np.inf), "NaN"),
    ],
)
def test_forecaster_rejects_bad_input(bad: np.ndarray, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        _forecaster().predict(bad, 3, 0)


@pytest.mark.parametrize("use_numba", [True, False])
@pytest.mark.parametrize("zones", ["paper", "reference"])
@pytest.mark.parametrize("n", [1, 2, 3, 9, 40])
def test_forecaster_matches_plain_model(zones: str, n: int, use_numba: bool, monkeypatch) -> None:
    """The numpy/numba sampler (noise factored out of layer 1, cumulative sum folded into
    layer 2) gives the plain transcription's positions, in every zone mix and scene size."""
    import predictor.sampler

    monkeypatch.setattr(predictor.sampler, "USE_NUMBA", use_numba)
    m = _random_model(zones, seed=n)
    rel = _scene(n, n).numpy()
    hist = np.cumsum(rel, axis=1) + np.array([3.0, -2.0])
    gen = torch.Generator().manual_seed(11)
    out = Forecaster(m).predict(hist, 6, gen)  # float32
    eps = torch.randn(6, 2, generator=torch.Generator().manual_seed(11)).double()
    h64 = torch.from_numpy(hist)
    rel64 = torch.zeros_like(h64)
    rel64[:, 1:] = h64[:, 1:] - h64[:, :-1]
    with torch.no_grad():
        disp = _plain_forward(m.double(), rel64, eps)
    ref = torch.cumsum(disp, dim=-2) + h64[:, -1][None, :, None]
    ref = ref.numpy().transpose(1, 2, 0, 3)  # (N, 12, S, 2)
    np.testing.assert_allclose(out, ref, rtol=1e-5, atol=1e-4 * (1.0 + np.abs(ref).max()))


def test_forecaster_rejects_bad_sample_count_and_rng() -> None:
    h = np.zeros((2, 8, 2))
    with pytest.raises(ValueError, match="num_samples"):
        _forecaster().predict(h, 0, 0)
    with pytest.raises(ValueError, match="rng"):
        _forecaster().predict(h, 2, "seed")


def test_noise_sigmas_table() -> None:
    assert noise_sigmas_for("eth") == (0.175, 1.5, 4.0, 8.0)
    assert noise_sigmas_for("zara1") == (0.05, 1.0, 4.0, 8.0)


def test_official_checkpoint_loads_and_unused_cells_are_zero(real_data: None) -> None:
    fc = load_official("eth")
    assert fc.model.zones == "reference"
    for i in (1, 2, 3):
        c = fc.model.implicit_cells[i]
        assert c.noise_w.item() == c.global_w.item() == c.local_w.item() == 0.0
    assert fc.model.implicit_cells[0].global_w.item() != 0.0
    out = fc.predict(np.cumsum(np.full((5, 8, 2), 0.4), axis=1), 20, 0)
    assert out.shape == (5, 12, 20, 2) and np.isfinite(out).all()


def test_load_pretrained_missing_file_is_clear(tmp_path) -> None:
    from predictor.inference import load_pretrained

    with pytest.raises(FileNotFoundError, match="rebuild_weights"):
        load_pretrained("eth", path=tmp_path / "nope.pt")


@pytest.mark.parametrize("split", ["eth", "hotel", "univ", "zara1", "zara2"])
def test_shipped_weights_load_and_predict(split: str) -> None:
    from predictor.inference import load_pretrained

    fc = load_pretrained(split)
    assert fc.model.num_parameters() == 5836
    out = fc.predict(np.cumsum(np.full((3, 8, 2), 0.4), axis=1), 20, np.random.default_rng(0))
    assert out.shape == (3, 12, 20, 2) and np.isfinite(out).all()
    # the samples spread (the calibrated noise is on) and move forward on average
    assert out[:, -1].std(axis=1).min() > 0.01
    assert np.all(out[:, -1].mean(axis=1)[:, 0] > 3.2)
