"""Experiment (not shipped; docs/predictor.md, "Tried: a heavy tail for full histories"): give a
share p of each full-history agent's samples an extra velocity offset N(0, w^2 I) [m/s], added
as offset x lead time, and score the online protocol against constant velocity.

    python scripts/heavy_tail_experiment.py --split univ --part val --share 0.1 0.2 0.3 --std 0.3 0.5 0.8
"""

from __future__ import annotations

import argparse

import numpy as np

from predictor.constant_velocity import ConstantVelocityPredictor, lead_times
from predictor.inference import Forecaster, load_pretrained
from predictor.online import SampleFn, evaluate_online, load_points

FULL = 8  # observed frames of a full history


def heavy_tail(fc: Forecaster, share: float, std: float) -> SampleFn:
    """``fc.predict`` with the tail added to the full-history agents (draws from the same rng)."""
    lead = lead_times(fc.horizon).astype(np.float32)  # [s]

    def sample(h: np.ndarray, s: int, rng: np.random.Generator, observed: np.ndarray) -> np.ndarray:
        out = fc.predict(h, s, rng, observed)
        chosen = (rng.random((len(h), s)) < share) & (np.asarray(observed) >= FULL)[:, None]
        offset = rng.standard_normal((len(h), s, 2)).astype(np.float32) * np.float32(std)
        return out + (offset * chosen[..., None])[:, None] * lead[None, :, None, None]

    return sample


def _line(name: str, r: dict) -> str:
    a, f = r["all"], r[str(FULL)]
    return (f"{name}: pooled ADE/FDE {a['ade']:.3f}/{a['fde']:.3f}, AMD/AMV {a['amd']:.3f}/"
            f"{a['amv']:.2f}; full histories ADE/FDE {f['ade']:.3f}/{f['fde']:.3f}, AMD {f['amd']:.3f}")


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--split", required=True)
    ap.add_argument("--part", choices=("val", "test"), default="val")
    ap.add_argument("--share", type=float, nargs="+", default=[0.1, 0.2, 0.3])
    ap.add_argument("--std", type=float, nargs="+", default=[0.3, 0.5, 0.8], help="[m/s]")
    ap.add_argument("--scenes", type=int, default=300, help="about this many evenly spaced scenes")
    a = ap.parse_args(argv)
    pts = load_points(a.split, a.part)
    pts = pts.every_nth_scene(max(1, pts.num_scenes // a.scenes))
    cv = ConstantVelocityPredictor()
    fc = load_pretrained(a.split)
    print(_line("constant velocity", evaluate_online(pts, lambda h, s, rng, observed: cv.predict(h, s, rng))))
    print(_line("ours (shipped)", evaluate_online(pts, fc.predict)), flush=True)
    for p in a.share:
        for w in a.std:
            print(_line(f"ours, tail p {p:g}, {w:g} m/s", evaluate_online(pts, heavy_tail(fc, p, w))),
                  flush=True)


if __name__ == "__main__":
    main()
