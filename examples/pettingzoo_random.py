"""Random stop/go drivers in the PettingZoo env: how often do they collide?

Every vehicle of each generic episode is an agent that picks stop or go uniformly at random each
step. Prints the agents' outcome rates (collision, success, timeout) and the share of episodes
with at least one collision, as one JSON line with ``--json``.

    python examples/pettingzoo_random.py              # 1000 episodes
    python examples/pettingzoo_random.py --episodes 50 --controlled 4

Needs the ``multi`` extra: ``pip install -e '.[multi]'``.
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

from midas.envs.multi import NeighborhoodParallelEnv
from midas.sim.world import OUTCOMES


def run(episodes: int, seed: int, controlled: str | int) -> dict[str, float]:
    """Play ``episodes`` episodes with uniformly random actions; outcome counts and rates."""
    env = NeighborhoodParallelEnv(controlled=controlled)
    rng = np.random.default_rng(seed)
    ends = dict.fromkeys(OUTCOMES[1:], 0)
    episodes_with_collision = 0
    agent_steps = 0
    start = time.perf_counter()
    for episode in range(episodes):
        env.reset(seed=seed + episode)
        collided = False
        while env.agents:
            actions = dict(
                zip(env.agents, rng.integers(0, 2, len(env.agents)).tolist(), strict=True)
            )
            agent_steps += len(actions)
            _, _, terminated, truncated, infos = env.step(actions)
            for agent, info in infos.items():
                if terminated[agent] or truncated[agent]:
                    ends[OUTCOMES[info["outcome"]]] += 1
                    collided |= info["outcome"] == OUTCOMES.index("collision")
        episodes_with_collision += collided
    wall = time.perf_counter() - start
    agents = sum(ends.values())
    return {
        "episodes": episodes,
        "agents": agents,
        **{f"{name}_rate": count / agents for name, count in ends.items()},
        "episodes_with_collision": episodes_with_collision / episodes,
        "agent_steps": agent_steps,
        "wall_s": wall,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--episodes", type=int, default=1000, help="episodes (default: 1000)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the first episode")
    parser.add_argument(
        "--controlled", default="all", help="'all' (default) or how many vehicles are agents"
    )
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    args = parser.parse_args()
    controlled = args.controlled if args.controlled == "all" else int(args.controlled)
    result = run(args.episodes, args.seed, controlled)
    if args.json:
        print(json.dumps(result))
        return
    print(
        f"{result['episodes']} episodes, {result['agents']} random agents: "
        f"collision rate {result['collision_rate']:.1%} of agents "
        f"(success {result['success_rate']:.1%}, timeout {result['timeout_rate']:.1%}); "
        f"{result['episodes_with_collision']:.1%} of episodes had a collision "
        f"[{result['agent_steps'] / result['wall_s']:,.0f} agent-steps/s, {result['wall_s']:.1f} s]"
    )


if __name__ == "__main__":
    main()
