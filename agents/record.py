"""Write a rerun recording of a policy driving a CrowdNav env.

    python -m agents.record --env CrowdNav-ETH-v0 --policy goal --episodes 3 --out eth.rrd
    python -m agents.record --env CrowdNav-ETH-v0 --policy agents/policies/eth_social_implicit_seed0 \
        --out eth.rrd
    rerun eth.rrd

``--policy`` is any spec of :mod:`agents.specs` (``goal``, ``orca``, ``mpc:social_implicit``, a
shipped PPO policy folder, ...): the env is built as that policy needs it (its forecaster, its
observation pipeline), and the recorder wraps the raw env under the pipeline.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from agents.specs import build
from crowdenv.envs.sampling import WINDOW_PARTS
from crowdenv.ids import ENV_ID_VERSIONS, ENV_IDS


def record(
    env_id: str, policy: str, episodes: int, out: str | Path, seed: int = 0, window: str = "eval",
    pedestrians: str = "replay",
) -> Path:
    """Roll out ``episodes`` episodes of ``policy`` (a spec) with seeds ``seed, seed + 1, ...``
    and write them to ``out``; returns the path."""
    from crowdenv.wrappers import RerunRecorder

    bare = env_id.split(":")[-1]
    if bare not in ENV_IDS:
        raise ValueError(f"--env: unknown env id {env_id!r}; expected one of {sorted(ENV_IDS)}")
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)

    def recorder(env: Any) -> Any:
        return RerunRecorder(env, out, application_id="crowdenv")

    env, agent = build(policy, ENV_IDS[bare], rerun=recorder, pedestrians=pedestrians,
                       version=ENV_ID_VERSIONS[bare])
    try:
        for i in range(episodes):
            obs, _ = env.reset(seed=seed + i, options={"window": window})
            done = False
            while not done:
                action, _ = agent.predict(obs, deterministic=True)
                obs, _, terminated, truncated, _ = env.step(action)
                done = terminated or truncated
    finally:
        env.close()
    return out


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description="Record CrowdNav episodes to a rerun .rrd file.")
    ap.add_argument("--env", default="CrowdNav-ETH-v0")
    ap.add_argument("--policy", default="goal", help="a policy spec (agents/specs.py): goal, orca, "
                    "mpc:<forecaster>, a PPO policy folder, ...")
    ap.add_argument("--episodes", type=int, default=3)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--window", choices=WINDOW_PARTS, default="eval")
    ap.add_argument("--pedestrians", choices=("replay", "reactive"), default="replay")
    ap.add_argument("--out", default="crowdnav.rrd")
    args = ap.parse_args(argv)
    try:
        path = record(args.env, args.policy, args.episodes, args.out, args.seed, args.window,
                      args.pedestrians)
    except ValueError as err:
        raise SystemExit(f"agents.record: {err}") from None
    print(f"wrote {path}; open it with: rerun {path}")


if __name__ == "__main__":
    main()
