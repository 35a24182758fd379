"""List the training-window seeds where a policy collides, for :class:`agents.hard_starts.HardStarts`::

    python agents/hard_seeds.py --scene eth --policy "mpc:social_implicit" --episodes 2000 \\
        --out runs/hard_starts/eth.json

Episode i is ``reset(seed=seed + i, options={"window": "train"})`` (seeds from 10,000, disjoint
from the evaluation's); the file holds the seeds of the episodes that ended in a collision.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from agents.evaluate import SCENE_IDS, episode_results

HARD_SEED_START = 10_000  #: first seed tried by default


def main(argv: list[str] | None = None) -> Path:
    ap = argparse.ArgumentParser(description="List the training-window seeds a policy collides in.")
    ap.add_argument("--scene", choices=sorted(SCENE_IDS), default="eth")
    ap.add_argument("--policy", default="mpc:social_implicit", help="an agents/evaluate.py spec")
    ap.add_argument("--episodes", type=int, default=2000)
    ap.add_argument("--seed", type=int, default=HARD_SEED_START)
    ap.add_argument("--out", type=Path, required=True)
    args = ap.parse_args(argv)
    seeds = list(range(args.seed, args.seed + args.episodes))
    results = episode_results(args.policy, args.scene, seeds, window="train")
    hard = [s for s, r in zip(seeds, results, strict=True) if r["collision"]]
    args.out.parent.mkdir(parents=True, exist_ok=True)
    tmp = args.out.with_suffix(".tmp")
    tmp.write_text(json.dumps({"scene": args.scene, "policy": args.policy, "window": "train",
                               "episodes": args.episodes, "first_seed": args.seed, "seeds": hard}))
    tmp.replace(args.out)
    print(f"{len(hard)} of {args.episodes} training episodes end in a collision -> {args.out}")
    return args.out


if __name__ == "__main__":
    main()
