"""Influence episodes: the paper's experiment 3, the ego and one agent meeting at a conflict site.

At every conflict site of the map (:func:`~midas.scenarios.sites.conflict_sites`), one
ordered pair of its lanes is drawn, the ego's and an agent B's; for every shift k of
:data:`INFLUENCE_SHIFTS`, one episode holds the two vehicles alone, timed so that, each driving
alone and always going, the ego reaches the site point at step :data:`INFLUENCE_EGO_ARRIVAL` and
B at that step + k. The episodes of one site differ in B's start only, so a policy's reaction to
B can be read as a function of k. The routes and timing follow the interaction recipe
(:class:`~midas.scenarios.interaction.InteractionEpisodes`), whose generator places them.
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import NDArray

from midas.errors import ConfigError, SpecError
from midas.roads.intersections import IntersectionKind
from midas.scenarios.interaction import (
    ARRIVAL_SLACK_M,
    START_MARGIN_M,
    InteractionEpisodes,
    choose_lane,
)
from midas.scenarios.sites import ConflictSite, site_arc_length, solo_arrivals
from midas.sim.spec import AgentSpec, EpisodeSpec

#: The influence experiment's shifts of the agent's arrival: −3 s … +3 s in steps of 0.1 s.
INFLUENCE_SHIFTS: tuple[int, ...] = tuple(range(-30, 31))
#: Step at which the ego reaches the site in the influence experiment (4 s: room for an agent
#: 3 s earlier).
INFLUENCE_EGO_ARRIVAL = 40


@dataclass(frozen=True)
class InfluenceEpisode:
    """One episode of the influence experiment (:func:`influence_episodes`).

    Attributes:
        spec: The ego and one agent B, nothing else.
        site: Id of the :class:`~midas.scenarios.interaction.ConflictSite` they meet at.
        intersection: Id of the site's intersection.
        intersection_kind: Its kind.
        lanes: The site lanes of the ego and of B.
        shift: B's arrival step at the site minus the ego's, each driving alone and always
            going (negative: B arrives first).
        ego_site_s: The site point's arc length along the ego's route, metres (the ego has
            arrived once its arc length reaches it).
        ego_arrival: The step at which the ego reaches the site point driving alone, always
            going.
    """

    spec: EpisodeSpec
    site: str
    intersection: str
    intersection_kind: IntersectionKind
    lanes: tuple[str, str]
    shift: int
    ego_site_s: float
    ego_arrival: int


def influence_episodes(
    generator: InteractionEpisodes,
    rng: np.random.Generator,
    shifts: Sequence[int] = INFLUENCE_SHIFTS,
    ego_arrival: int = INFLUENCE_EGO_ARRIVAL,
    beta: float = 0.0,
) -> list[InfluenceEpisode]:
    """The episodes of the paper's experiment 3: the ego and one agent B meet at a site.

    For every site of ``generator``, one ordered pair of its lanes (the ego's, B's; drawn), and
    for every shift k of ``shifts`` one episode: both vehicles of driver type ``beta`` (at their
    nominal speed), no other agent; driving alone and always going, the ego reaches the site
    point at step ``ego_arrival`` and B at step ``ego_arrival + k`` (k < 0: B arrives first, by
    −k steps). Routes, agent ids, the ego's tie-break rank and the seed are drawn from ``rng``,
    once per site, so that the episodes of one site differ in B's start only.

    Args:
        generator: The interaction generator of the map and simulator configuration (its sites,
            routes and add-on generator).
        rng: Source of every random draw (same state, same episodes).
        shifts: B's arrival shifts k, steps.
        ego_arrival: The ego's arrival step at the site.
        beta: Driver type of both vehicles.

    Raises:
        ConfigError: if a shift would start B at or past the site (``ego_arrival + k`` < 1),
            or the map has no site.
        RuntimeError: if an episode's arrivals, measured by rollout, differ from their design.
    """
    if not generator.sites:
        raise ConfigError(
            f"map {generator.network.name!r} has no conflict site at a T-intersection or roundabout"
        )
    bad = [k for k in shifts if isinstance(k, bool) or not isinstance(k, int | np.integer)]
    if bad or not shifts or ego_arrival + min(shifts) < 1:
        raise ConfigError(
            f"influence shifts must be integers (steps) with ego_arrival + shift ≥ 1; got "
            f"ego_arrival {ego_arrival} and shifts {list(shifts)[:5]}…"
        )
    sim = generator.sim
    speed = sim.speed(beta)
    drafts: list[InfluenceEpisode] = []
    for site in generator.sites:
        pairs = list(itertools.permutations(site.lanes, 2))
        for ego_lane, b_lane in (pairs[int(rng.integers(len(pairs)))],):
            ego_route, ego_s = generator.route_through(
                rng, site, ego_lane, ego_arrival * speed * sim.dt
            )
            ego = AgentSpec(ego_route, ego_s, beta, 0)
            ego_site_s = site_arc_length(generator.network, site, ego_route, len(drafts))
            base = generator.route_through(rng, site, b_lane, 0.0)[0]
            template = generator.generic.populate(rng, ego, [AgentSpec(base, 0.0, beta, -1)], 0)
            # One route for every shift: long enough for the latest arrival.
            longest = (ego_arrival + max(shifts)) * speed * sim.dt
            route, start = _extend_back(generator, rng, site, base, b_lane, longest)
            for k in shifts:
                lead = (ego_arrival + int(k)) * speed * sim.dt
                agent = replace(template.agents[0], route=route, start_s=start + longest - lead)
                drafts.append(
                    InfluenceEpisode(
                        spec=replace(template, agents=(agent,)),
                        site=site.id,
                        intersection=site.intersection,
                        intersection_kind=site.intersection_kind,
                        lanes=(ego_lane, b_lane),
                        shift=int(k),
                        ego_site_s=ego_site_s,
                        ego_arrival=ego_arrival,
                    )
                )
    arrivals = influence_arrivals(generator, drafts)
    for d, arrival in zip(drafts, arrivals, strict=True):
        if arrival[0] != ego_arrival or arrival[1] - arrival[0] != d.shift:
            raise RuntimeError(
                f"influence episode at {d.site} (shift {d.shift}): arrival steps "
                f"{arrival.tolist()}, designed {[ego_arrival, ego_arrival + d.shift]}"
            )
    return drafts


def influence_arrivals(
    generator: InteractionEpisodes, episodes: Sequence[InfluenceEpisode]
) -> NDArray[np.int64]:
    """Steps at which the ego and B reach the site point, each driving alone, always going
    (:func:`~midas.scenarios.sites.solo_arrivals`).

    Returns:
        (E, 2) int64: the arrival steps of the ego and of B; −1 where one did not arrive within
        ``SimConfig.max_steps``.

    Raises:
        SpecError: if an episode names a site ``generator`` does not have, or a route does not
            pass through its site.
    """
    sites = {site.id: site for site in generator.sites}
    vehicles: list[AgentSpec] = []
    site_s: list[float] = []
    for e, ep in enumerate(episodes):
        site = sites.get(ep.site)
        if site is None:
            raise SpecError(f"episode {e}: unknown conflict site {ep.site!r}")
        for vehicle in (ep.spec.ego, ep.spec.agents[0]):
            vehicles.append(vehicle)
            site_s.append(site_arc_length(generator.network, site, vehicle.route, e))
    return solo_arrivals(generator.network, generator.sim, vehicles, site_s).reshape(-1, 2)


def _extend_back(
    generator: InteractionEpisodes,
    rng: np.random.Generator,
    site: ConflictSite,
    route: tuple[str, ...],
    lane: str,
    lead: float,
) -> tuple[tuple[str, ...], float]:
    """``route`` (through ``lane`` of ``site``) with the start ``lead`` before the site point,
    predecessors prepended where the route is too short."""
    network = generator.network
    at = route.index(lane)
    start = network.route_length(route[:at]) + site.s[site.lanes.index(lane)]
    start += ARRIVAL_SLACK_M - lead
    lanes = list(route)
    while start < START_MARGIN_M:
        first = choose_lane(rng, network.predecessors(lanes[0]))
        lanes.insert(0, first)
        start += network.lane(first).length
    return tuple(lanes), start
