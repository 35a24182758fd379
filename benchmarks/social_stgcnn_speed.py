"""Social-STGCNN on one CPU core: our forecaster against a reference that follows the authors'
code, same released weights, same inputs, in the same run.

    python benchmarks/social_stgcnn_speed.py [--split eth] [--samples 20] [--repeats 200]

The reference (written here from reading the authors' public repository, not copied) mirrors

* their model: per-layer modules named as theirs (so the released state dict loads into it
  strictly): a graph convolution module (1x1 convolution, then the per-step product with the
  graph by ``einsum("nctv,tvw->nctw")``), an ST-GCN block with its ``tcn`` sequence (batch norm,
  PReLU, temporal convolution, batch norm, dropout 0) and residual sequence, then the TXP-CNN
  convolutions and PReLUs in module lists, run with their ``view`` reshapes and their residual
  loop;
* their graph construction: a Python double loop over agents per step for the inverse
  distances between displacements, then the normalised Laplacian per step;
* their test script's sampling: a ``torch.distributions.MultivariateNormal`` built from the
  means and 2x2 covariances of every step and agent, ``sample()`` called once per sample, and
  each sample turned into absolute positions by a loop over steps and agents.

For N = 2, 6, 20 agents it prints the median time [ms] of the forward alone (the same V, A) and
of the whole prediction from absolute positions (graph, forward, S samples), ours and the
reference's, their ratio (reference / ours: above 1, ours is faster), and the largest difference
of the two forwards (the weights agree). ``--accuracy eth hotel`` also prints, per split, the
best-of-S ADE/FDE [m] (per pedestrian, as the authors' test script) of both samplers on every test
window of the split, for ``--seeds`` seeds: the reference's sampling gives our figures.
"""

from __future__ import annotations

import argparse
import time
from functools import partial

import _single_core  # noqa: F401  (must come first)
import numpy as np
import torch
import torch.distributions.multivariate_normal as mvn
from torch import nn

from crowdenv.data import social_stgcnn_checkpoint_path
from predictor.social_stgcnn import SocialStgcnnForecaster, load_social_stgcnn, scene_graph
from predictor.windows import SceneSet, load_scenes


