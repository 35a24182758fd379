"""The README's picture: one top-down frame of CrowdNav-Univ-v0 with the forecast sample clouds.

    python experiments/readme_frame.py --out docs/images/univ_frame.png

The robot (red) stands for a few steps of evaluation episode 3; pedestrians are blue
with their observed histories, forecast samples orange, the goal green.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import gymnasium as gym
import matplotlib.pyplot as plt
import numpy as np

import crowdenv  # noqa: F401  (registers the ids)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--env", default="CrowdNav-Univ-v0")
    ap.add_argument("--seed", type=int, default=3)
    ap.add_argument("--steps", type=int, default=12, help="steps driven before the frame [0.4 s]")
    ap.add_argument("--out", type=Path, default=Path("docs/images/univ_frame.png"))
    a = ap.parse_args()
    env = gym.make(a.env, render_mode="rgb_array")
    env.reset(seed=a.seed, options={"window": "eval"})
    for _ in range(a.steps):
        _, _, terminated, truncated, _ = env.step(np.zeros(2, dtype=np.float32))
        if terminated or truncated:
            break
    frame = env.render()
    a.out.parent.mkdir(parents=True, exist_ok=True)
    plt.imsave(a.out, frame)
    print(f"wrote {a.out} ({frame.shape[1]}x{frame.shape[0]} px)")


if __name__ == "__main__":
    main()
