"""Table-1 style evaluation of Social-Implicit on the ETH/UCY test parts (and Table 2: SDD).

    python -m predictor.evaluate --split eth            # one split
    python -m predictor.evaluate --split all            # all five and the mean
    python -m predictor.evaluate --split sdd            # the paper's Table 2 (official only)

For every split and model (our shipped weights and the authors' checkpoints side by side, or any
plug-in forecaster), with the published row of each model that has one
(:mod:`predictor.evaluation.paper`):
best-of-20 ADE/FDE [m], and AMD/AMV and KDE NLL from 1000 samples, using
:mod:`predictor.metrics` (``best_of_n_ade_fde``, ``amd_amv``, ``kde_nll``). All metrics are
pooled over every test agent (and step) of the split, like the authors' scripts. Writes
``<out>/table1.json`` and ``<out>/table1.md`` and prints the markdown table.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import math
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from crowdenv.data.catalog import SDD_SPLIT
from predictor.contract import ForecasterProtocol, check_forecast
from predictor.evaluation.budget import DEFAULT_BUDGET, SampleBudget
from predictor.evaluation.paper import paper_rows
from predictor.history import OBS_LEN
from predictor.inference import Forecaster, load_official, load_pretrained
from predictor.model import SocialImplicit
from predictor.plugins import is_plugin, make_plugin, split_outside_brackets, unknown_forecaster_message
from predictor.windows import SceneSet, load_scenes, prepare_batch

KEYS = ("ade", "fde", "amd", "amv", "kde")
_EVAL_VERSION = 1


def _metric_functions() -> tuple[Callable, Callable, str]:
    """(best-of-N, per-scene AMD/AMV/KDE, source), all from :mod:`predictor.metrics`."""
    from predictor.metrics import amd_amv, best_of_n_ade_fde, kde_nll

    def scene_dist(
        gt: np.ndarray, samples: np.ndarray, mask: np.ndarray, seed: int
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        r = amd_amv(gt, samples, mask=mask, seed=seed, reading="table1")
        kde = np.array([kde_nll(gt[i], samples[i], mask=mask[i]) for i in range(len(gt))])
        return np.asarray(r.scene_amd), np.asarray(r.scene_amv), kde

    return best_of_n_ade_fde, scene_dist, "predictor.metrics"


# ------------------------------------------------------------------------------ sampling
@torch.no_grad()
def iter_samples(
    model: SocialImplicit,
    scenes: SceneSet,
    num_samples: int,
    *,
    seed: int = 0,
    max_agents: int = 256,
    scene_stride: int = 1,
) -> Iterator[tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """Batches of scenes: gt (B, T, Nmax, 2), samples (B, T, Nmax, S, 2) future positions [m]
    and the agent mask (B, Nmax).

    Scenes (every ``scene_stride``-th) are batched up to ``max_agents`` agents; the noise is
    drawn from one torch generator seeded with ``seed``.
    """
    gen = torch.Generator().manual_seed(seed)
    model.eval()
    ids = list(range(0, len(scenes), scene_stride))
    sizes = scenes.sizes()
    i = 0
    while i < len(ids):
        j, count = i, 0
        while j < len(ids) and (j == i or count + sizes[ids[j]] <= max_agents):
            count += int(sizes[ids[j]])
            j += 1
        batch = [scenes.scene(q) for q in ids[i:j]]
        obs_rel, tgt_rel, mask, last = prepare_batch(batch)
        pred = model(obs_rel, mask, num_samples, generator=gen)  # (B, S, N, T, 2)
        pos = torch.cumsum(pred.double(), -2) + last.double()[:, None, :, None]
        gt = torch.cumsum(tgt_rel.double(), -2) + last.double()[:, :, None]  # (B, N, T, 2)
        m = mask.numpy()
        smp = pos.permute(0, 3, 2, 1, 4).numpy()  # (B, T, N, S, 2)
        smp[~np.broadcast_to(m[:, None], smp.shape[:3])] = 0.0
        yield gt.permute(0, 2, 1, 3).numpy(), smp, m
        i = j


def iter_forecaster_samples(
    forecaster: ForecasterProtocol, scenes: SceneSet, num_samples: int, *, name: str = "forecaster",
    seed: int = 0, scene_stride: int = 1,
) -> Iterator[tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """What :func:`iter_samples` yields, one scene at a time, from any forecaster's ``predict``
    (absolute histories of the scene's agents, every draw from one generator seeded with
    ``seed``; each output checked against the contract, naming ``name``)."""
    rng = np.random.default_rng(seed)
    for q in range(0, len(scenes), scene_stride):
        pos = scenes.scene(q).astype(np.float64)  # (N, 20, 2) [m]
        out = forecaster.predict(pos[:, :OBS_LEN], num_samples, rng, observed=None)
        smp = check_forecast(out, len(pos), num_samples, name).astype(np.float64)
        gt = pos[:, OBS_LEN:]  # (N, 12, 2)
        yield gt.transpose(1, 0, 2)[None], smp.transpose(1, 0, 2, 3)[None], np.ones((1, len(pos)), bool)


@dataclass
class SplitResult:
    """Metrics of one model on one split: ADE/FDE pooled over agents (best of N), AMD/AMV/KDE
    per scene and then averaged over scenes (as the paper's evaluation)."""

    ade: float
    fde: float
    amd: float
    amv: float
    kde: float
    agents: int
    scenes: int
    seconds: float

    def row(self) -> tuple[float, ...]:
        return (self.ade, self.fde, self.amd, self.amv, self.kde)


def evaluate_model(
    model: SocialImplicit | ForecasterProtocol,
    scenes: SceneSet,
    budget: SampleBudget = DEFAULT_BUDGET,
    *,
    shift: float = 0.0,
    with_distribution: bool = True,
    scene_stride: int = 1,
    name: str = "forecaster",
) -> SplitResult:
    """Best-of-``budget.bon_samples`` ADE/FDE and AMD/AMV/KDE from ``budget.dist_samples``
    samples, seeded by ``budget.seed``, of the Social-Implicit ``model`` or of any forecaster
    (a plug-in, called as the contract says and named ``name`` in errors).

    ``shift`` [m] is added to every sample's x and y (the paper's shift experiment,
    ``experiments/shift_sensitivity.py``);
    ``scene_stride`` > 1 uses every n-th test scene for AMD/AMV/KDE only (to save time).
    """
    bon, scene_dist, _ = _metric_functions()
    if isinstance(model, SocialImplicit):
        draw = iter_samples
    else:
        def draw(_: object, scenes: SceneSet, num_samples: int, *, seed: int = 0,
                 max_agents: int = 0, scene_stride: int = 1) -> Iterator:
            return iter_forecaster_samples(model, scenes, num_samples, seed=seed,
                                           scene_stride=scene_stride, name=name)
    t0 = time.perf_counter()
    ade_sum = fde_sum = 0.0
    agents = 0
    for gt, smp, m in draw(model, scenes, budget.bon_samples, seed=budget.seed):
        a, f = bon(gt, smp + shift, mask=m)
        n = int(m.sum())
        ade_sum += a * n
        fde_sum += f * n
        agents += n
    amd = amv = kd = math.nan
    n_scenes = 0
    if with_distribution and budget.dist_samples > 0:
        amds, amvs, kdes = [], [], []
        for q, (gt, smp, m) in enumerate(
            draw(model, scenes, budget.dist_samples, seed=budget.seed + 1, max_agents=64,
                 scene_stride=scene_stride)
        ):
            d_amd, d_amv, d_kde = scene_dist(gt, smp + shift * m[:, None, :, None, None], m,
                                             budget.seed + q)
            amds.append(d_amd)
            amvs.append(d_amv)
            kdes.append(d_kde)
        amd_a, amv_a, kde_a = (np.concatenate(x) for x in (amds, amvs, kdes))
        amd, amv, kd = float(np.nanmean(amd_a)), float(np.nanmean(amv_a)), float(np.nanmean(kde_a))
        n_scenes = len(amd_a)
    return SplitResult(
        ade_sum / agents, fde_sum / agents, amd, amv, kd, agents, n_scenes,
        time.perf_counter() - t0,
    )


def _fmt(row: tuple[float, ...] | None) -> str:
    if row is None:
        return "-"
    ade, fde, amd, amv, kde = row
    return f"{ade:.2f}/{fde:.2f}<br>{amd:.2f}/{amv:.3f}<br>{kde:.2f}"


def markdown_table(results: dict[str, dict[str, tuple[float, ...]]], splits: list[str]) -> str:
    """Rows = models, columns = splits (+ mean, (AMD+AMV)/2) as in the paper's Table 1."""
    cols = list(splits) + (["mean"] if len(splits) > 1 else [])
    head = "| model | " + " | ".join(cols) + " | (AMD+AMV)/2 |"
    lines = [
        "Cells: ADE/FDE (best of 20) [m], AMD/AMV (1000 samples), KDE NLL [nats].",
        "",
        head,
        "|" + "---|" * (len(cols) + 2),
    ]
    for name, per in results.items():
        cells = [_fmt(per.get(c)) for c in cols]
        last = per.get(cols[-1])
        score = f"{0.5 * (last[2] + last[3]):.2f}" if last is not None else "-"
        lines.append(f"| {name} | " + " | ".join(cells) + f" | {score} |")
    return "\n".join(lines) + "\n"


def _cache_key(name: str, split: str, model: SocialImplicit, a: argparse.Namespace,
               source: str, stride: int) -> str:
    """Hash of everything a result depends on: the weights and the settings."""
    h = hashlib.sha256()
    for v in model.state_dict().values():
        h.update(v.detach().to(torch.float64).numpy().tobytes())
    h.update(json.dumps([name, split, model.zones, a.bon_samples, a.dist_samples, a.seed,
                         stride, source, _EVAL_VERSION]).encode())
    return h.hexdigest()[:16]


def _print_row(name: str, split: str, d: dict) -> None:
    print(f"{name:8s} {split:6s} ADE/FDE {d['ade']:.3f}/{d['fde']:.3f}  AMD/AMV "
          f"{d['amd']:.3f}/{d['amv']:.3f}  KDE {d['kde']:.2f}  ({d['agents']} agents; "
          f"AMD/AMV/KDE on {d.get('scenes', '?')} of {d.get('test_scenes', '?')} scenes; "
          f"{d['seconds']:.0f} s)", flush=True)


def _plugin_row(name: str, split: str, a: argparse.Namespace) -> dict:
    """The Table-1 metrics of plug-in forecaster ``name`` (built for ``split``)."""
    fc = make_plugin(name, split=split)
    scenes = load_scenes(split, "test")
    stride = a.scene_stride
    if a.max_dist_scenes > 0:
        stride = max(stride, math.ceil(len(scenes) / a.max_dist_scenes))
    r = evaluate_model(fc, scenes, SampleBudget.from_args(a), scene_stride=stride, name=name)
    return {**dict(zip(KEYS, r.row(), strict=True)), "agents": r.agents, "scenes": r.scenes,
            "scene_stride": stride, "test_scenes": len(scenes), "seconds": round(r.seconds, 1)}


def run_table1(a: argparse.Namespace, splits: list[str]) -> dict:
    """The Table-1 evaluation of the ``--protocol table1`` arguments ``a`` on ``splits``: prints
    and writes the table (``<out>/table1_<splits>.{md,json}``); returns the results."""
    default_models = "official" if SDD_SPLIT in splits else "ours,official"
    models = [m.strip() for m in split_outside_brackets(a.models or default_models) if m.strip()]
    if SDD_SPLIT in splits and "ours" in models:
        raise SystemExit("table1: --split sdd evaluates the authors' checkpoint only (--models "
                         "official): there are no weights of ours for SDD")
    for m in models:
        if m not in ("ours", "official") and not is_plugin(m):
            raise SystemExit(f"table1: {unknown_forecaster_message(m, ('ours', 'official'))}")
    *_, source = _metric_functions()
    print(f"metrics: {source}")
    def ours(split: str) -> Forecaster:
        path = a.weights
        if path is not None and Path(path).is_dir():
            path = Path(path) / f"{split}.pt"
        return load_pretrained(split, path=path)

    loaders: dict[str, Callable[[str], Forecaster]] = {"ours": ours, "official": load_official}
    results: dict[str, dict[str, tuple[float, ...]]] = {}
    details: dict[str, dict[str, dict]] = {}
    for name in models:
        label = {"ours": "Social-Implicit (ours)", "official": "official checkpoint"}.get(name, name)
        results[label] = {}
        details[name] = {}
        for s in splits:
            if name not in loaders:  # a plug-in: evaluated through its predict, never cached
                d = _plugin_row(name, s, a)
                results[label][s] = tuple(d[k] for k in KEYS)
                details[name][s] = d
                _print_row(name, s, d)
                continue
            fc = loaders[name](s)
            model = fc.model
            scenes = load_scenes(s, "test")
            stride = a.scene_stride
            if a.max_dist_scenes > 0:
                stride = max(stride, math.ceil(len(scenes) / a.max_dist_scenes))
            key = _cache_key(name, s, model, a, source, stride)
            cache = a.out / "cache" / f"{name}_{s}_{key}.json"
            if cache.is_file() and not a.no_cache:
                d = json.loads(cache.read_text())
                d.setdefault("test_scenes", len(scenes))
                d.setdefault("scene_stride", stride)
                print(f"{name:8s} {s:6s} (cached {cache.name})")
            else:
                r = evaluate_model(model, scenes, SampleBudget.from_args(a), scene_stride=stride)
                d = {**dict(zip(KEYS, r.row(), strict=True)), "agents": r.agents,
                     "scenes": r.scenes, "scene_stride": stride, "test_scenes": len(scenes),
                     "seconds": round(r.seconds, 1), "zones": model.zones}
                cache.parent.mkdir(parents=True, exist_ok=True)
                cache.write_text(json.dumps(d, indent=2))
            results[label][s] = tuple(d[k] for k in KEYS)
            details[name][s] = d
            _print_row(name, s, d)
        if len(splits) > 1:
            results[label]["mean"] = tuple(
                float(np.mean([results[label][s][i] for s in splits])) for i in range(5)
            )
    results.update(paper_rows(models, splits))
    md = markdown_table(results, splits)
    used = []
    for name in models:
        for s in splits:
            d = details[name][s]
            used.append(f"{name} {s} {d.get('scenes', '?')}/{d.get('test_scenes', '?')}")
    md += ("\nTest scenes used for AMD/AMV/KDE (ADE/FDE always use all): "
           + ", ".join(used) + f". Metrics: {source}.\n")
    a.out.mkdir(parents=True, exist_ok=True)
    tag = "all" if len(splits) == 5 else "_".join(splits)
    (a.out / f"table1_{tag}.md").write_text(md)
    (a.out / f"table1_{tag}.json").write_text(json.dumps(
        {"metrics": source, "bon_samples": a.bon_samples, "dist_samples": a.dist_samples,
         "seed": a.seed, "results": details,
         "table": {k: {s: list(v) for s, v in d.items()} for k, d in results.items()}},
        indent=2,
    ))
    print(md)
    print(f"wrote {a.out / f'table1_{tag}.md'} and .json")
    return results
