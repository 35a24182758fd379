"""The online evaluation protocol: forecasts judged in the conditions the environment creates.

At **every annotation step** ``k`` of a recording, every pedestrian present at ``k`` whose next
12 positions (steps ``k+1 .. k+12``) are recorded is a *point*; its history is the last 8 frames
up to ``k`` with the frames before its track starts filled by the env's padding rule
(:func:`predictor.history.extrapolate_back`), and it is *binned* by how many frames were
actually observed (1 .. 8, 8 meaning "8 or more"). All points of one step form one *scene*
(forecast together, as the env does).

Per model and per bin (and pooled over all bins):

* best-of-``bon_samples`` ADE/FDE [m] averaged over points (the numbers of samples and the
  seed: a :class:`~predictor.evaluation.budget.SampleBudget`); with ``bon_draws`` = K > 1,
  each point's best-of-``bon_samples`` is averaged over K independent draws (a lower-variance
  estimate of the same expectation) and every bin also gets the standard error of its mean
  over the draws (``ade_se``, ``fde_se``: the sampling noise, the data being fixed);
* AMD/AMV from ``dist_samples`` samples, Table-1 reading (:func:`predictor.metrics.amd_amv`:
  BIC-selected GMM per point; per scene, AMD = mean Mahalanobis distance, AMV = largest
  eigenvalue of the scene-averaged GMM covariance [m^2]; then averaged over scenes, a bin's
  scene being the step's points of that bin);
* KDE NLL [nats] from the same samples (per scene, then over scenes);
* coverage at 50 % and 90 % from the same samples (:func:`predictor.metrics.gaussian_coverage`:
  the share of points and steps whose truth lies in the central region of that probability of
  the samples' Gaussian fit, pooled; a calibrated forecast gives 0.5 and 0.9, a wider one more).

Everything is vectorised over points; only the sampling loops over scenes.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from crowdenv.data import Recording
from predictor.evaluation.budget import DEFAULT_BUDGET, SampleBudget
from predictor.history import OBS_LEN, PRED_LEN, extrapolate_back
from predictor.metrics import KDE_CLIP
from predictor.metrics.coverage import DEFAULT_LEVELS

#: (histories (N, 8, 2) [m], num_samples, rng, observed frames (N,)) -> samples (N, 12, S, 2) [m]
SampleFn = Callable[[np.ndarray, int, np.random.Generator, np.ndarray], np.ndarray]
BINS = tuple(range(1, OBS_LEN + 1))  #: observed-frame bins (8 = 8 or more)


def _coverage_key(level: float) -> str:
    """Result key of a coverage level reported per bin (:data:`DEFAULT_LEVELS`): 0.5 -> "cover50"."""
    return f"cover{round(100 * level)}"


@dataclass(frozen=True)
class OnlinePoints:
    """All forecast points of some recordings, grouped by scene (= recording and step).

    ``histories`` (A, 8, 2) and ``futures`` (A, 12, 2) [m]; ``observed`` (A,) frames actually
    seen (1..8); ``scene`` (A,) scene index, non-decreasing; ``starts`` (n_scenes + 1,) so scene
    ``i`` is ``starts[i]:starts[i+1]``; ``step`` (n_scenes,) its annotation step.
    """

    histories: np.ndarray
    futures: np.ndarray
    observed: np.ndarray
    scene: np.ndarray
    starts: np.ndarray
    step: np.ndarray

    def __len__(self) -> int:
        return int(self.histories.shape[0])

    @property
    def num_scenes(self) -> int:
        return len(self.starts) - 1

    def every_nth_scene(self, n: int) -> OnlinePoints:
        """The points of every ``n``-th scene (``n`` >= 1), renumbered."""
        if n < 1:
            raise ValueError(f"n must be >= 1, got {n}")
        if n == 1:
            return self
        keep = np.arange(0, self.num_scenes, n)
        sel = np.isin(self.scene, keep)
        sizes = np.diff(self.starts)[keep]
        return OnlinePoints(
            self.histories[sel], self.futures[sel], self.observed[sel],
            np.repeat(np.arange(len(keep)), sizes),
            np.concatenate([[0], np.cumsum(sizes)]).astype(np.int64), self.step[keep],
        )

    def counts(self) -> dict[int, int]:
        """Points per observed-frame bin."""
        return {b: int((self.observed == b).sum()) for b in BINS}


def points_of_recording(
    rec: Recording, *, obs_len: int = OBS_LEN, pred_len: int = PRED_LEN
) -> OnlinePoints:
    """Every (step, pedestrian) point of one recording (see the module docstring)."""
    _, pos, present = rec.dense()
    k_steps, n_ped = present.shape
    # frames observed so far in the current run of presence (capped at obs_len)
    run = np.zeros((k_steps, n_ped), dtype=np.int64)
    acc = np.zeros(n_ped, dtype=np.int64)
    for k in range(k_steps):
        acc = np.where(present[k], acc + 1, 0)
        run[k] = acc
    # future complete: present at k+1 .. k+pred_len
    csum = np.concatenate([np.zeros((1, n_ped), np.int64), np.cumsum(present, 0)])
    fut = np.zeros((k_steps, n_ped), dtype=bool)
    if k_steps > pred_len:
        ks = np.arange(k_steps - pred_len)
        fut[ks] = (csum[ks + pred_len + 1] - csum[ks + 1]) == pred_len
    ok = present & fut
    ks, js = np.nonzero(ok)  # sorted by step, then pedestrian column (= id order)
    observed = np.minimum(run[ks, js], obs_len)
    win = ks[:, None] + np.arange(-obs_len + 1, 1)[None, :]  # (A, obs_len) steps
    hist = pos[np.clip(win, 0, k_steps - 1), js[:, None]]
    hist = extrapolate_back(hist, obs_len - observed)
    fsteps = ks[:, None] + np.arange(1, pred_len + 1)[None, :]
    futures = pos[fsteps, js[:, None]]
    step_ids, scene = np.unique(ks, return_inverse=True)
    starts = np.concatenate([[0], np.cumsum(np.bincount(scene, minlength=len(step_ids)))])
    return OnlinePoints(hist, futures, observed, scene.astype(np.int64), starts.astype(np.int64),
                        step_ids.astype(np.int64))


def concat_points(parts: Sequence[OnlinePoints]) -> OnlinePoints:
    """Points of several recordings as one set (scene indices renumbered)."""
    if not parts:
        raise ValueError("concat_points needs at least one part")
    offs = np.cumsum([0] + [p.num_scenes for p in parts])
    aoffs = np.cumsum([0] + [len(p) for p in parts])
    return OnlinePoints(
        np.concatenate([p.histories for p in parts]),
        np.concatenate([p.futures for p in parts]),
        np.concatenate([p.observed for p in parts]),
        np.concatenate([p.scene + o for p, o in zip(parts, offs, strict=False)]),
        np.concatenate([parts[0].starts[:1]]
                       + [p.starts[1:] + a for p, a in zip(parts, aoffs, strict=False)]),
        np.concatenate([p.step for p in parts]),
    )


# ----------------------------------------------------------------------------- sampling
def sample_scenes(
    points: OnlinePoints, sample: SampleFn, num_samples: int, rng: np.random.Generator,
    scenes: np.ndarray | None = None,
) -> np.ndarray:
    """Samples (A', 12, S, 2) float32 [m] of the points of ``scenes`` (default all), one
    ``sample`` call per scene (everyone present at a step is forecast together)."""
    ids = np.arange(points.num_scenes) if scenes is None else np.asarray(scenes)
    out = []
    for i in ids:
        a, b = points.starts[i], points.starts[i + 1]
        smp = sample(points.histories[a:b], num_samples, rng, points.observed[a:b])
        out.append(np.asarray(smp, dtype=np.float32))
    if not out:
        return np.zeros((0, PRED_LEN, num_samples, 2), dtype=np.float32)
    return np.concatenate(out)


# ------------------------------------------------------------------------------ metrics
@dataclass
class PointMetrics:
    """Per-point values: best-of-N ADE/FDE [m] (A,), Mahalanobis distances md (A, T), GMM
    covariances cov (A, T, 2, 2) [m^2], clipped KDE NLL (A, T) [nats] (NaN if degenerate) and
    the Mahalanobis distance from the samples' Gaussian fit, for coverage (A, T) (None: no
    coverage)."""

    ade: np.ndarray
    fde: np.ndarray
    md: np.ndarray
    cov: np.ndarray
    nll: np.ndarray
    gauss_md: np.ndarray | None = None


def best_of_n(futures: np.ndarray, samples: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Best-of-S ADE and FDE [m] per point: futures (A, T, 2), samples (A, T, S, 2)."""
    err = np.sqrt(((samples - futures[:, :, None, :]) ** 2).sum(-1))  # (A, T, S)
    return err.mean(1).min(-1), err[:, -1].min(-1)