class ReferenceGraphConv(nn.Module):
    """The authors' graph convolution: 1x1 convolution, then per step ``x_t @ A_t``."""

    def __init__(self, c_in: int, c_out: int, steps: int) -> None:
        super().__init__()
        self.steps = steps
        self.conv = nn.Conv2d(c_in, c_out, kernel_size=(1, 1))

    def forward(self, x: torch.Tensor, a: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        assert a.size(0) == self.steps
        return torch.einsum("nctv,tvw->nctw", (self.conv(x), a)).contiguous(), a


class ReferenceStGcn(nn.Module):
    """The authors' ST-GCN block: ``gcn``, ``tcn`` sequence, ``residual`` sequence, ``prelu``."""

    def __init__(self, c_in: int, c_out: int, kernel: int, steps: int) -> None:
        super().__init__()
        self.gcn = ReferenceGraphConv(c_in, c_out, steps)
        self.tcn = nn.Sequential(nn.BatchNorm2d(c_out), nn.PReLU(),
                                 nn.Conv2d(c_out, c_out, (kernel, 1), (1, 1), ((kernel - 1) // 2, 0)),
                                 nn.BatchNorm2d(c_out), nn.Dropout(0.0, inplace=True))
        self.residual = nn.Sequential(nn.Conv2d(c_in, c_out, kernel_size=1, stride=(1, 1)),
                                      nn.BatchNorm2d(c_out))
        self.prelu = nn.PReLU()

    def forward(self, x: torch.Tensor, a: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        res = self.residual(x)
        x, a = self.gcn(x, a)
        return self.prelu(self.tcn(x) + res), a


class ReferenceSocialStgcnn(nn.Module):
    """The authors' network with the released configuration (1 ST-GCN, 5 TXP-CNN)."""

    def __init__(self, n_stgcnn: int = 1, n_txpcnn: int = 5, t_obs: int = 8, t_pred: int = 12) -> None:
        super().__init__()
        self.n_stgcnn, self.n_txpcnn = n_stgcnn, n_txpcnn
        self.st_gcns = nn.ModuleList([ReferenceStGcn(2, 5, 3, t_obs)]
                                     + [ReferenceStGcn(5, 5, 3, t_obs) for _ in range(1, n_stgcnn)])
        self.tpcnns = nn.ModuleList([nn.Conv2d(t_obs, t_pred, 3, padding=1)]
                                    + [nn.Conv2d(t_pred, t_pred, 3, padding=1) for _ in range(1, n_txpcnn)])
        self.tpcnn_ouput = nn.Conv2d(t_pred, t_pred, 3, padding=1)
        self.prelus = nn.ModuleList([nn.PReLU() for _ in range(n_txpcnn)])

    def forward(self, v: torch.Tensor, a: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        for k in range(self.n_stgcnn):
            v, a = self.st_gcns[k](v, a)
        v = v.view(v.shape[0], v.shape[2], v.shape[1], v.shape[3])
        v = self.prelus[0](self.tpcnns[0](v))
        for k in range(1, self.n_txpcnn - 1):
            v = self.prelus[k](self.tpcnns[k](v)) + v
        v = self.tpcnn_ouput(v)
        return v.view(v.shape[0], v.shape[2], v.shape[1], v.shape[3]), a


def reference_graph(positions: np.ndarray) -> tuple[torch.Tensor, torch.Tensor]:
    """V (1, 2, 8, N) and A (8, N, N) float32 the authors' way: loops over steps and agent pairs."""
    rel = np.zeros_like(positions)
    rel[:, 1:] = positions[:, 1:] - positions[:, :-1]
    rel = rel.astype(np.float32)
    n, steps = positions.shape[:2]
    v = np.zeros((steps, n, 2))
    a = np.zeros((steps, n, n))
    for s in range(steps):
        for h in range(n):
            v[s, h] = rel[h, s]
            a[s, h, h] = 1.0
            for k in range(h + 1, n):
                norm = float(np.sqrt(((rel[h, s] - rel[k, s]) ** 2).sum()))
                a[s, h, k] = a[s, k, h] = 0.0 if norm == 0 else 1.0 / norm
        scale = 1.0 / np.sqrt(a[s].sum(axis=1))
        a[s] = np.eye(n) - scale[:, None] * a[s] * scale[None, :]
    v_t = torch.from_numpy(v).float().permute(2, 0, 1).unsqueeze(0)
    return v_t, torch.from_numpy(a).float()


def reference_predict(model: ReferenceSocialStgcnn, positions: np.ndarray, samples: int) -> np.ndarray:
    """(S, 12, N, 2) absolute positions [m] as the authors' test script samples them."""
    v, a = reference_graph(positions)
    with torch.no_grad():
        out, _ = model(v, a)
    out = out.permute(0, 2, 3, 1).squeeze(0)  # (12, N, 5)
    sx, sy, corr = torch.exp(out[:, :, 2]), torch.exp(out[:, :, 3]), torch.tanh(out[:, :, 4])
    cov = torch.zeros(out.shape[0], out.shape[1], 2, 2)
    cov[:, :, 0, 0] = sx * sx
    cov[:, :, 0, 1] = cov[:, :, 1, 0] = corr * sx * sy
    cov[:, :, 1, 1] = sy * sy
    dist = mvn.MultivariateNormal(out[:, :, 0:2], cov)
    last = positions[:, -1]
    result = []
    for _ in range(samples):
        rel = dist.sample().numpy()
        absolute = np.zeros_like(rel)
        for s in range(rel.shape[0]):
            for ped in range(rel.shape[1]):
                absolute[s, ped] = rel[: s + 1, ped].sum(axis=0) + last[ped]
        result.append(absolute)
    return np.stack(result)


def _median_ms(fn, repeats: int) -> float:  # type: ignore[no-untyped-def]
    for _ in range(max(repeats // 10, 3)):
        fn()
    times = np.empty(repeats)
    for i in range(repeats):
        t0 = time.perf_counter()
        fn()
        times[i] = time.perf_counter() - t0
    return float(np.median(times) * 1e3)


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--split", default="eth")
    p.add_argument("--samples", type=int, default=20)
    p.add_argument("--repeats", type=int, default=200)
    p.add_argument("--agents", type=int, nargs="+", default=[2, 6, 20])
    p.add_argument("--accuracy", nargs="*", default=[], metavar="SPLIT")
    p.add_argument("--seeds", type=int, default=3)
    a = p.parse_args(argv)
    torch.set_num_threads(1)
    ours, reference = _models(a.split)
    rng = np.random.default_rng(0)
    print(f"Social-STGCNN ({a.split} weights), S = {a.samples}, one core; median ms over {a.repeats}")
    print(f"{'N':>3} {'forward ours':>13} {'reference':>10} {'ratio':>6} {'max |diff|':>11} "
          f"{'predict ours':>13} {'reference':>10} {'ratio':>6}")
    for n in a.agents:
        positions = np.cumsum(rng.normal(0.0, 0.4, (n, 8, 2)), axis=1) + rng.uniform(-5, 5, (n, 1, 2))
        f_ours, f_ref, diff, p_ours, p_ref = compare(ours, reference, positions, a.samples, a.repeats)
        print(f"{n:>3} {f_ours:13.3f} {f_ref:10.3f} {f_ref / f_ours:5.2f}x {diff:11.1e} "
              f"{p_ours:13.3f} {p_ref:10.3f} {p_ref / p_ours:5.1f}x", flush=True)
    for split in a.accuracy:
        ours, reference = _models(split)
        scenes = load_scenes(split, "test")
        for seed in range(a.seeds):
            torch.manual_seed(seed)
            gen = np.random.default_rng(seed)
            rows = [best_of_n(scenes, partial(_our_samples, ours, a.samples, gen)),
                    best_of_n(scenes, partial(reference_predict, reference, samples=a.samples))]
            print(f"{split} seed {seed}: best-of-{a.samples} ADE/FDE ours {rows[0][0]:.3f}/{rows[0][1]:.3f}, "
                  f"reference sampling {rows[1][0]:.3f}/{rows[1][1]:.3f} ({len(scenes)} windows)", flush=True)


def _our_samples(forecaster: SocialStgcnnForecaster, samples: int, rng: np.random.Generator,
                 histories: np.ndarray) -> np.ndarray:
    """(S, 12, N, 2) [m] from our ``predict`` (the reference's layout)."""
    return forecaster.predict(histories, samples, rng).transpose(2, 1, 0, 3)


def _models(split: str) -> tuple[SocialStgcnnForecaster, ReferenceSocialStgcnn]:
    """Our forecaster and the reference network, both with the released weights of ``split``."""
    state = torch.load(social_stgcnn_checkpoint_path(split), map_location="cpu", weights_only=True)
    reference = ReferenceSocialStgcnn()
    reference.load_state_dict(state)  # strict: the authors' module names
    return load_social_stgcnn(split), reference.eval()


def best_of_n(scenes: SceneSet, sample) -> tuple[float, float]:  # type: ignore[no-untyped-def]
    """Per-pedestrian best-of-S ADE and FDE [m] over every window of ``scenes``; ``sample`` maps
    histories (N, 8, 2) to samples (S, 12, N, 2) [m]."""
    ade: list[np.ndarray] = []
    fde: list[np.ndarray] = []
    for q in range(len(scenes)):
        pos = scenes.scene(q)
        err = np.linalg.norm(sample(pos[:, :8]) - pos[None, :, 8:].transpose(0, 2, 1, 3), axis=-1)
        ade.append(err.mean(axis=1).min(axis=0))
        fde.append(err[:, -1].min(axis=0))
    return float(np.concatenate(ade).mean()), float(np.concatenate(fde).mean())


def compare(ours: SocialStgcnnForecaster, reference: ReferenceSocialStgcnn, positions: np.ndarray,
            samples: int, repeats: int) -> tuple[float, float, float, float, float]:
    """(forward ours, forward reference [ms], their largest difference, predict ours, predict
    reference [ms]) on one scene's positions (N, 8, 2) [m]."""
    v_np, a_np = scene_graph(positions)
    v_ours, graph = torch.from_numpy(v_np), torch.from_numpy(a_np)
    v_ref = v_ours.permute(2, 0, 1).unsqueeze(0)  # their (batch, features, steps, agents)
    gen = np.random.default_rng(1)
    torch.manual_seed(1)
    with torch.no_grad():
        diff = float((ours.model(v_ours, graph) - reference(v_ref, graph)[0][0].permute(1, 2, 0)).abs().max())
        f_ours = _median_ms(lambda: ours.model(v_ours, graph), repeats)
        f_ref = _median_ms(lambda: reference(v_ref, graph), repeats)
    p_ours = _median_ms(lambda: ours.predict(positions, samples, gen), repeats)
    p_ref = _median_ms(lambda: reference_predict(reference, positions, samples), max(repeats // 4, 5))
    return f_ours, f_ref, diff, p_ours, p_ref

if __name__ == "__main__":
    main()
