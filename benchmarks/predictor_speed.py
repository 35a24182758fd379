"""Milliseconds per Social-Implicit forward pass on one CPU core.

    python benchmarks/predictor_speed.py [--weights ours|official] [--repeats 500]

One scene with N = 5, 20, 50 agents and S = 20 samples, through the environment's API
(``Forecaster.predict``: absolute histories in, float32 positions out) and the bare model
forward (torch, batched matmul implementation: the reference the numpy/numba sampler behind
``predict`` is compared with in the same run). Prints the parameter count, the median/p90
times [ms] and the ratios. Target: < 1 ms for N = 20, S = 20 (the paper reports 1.7 ms on a
GTX 1080 Ti).

Also the model alone (``Forecaster`` of the same model without the shipped corrections:
recentring, velocity noise, speed range) against ``predict`` with them, called in
turn so a changing load hits both (medians): the corrections' cost is the ratio (target: at
most 1.3x the model alone at N = 20).
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np
import torch


def _time(fn, repeats: int) -> tuple[float, float]:
    for _ in range(max(repeats // 10, 10)):
        fn()
    ts = np.empty(repeats)
    for i in range(repeats):
        t0 = time.perf_counter()
        fn()
        ts[i] = time.perf_counter() - t0
    return float(np.median(ts) * 1e3), float(np.percentile(ts, 90) * 1e3)


def _alternating(first, second, repeats: int) -> tuple[float, float]:
    """Median ms per call of ``first`` and ``second``, called in turn ``repeats`` times each
    (a changing load hits both alike; the median drops the calls another process slowed)."""
    for _ in range(max(repeats // 10, 10)):
        first()
        second()
    a, b = np.empty(repeats), np.empty(repeats)
    for i in range(repeats):
        t0 = time.perf_counter()
        first()
        t1 = time.perf_counter()
        second()
        a[i], b[i] = t1 - t0, time.perf_counter() - t1
    return float(np.median(a) * 1e3), float(np.median(b) * 1e3)


def main(argv: list[str] | None = None) -> dict:
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--weights", choices=["ours", "official"], default="ours")
    p.add_argument("--split", default="eth")
    p.add_argument("--samples", type=int, default=20)
    p.add_argument("--repeats", type=int, default=500)
    a = p.parse_args(argv)
    torch.set_num_threads(1)
    from predictor.inference import Forecaster, load_official, load_pretrained

    fc = (load_pretrained if a.weights == "ours" else load_official)(a.split)
    model = fc.model
    print(f"Social-Implicit ({fc.name}, zones={model.zones}): "
          f"{model.num_parameters()} parameters; 1 CPU thread, S = {a.samples}")
    rng = np.random.default_rng(0)
    report = {"parameters": model.num_parameters(), "zones": model.zones, "results": {}}
    for n in (5, 20, 50):
        # walkers at mixed speeds, so that several Social-Zones are in use
        speed = rng.choice([0.0, 0.02, 0.3, 0.55], size=(n, 1, 1))  # [m/step]
        hist = np.cumsum(np.abs(rng.normal(size=(n, 8, 2))) * speed, axis=1)
        hist += rng.uniform(-8, 8, size=(n, 1, 2))
        gen = np.random.default_rng(1)
        api_med, api_p90 = _time(lambda h=hist, g=gen: fc.predict(h, a.samples, g), a.repeats)
        bare = Forecaster(model)  # the model alone: no corrections
        alone_ms, with_ms = _alternating(lambda h=hist, g=gen, m=bare: m.predict(h, a.samples, g),
                                         lambda h=hist, g=gen: fc.predict(h, a.samples, g), a.repeats)
        rel = torch.from_numpy(np.diff(hist, axis=1, prepend=hist[:, :1])).float()[None]
        noise = torch.randn(1, a.samples, 2)

        def fwd(r=rel, e=noise) -> None:
            with torch.no_grad():
                model(r, noise=e)

        fwd_med, fwd_p90 = _time(fwd, a.repeats)
        report["results"][n] = {"predict_ms": api_med, "predict_p90_ms": api_p90,
                                "forward_ms": fwd_med, "forward_p90_ms": fwd_p90,
                                "model_alone_ms": alone_ms, "corrected_ms": with_ms,
                                "corrections_ratio": with_ms / alone_ms}
        print(f"N = {n:2d}: predict {api_med:.3f} ms (p90 {api_p90:.3f}), "
              f"model forward {fwd_med:.3f} ms (p90 {fwd_p90:.3f}); predict "
              f"{fwd_med / api_med:.1f}x faster than the forward, {1.0 / api_med:.1f}x under 1 ms; "
              f"with corrections {with_ms:.3f} ms = {with_ms / alone_ms:.2f}x the model alone "
              f"({alone_ms:.3f} ms)")
    return report


if __name__ == "__main__":
    print(json.dumps(main(), indent=2))