def distribution_metrics(
    futures: np.ndarray, samples: np.ndarray, *, seed: int = 0, max_components: int = 4,
    chunk: int = 512,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(md (A, T), cov (A, T, 2, 2) [m^2], clipped NLL (A, T), Gaussian-fit distance (A, T))
    of samples (A, T, S, 2)."""
    from predictor.metrics import amd_amv, gaussian_distance, kde_log_density

    n, t = futures.shape[:2]
    md = np.full((n, t), np.nan)
    cov = np.zeros((n, t, 2, 2))
    nll = np.full((n, t), np.nan)
    gauss = np.full((n, t), np.nan)
    for q, a in enumerate(range(0, n, chunk)):
        b = min(a + chunk, n)
        g = futures[a:b].transpose(1, 0, 2).astype(np.float64)  # (T, n', 2): one "scene"
        s = samples[a:b].transpose(1, 0, 2, 3).astype(np.float64)
        r = amd_amv(g, s, seed=seed + q, max_components=max_components, reading="table1")
        md[a:b] = r.md.T
        cov[a:b] = r.cov.transpose(1, 0, 2, 3)
        logp = kde_log_density(g, s).T
        nll[a:b] = -np.maximum(logp, KDE_CLIP)
        gauss[a:b] = gaussian_distance(g, s).T
    return md, cov, nll, gauss


def _largest_eig(c: np.ndarray) -> np.ndarray:
    """Largest eigenvalue of symmetric 2x2 matrices (..., 2, 2)."""
    a, b, d = c[..., 0, 0], c[..., 0, 1], c[..., 1, 1]
    return 0.5 * (a + d) + np.sqrt(0.25 * (a - d) ** 2 + b * b)


def aggregate(
    pm: PointMetrics, scene: np.ndarray, select: np.ndarray
) -> dict[str, float]:
    """Metrics of the points ``select`` (A,) bool: ADE/FDE averaged over points; AMD, AMV and
    KDE per scene (the selected points of one step) and then averaged over scenes."""
    n = int(select.sum())
    out: dict[str, float] = {"count": float(n)}
    if n == 0:
        return {**out, "scenes": 0.0, "ade": np.nan, "fde": np.nan, "amd": np.nan,
                "amv": np.nan, "kde": np.nan,
                **{_coverage_key(q): np.nan for q in DEFAULT_LEVELS}}
    sc = scene[select]
    uniq, inv = np.unique(sc, return_inverse=True)
    m = len(uniq)
    t = pm.md.shape[1]
    per = np.bincount(inv, minlength=m) * t  # points x steps per scene
    scene_amd = np.bincount(inv, weights=pm.md[select].sum(1), minlength=m) / per
    csum = np.stack([
        np.bincount(inv, weights=pm.cov[select][:, :, i, j].sum(1), minlength=m)
        for i in range(2) for j in range(2)
    ], -1).reshape(m, 2, 2) / per[:, None, None]
    scene_amv = _largest_eig(csum)
    nll = pm.nll[select]
    fin = np.isfinite(nll)
    kn = np.bincount(inv, weights=fin.sum(1), minlength=m)
    ks = np.bincount(inv, weights=np.where(fin, nll, 0.0).sum(1), minlength=m)
    with np.errstate(invalid="ignore", divide="ignore"):
        scene_kde = ks / kn
    cover = {_coverage_key(q): np.nan for q in DEFAULT_LEVELS}
    if pm.gauss_md is not None and np.isfinite(pm.gauss_md[select]).any():
        from predictor.metrics import coverage_of_distances

        got = coverage_of_distances(pm.gauss_md[select], DEFAULT_LEVELS)
        cover = {_coverage_key(q): v for q, v in got.items()}
    return {
        **out,
        "scenes": float(m),
        "ade": float(pm.ade[select].mean()),
        "fde": float(pm.fde[select].mean()),
        "amd": float(scene_amd.mean()),
        "amv": float(scene_amv.mean()),
        "kde": float(np.nanmean(scene_kde)) if np.isfinite(scene_kde).any() else np.nan,
        **cover,
    }


def evaluate_online(
    points: OnlinePoints,
    sample: SampleFn,
    budget: SampleBudget = DEFAULT_BUDGET,
    *,
    bon_draws: int = 1,
    max_components: int = 4,
    chunk_agents: int = 2048,
) -> dict[str, dict[str, float]]:
    """Per-bin (keys "1" .. "8") and pooled ("all") metrics of one model on ``points``.

    ``bon_draws`` independent best-of-``budget.bon_samples`` draws per point, drawn one after
    the other from one generator (the first is the ``bon_draws = 1`` result); ADE/FDE are their
    mean and, for ``bon_draws`` > 1, ``ade_se``/``fde_se`` the standard errors of each bin's
    mean over the draws (NaN for one draw). ``budget.dist_samples = 0`` skips AMD/AMV/KDE (NaN).
    Samples for the distribution metrics are drawn in chunks of about ``chunk_agents`` points
    (memory: A x 12 x S x 2 float32).
    """
    if bon_draws < 1:
        raise ValueError(f"bon_draws must be >= 1, got {bon_draws}")
    rng = np.random.default_rng(budget.seed)
    draws = [best_of_n(points.futures, sample_scenes(points, sample, budget.bon_samples, rng))
             for _ in range(bon_draws)]
    ade_d = np.stack([d[0] for d in draws])  # (K, A) [m]
    fde_d = np.stack([d[1] for d in draws])
    ade, fde = ade_d.mean(0), fde_d.mean(0)
    n, t = points.futures.shape[:2]
    md = np.full((n, t), np.nan)
    cov = np.zeros((n, t, 2, 2))
    nll = np.full((n, t), np.nan)
    gauss = np.full((n, t), np.nan)
    if budget.dist_samples > 0:
        drng = np.random.default_rng([budget.seed, 1])
        i = 0
        q = 0
        while i < points.num_scenes:
            j = i + 1
            while j < points.num_scenes and points.starts[j + 1] - points.starts[i] <= chunk_agents:
                j += 1
            a, b = points.starts[i], points.starts[j]
            s = sample_scenes(points, sample, budget.dist_samples, drng, np.arange(i, j))
            md[a:b], cov[a:b], nll[a:b], gauss[a:b] = distribution_metrics(
                points.futures[a:b], s, seed=budget.seed + q, max_components=max_components
            )
            i, q = j, q + 1
    pm = PointMetrics(ade, fde, md, cov, nll, gauss)
    selections = {str(b): points.observed == b for b in BINS}
    selections["all"] = np.ones(n, dtype=bool)
    res = {}
    for key, sel in selections.items():
        res[key] = aggregate(pm, points.scene, sel)
        res[key]["ade_se"] = draw_standard_error(ade_d, sel)
        res[key]["fde_se"] = draw_standard_error(fde_d, sel)
    return res


def draw_standard_error(values: np.ndarray, select: np.ndarray) -> float:
    """Standard error [m] of the mean over the points ``select`` (A,) bool, from the spread of
    that mean across independent draws ``values`` (K, A); NaN for K < 2 or no point."""
    k = values.shape[0]
    if k < 2 or not select.any():
        return float("nan")
    return float(values[:, select].mean(1).std(ddof=1) / np.sqrt(k))


def compare_bins(
    ours: dict[str, dict[str, float]], reference: dict[str, dict[str, float]],
    bins: Sequence[str] = tuple(str(b) for b in BINS[1:]),
) -> dict[str, dict[str, float]]:
    """Per bin: ``ours`` minus ``reference`` best-of-N ADE and FDE [m] (negative: ours better),
    each with its standard error from the two results' draw errors (independent draws) and the
    ratio z = difference / error (NaN without repeated draws). Both are
    :func:`evaluate_online` results of the same points."""
    out = {}
    for b in bins:
        row = {}
        for m in ("ade", "fde"):
            diff = ours[b][m] - reference[b][m]
            se = float(np.hypot(ours[b].get(f"{m}_se", np.nan), reference[b].get(f"{m}_se", np.nan)))
            row[f"d_{m}"] = float(diff)
            row[f"d_{m}_se"] = se
            row[f"z_{m}"] = float(diff / se) if se > 0 else float("nan")
        out[b] = row
    return out


def load_points(split: str, part: str = "test") -> OnlinePoints:
    """Points of ``split``: ``part="test"`` = the held-out scene's whole recordings, the ones
    its env replays (:data:`crowdenv.data.SCENE_RECORDINGS`); ``"val"`` = the split's
    validation files (``eth_ucy/<split>/val/*.txt``, for choosing checkpoints and noise)."""
    from crowdenv.data import SCENE_RECORDINGS, load_recording, read_trajectories, split_files

    if part == "test":
        if split not in SCENE_RECORDINGS:
            raise ValueError(f"unknown split {split!r}; expected one of {tuple(SCENE_RECORDINGS)}")
        recs = [load_recording(name) for name in SCENE_RECORDINGS[split]]
    elif part == "val":
        recs = [read_trajectories(f) for f in split_files(split, "val")]
    else:
        raise ValueError(f"part must be 'test' or 'val', got {part!r}")
    return concat_points([points_of_recording(r) for r in recs])
