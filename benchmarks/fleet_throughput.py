"""The simulator's cost of a fleet (issue 35's aim: at k = all, at least 50 % of its single-ego
agent-steps/s), both measured in the same run on the same episodes.

Single ego: ``World.step`` with the Oracle's decision as the ego's action and the ego's
observation (what ``midas eval`` and single-ego training do each step). Fleet: every vehicle
controlled, ``World.step_vehicles`` with each vehicle taking its Oracle decision, then
``World.observe_vehicles`` for every running vehicle (−1 for the other slots, as
``midas.evaluate.fleet.fleet_rollout`` and the fleet's training observe: what a fleet of k = all
needs each step before its policy runs). Both step B worlds of 25-agent generic episodes; a finished world takes the
next episode of a pool (``World.load``, timed in both). Agent-steps count the vehicles present
at each step. The policy's forward pass is not part of either: it is the network's cost, not
the simulator's.

    python benchmarks/fleet_throughput.py --worlds 16 64 256 --seconds 5 --json fleet.json
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from typing import Any

import numpy as np

from midas.provenance import cpu_model
from midas.roads.resolve import builtin_map
from midas.scenarios.generic import GenericEpisodes
from midas.sim import kernels as K
from midas.sim.config import SimConfig
from midas.sim.world import World


def measure(num_worlds: int, fleet: bool, pool: list[Any], seconds: float) -> dict[str, float]:
    """Agent-steps/s of ``num_worlds`` worlds, single ego or a fleet of every vehicle."""
    net, sim = builtin_map(), SimConfig()
    world = World(net, sim, num_worlds=num_worlds)
    N, F = sim.max_agents, sim.num_features
    st = world.state
    cursor = 0

    def reload(which: np.ndarray) -> None:
        nonlocal cursor
        for b in which:
            world.load(int(b), pool[cursor % len(pool)], validate=False)
            cursor += 1

    reload(np.arange(num_worlds))
    observers = np.tile(np.arange(N, dtype=np.int64), (num_worlds, 1))
    obs = np.zeros((num_worlds, N, N, F), np.float32)
    mask = np.zeros((num_worlds, N, N), np.bool_)

    def step() -> int:
        present = int(st.active.sum())
        if fleet:
            controlled = world.vehicle_outcome == K.RUNNING
            actions = (~st.oracle_stop).astype(np.int64)
            world.step_vehicles(actions, controlled)
            running = world.vehicle_outcome == K.RUNNING
            world.observe_vehicles(np.where(running, observers, -1), obs, mask)
        else:
            world.step((~st.oracle_stop[:, 0]).astype(np.int64))
        reload(np.flatnonzero(st.outcome != K.RUNNING))
        return present

    for _ in range(20):  # warm-up: the kernels compile or load
        step()
    steps = agents = 0
    start = time.perf_counter()
    while time.perf_counter() - start < seconds:
        agents += step()
        steps += 1
    elapsed = time.perf_counter() - start
    return {
        "world_steps_per_s": steps * num_worlds / elapsed,
        "agent_steps_per_s": agents / elapsed,
        "mean_vehicles": agents / max(1, steps * num_worlds),
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--worlds", type=int, nargs="+", default=[16, 64, 256])
    parser.add_argument("--seconds", type=float, default=5.0)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--json", default=None, metavar="PATH")
    args = parser.parse_args(argv)
    rng = np.random.default_rng(args.seed)
    gen = GenericEpisodes(builtin_map())
    pool = [gen.draw(rng, num_agents=25) for _ in range(512)]
    rows = []
    for B in args.worlds:
        single = measure(B, False, pool, args.seconds)
        fleet = measure(B, True, pool, args.seconds)
        rows.append(
            {
                "worlds": B,
                "single_ego": single,
                "fleet_all": fleet,
                "fleet_share_of_single": fleet["agent_steps_per_s"] / single["agent_steps_per_s"],
            }
        )
        print(
            f"B = {B:4d}: single ego {single['agent_steps_per_s']:>12,.0f} agent-steps/s, "
            f"fleet (all) {fleet['agent_steps_per_s']:>12,.0f}: "
            f"{100 * rows[-1]['fleet_share_of_single']:.0f} %",
            file=sys.stderr,
        )
    result = {
        "benchmark": "fleet_throughput",
        "cpu": cpu_model(),
        "seconds": args.seconds,
        "results": rows,
    }
    text = json.dumps(result, indent=2)
    if args.json:
        with open(args.json, "w", encoding="utf-8") as fh:
            fh.write(text + "\n")
    else:
        print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
