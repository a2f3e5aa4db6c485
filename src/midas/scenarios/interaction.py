"""Interaction episodes: 2–3 vehicles timed to reach one conflict point together.

The paper's third kind of evaluation episode (section 4.1, appendix B.1): the ego cannot do well
unless it negotiates with the agents it meets. Recipe (the original's notebook, with its bugs
fixed and spread over every T-intersection and roundabout of the map instead of t4 and r2 only):

1. Sites: the conflict points of the map whose lanes all lie in one T-intersection or roundabout,
   grouped by location (:func:`~midas.scenarios.sites.conflict_sites`). A site has two lanes (a
   merge) or three (the crossing inside a T-intersection).
2. Settings (vehicle 0 is the ego; each vehicle drives through one lane of the site):

   - setting 1: the ego and one agent B on another lane of the site;
   - setting 2: the ego and a platoon: B as in setting 1, and C on B's route right behind it, set
     back until the footprint gap to B is the follow distance;
   - setting 3: the ego and two agents B, C on the other two lanes of a three-lane site.

3. Routes: [predecessors…, site lane, successor, successor], each choice uniform, with as many
   predecessors as the start needs (at least ``START_MARGIN_M`` of route before it).
4. Timing: every vehicle starts ``ARRIVAL_STEPS`` steps of its own speed v = speed(β) before the
   site point, so that vehicles driving alone and always going reach it together. The "basic"
   variant then perturbs each agent's arrival by k steps (k ∈ {−4, −3, −2} earlier or
   {2, 3, 4} later, drawn per episode; the original drew one k per setting); "essential" has
   k = 0. The ego is never perturbed; setting 2's C keeps its place behind B.
5. Driver types: each vehicle's β is uniform in one of ``BETA_BINS``; every combination of bins
   is a distinct case.
6. Which cases are used: the cases of a setting ((site, lane per vehicle) × β bins) are shuffled
   per site and dealt round-robin over the sites in a shuffled order, so every site is used about
   equally; the essential block takes the first cases of that sequence and the basic block the
   next ones (cycling when a block needs more cases than the map has). A basic case gives one
   episode per sign pattern of its agents' k: (−), (+) in settings 1 and 2; (−, −), (−, +),
   (+, −), (+, +) in setting 3.
7. Add-ons: the episodes of each block are shuffled, and every other one gets 5–20 extra generic
   agents (at most ``SimConfig.max_agents − 1`` agents in all) from
   :meth:`GenericEpisodes.populate`, which also draws the agent ids, the ego's tie-break rank and
   the episode's seed of every episode.
8. Check: :meth:`InteractionEpisodes.build` drives every interacting vehicle alone in a
   :class:`~midas.sim.World` and fails unless each agent's arrival step differs from the ego's by
   exactly its k.

The paper's counts (1917 in all) are :data:`PAPER_COUNTS`. The influence episodes of experiment 3,
placed with this recipe's routes and timing, are :mod:`midas.scenarios.influence`'s.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace
from typing import Literal, cast

import numpy as np
from numpy.typing import NDArray

from midas.errors import ConfigError, MapError, SpecError
from midas.names import INTERACTION_VARIANTS
from midas.roads.intersections import IntersectionKind
from midas.roads.network import RoadNetwork
from midas.scenarios.generic import GenericEpisodes
from midas.scenarios.sites import ConflictSite, conflict_sites, site_arc_length, solo_arrivals
from midas.sim.config import SimConfig
from midas.sim.spec import AgentSpec, EpisodeSpec

Variant = Literal["essential", "basic"]
#: The variants, in build order.
#: A block of the interaction set: (setting, variant).
Block = tuple[int, Variant]

#: Steps every vehicle needs from its start to the site point (2.4 s at dt = 0.1 s).
ARRIVAL_STEPS = 24
#: Arrival perturbations of the basic variant, steps: earlier (k < 0) and later (k > 0).
EARLY_OFFSETS: tuple[int, ...] = (-4, -3, -2)
LATE_OFFSETS: tuple[int, ...] = (2, 3, 4)
#: Driver-type bins [low, high); the last one includes β = 1.
BETA_BINS: tuple[tuple[float, float], ...] = ((-1.0, -1 / 3), (-1 / 3, 1 / 3), (1 / 3, 1.0))
#: Setting 3's assignments of the three site lanes (in site order) to (ego, B, C).
THREE_WAY_ORDERINGS: tuple[tuple[int, int, int], ...] = ((0, 1, 2), (1, 0, 2), (2, 0, 1))
#: Least route length before a vehicle's start, metres.
START_MARGIN_M = 0.5
#: Vehicles start this much closer to the site than the nominal lead, so that the step of arrival
#: (first s ≥ site) is not decided by the rounding of s summed over the steps.
ARRIVAL_SLACK_M = 1e-6
#: Resolution of setting 2's set-back of C behind B, metres.
SETBACK_STEP_M = 1e-3
#: Extra generic agents of an add-on episode (inclusive range).
ADDON_AGENTS: tuple[int, int] = (5, 20)

#: Blocks in build order, and the paper's episode counts.
BLOCKS: tuple[Block, ...] = (
    (1, "essential"),
    (1, "basic"),
    (2, "essential"),
    (2, "basic"),
    (3, "essential"),
    (3, "basic"),
)
PAPER_COUNTS: Mapping[Block, int] = {
    (1, "essential"): 126,
    (1, "basic"): 252,
    (2, "essential"): 378,
    (2, "basic"): 756,
    (3, "essential"): 81,
    (3, "basic"): 324,
}


@dataclass(frozen=True)
class InteractionEpisode:
    """One interaction episode and what it was built from.

    Attributes:
        spec: The episode (the interacting agents and any add-on agents).
        setting: 1, 2 or 3.
        variant: ``"essential"`` (simultaneous arrival) or ``"basic"`` (perturbed arrivals).
        site: Id of the :class:`ConflictSite`.
        intersection: Id of the site's intersection.
        intersection_kind: Its kind.
        addon: The episode holds extra generic agents.
        interacting: Agent ids of the interacting agents, B first (then C).
        arrival_offsets: Per interacting agent, its arrival step at the site minus the ego's when
            each drives alone and always goes: the perturbation k (0 in the essential variant);
            for setting 2's C, what its place behind B gives.
    """

    spec: EpisodeSpec
    setting: int
    variant: Variant
    site: str
    intersection: str
    intersection_kind: IntersectionKind
    addon: bool
    interacting: tuple[int, ...]
    arrival_offsets: tuple[int, ...]


@dataclass(frozen=True)
class _Case:
    """A site, the site lane of each vehicle (ego, B[, C]) and the β bin of each vehicle."""

    site: ConflictSite
    lanes: tuple[str, ...]
    bins: tuple[int, ...]


class InteractionEpisodes:
    """Builds the interaction set of one map and simulator configuration.

    Args:
        network: The road network.
        sim: Simulator settings (speeds, dt, follow distance, capacity).
        generic: The generic generator that places add-on agents and draws ids; default: one with
            default settings on ``network`` and ``sim``.

    Raises:
        ConfigError: if ``generic`` was made for another map or simulator configuration.
    """

    def __init__(
        self,
        network: RoadNetwork,
        sim: SimConfig | None = None,
        generic: GenericEpisodes | None = None,
    ) -> None:
        self.network = network
        self.sim = sim if sim is not None else SimConfig()
        self.generic = generic if generic is not None else GenericEpisodes(network, self.sim)
        if self.generic.network is not network or self.generic.sim != self.sim:
            raise ConfigError(
                "the generic generator must be built on the same map and SimConfig as the "
                "interaction generator"
            )
        self.sites: tuple[ConflictSite, ...] = conflict_sites(network)
        self._site_by_id = {site.id: site for site in self.sites}

    # ------------------------------------------------------------------ building
    def build(
        self, rng: np.random.Generator, counts: Mapping[Block, int] | None = None
    ) -> list[InteractionEpisode]:
        """The interaction set, block by block in the order of :data:`BLOCKS`.

        Args:
            rng: Source of every random draw (same state, same episodes).
            counts: Episodes per block ``(setting, variant)``; blocks not named get none. Default:
                :data:`PAPER_COUNTS`. A basic block's count must be a multiple of its sign patterns
                (2 in settings 1 and 2, 4 in setting 3).

        Raises:
            ConfigError: naming the block, for an unknown block, a negative or non-integer count,
                a count that is not a multiple of the block's sign patterns, or a setting the map
                has no site for.
            RuntimeError: if an episode's arrivals, measured by rollout, differ from their design
                (a bug of this generator).
        """
        wanted = self._resolve_counts(counts)
        drafts: list[tuple[InteractionEpisode, tuple[int, ...]]] = []
        for setting in (1, 2, 3):
            blocks: list[Block] = [
                (setting, v)
                for v in cast(tuple[Variant, ...], INTERACTION_VARIANTS)
                if wanted[(setting, v)] > 0
            ]
            if not blocks:
                continue
            sequence = self._case_sequence(rng, setting)
            used = 0
            for block in blocks:
                patterns = _sign_patterns(*block)
                n_cases = wanted[block] // len(patterns)
                cases = [sequence[(used + i) % len(sequence)] for i in range(n_cases)]
                used += n_cases
                items = [(case, signs) for case in cases for signs in patterns]
                for position, j in enumerate(rng.permutation(len(items))):
                    case, signs = items[int(j)]
                    drafts.append(self._draft(rng, block, case, signs, addon=position % 2 == 0))
        return self._verified(drafts)

    def check_counts(self, counts: Mapping[Block, int] | None = None) -> None:
        """Raise the :class:`ConfigError` that :meth:`build` would raise for ``counts`` (a block
        the map has no site for, a bad count), at once and without drawing anything."""
        self._resolve_counts(counts)

    def _resolve_counts(self, counts: Mapping[Block, int] | None) -> dict[Block, int]:
        if counts is None:
            return dict(PAPER_COUNTS)
        wanted: dict[Block, int] = dict.fromkeys(BLOCKS, 0)
        for key, n in counts.items():
            if key not in wanted:
                raise ConfigError(
                    f"unknown interaction block {key!r}; known: "
                    + ", ".join(repr(b) for b in BLOCKS)
                )
            if isinstance(n, bool) or not isinstance(n, int | np.integer) or n < 0:
                raise ConfigError(
                    f"count of interaction block {key!r} must be an integer ≥ 0, got {n!r}"
                )
            per = len(_sign_patterns(*key))
            if n % per:
                raise ConfigError(
                    f"count of interaction block {key!r} must be a multiple of {per} (one episode "
                    f"per sign pattern of the arrival perturbations), got {n}"
                )
            if n > 0 and not self._cases(key[0]):
                need = "three-lane" if key[0] == 3 else "conflict"
                raise ConfigError(
                    f"interaction block {key!r}: map {self.network.name!r} has no {need} site "
                    "at a T-intersection or roundabout; its count must be 0"
                )
            wanted[key] = int(n)
        return wanted

    def _cases(self, setting: int) -> list[list[_Case]]:
        """Every case of a setting, grouped by site (sites without cases left out)."""
        per_site: list[list[_Case]] = []
        for site in self.sites:
            orders: list[tuple[int, ...]]
            if setting == 3:
                orders = list(THREE_WAY_ORDERINGS) if len(site.lanes) == 3 else []
            else:
                orders = list(itertools.permutations(range(len(site.lanes)), 2))
            n_bins = 2 if setting == 1 else 3
            cases = [
                _Case(site, tuple(site.lanes[i] for i in order), bins)
                for order in orders
                for bins in itertools.product(range(len(BETA_BINS)), repeat=n_bins)
            ]
            if cases:
                per_site.append(cases)
        return per_site

    def _case_sequence(self, rng: np.random.Generator, setting: int) -> list[_Case]:
        """The cases shuffled per site, dealt round-robin over the sites in a shuffled order."""
        per_site = [
            [group[int(i)] for i in rng.permutation(len(group))] for group in self._cases(setting)
        ]
        if not per_site:
            kinds = sorted({inter.kind for inter in self.network.intersections})
            raise MapError(
                f"map {self.network.name!r} has no site for the interaction episodes of setting "
                f"{setting} (they are placed at T-intersections and roundabouts; its "
                f"intersections are: {', '.join(kinds) or 'none'})"
            )
        site_order = rng.permutation(len(per_site))
        sequence: list[_Case] = []
        for rank in range(max(len(group) for group in per_site)):
            sequence.extend(
                per_site[int(j)][rank] for j in site_order if rank < len(per_site[int(j)])
            )
        return sequence

    def _draft(
        self,
        rng: np.random.Generator,
        block: Block,
        case: _Case,
        signs: tuple[int, ...],
        *,
        addon: bool,
    ) -> tuple[InteractionEpisode, tuple[int, ...]]:
        """One episode before its check, with the designed arrival offsets of its agents."""
        setting, variant = block
        net, sim = self.network, self.sim
        betas = [float(rng.uniform(*BETA_BINS[b])) for b in case.bins]
        offsets = tuple(_draw_offset(rng, sign) for sign in signs)
        ego_route, ego_s = self.route_through(
            rng, case.site, case.lanes[0], self._lead(betas[0], 0)
        )
        ego = AgentSpec(ego_route, ego_s, betas[0], 0)
        lead_b = self._lead(betas[1], offsets[0])
        if setting == 2:
            # C follows B on B's route, so B's route must reach back far enough for both.
            gap_centre = sim.follow_distance + 2.0 * sim.footprint_radius
            route, start_b = self.route_through(
                rng, case.site, case.lanes[1], lead_b, reserve=gap_centre
            )
            while (start_c := start_b - self._setback(route, start_b)) < START_MARGIN_M:
                first = choose_lane(rng, net.predecessors(route[0]))
                route = (first, *route)
                start_b += net.lane(first).length
            agents = [
                AgentSpec(route, start_b, betas[1], -1),
                AgentSpec(route, start_c, betas[2], -1),
            ]
        else:
            agents = []
            for lane, beta, k in zip(case.lanes[1:], betas[1:], offsets, strict=True):
                route, start = self.route_through(rng, case.site, lane, self._lead(beta, k))
                agents.append(AgentSpec(route, start, beta, -1))
        extra = 0
        if addon:
            extra = max(
                0,
                min(
                    int(rng.integers(ADDON_AGENTS[0], ADDON_AGENTS[1] + 1)),
                    sim.max_agents - 1 - len(agents),
                ),
            )
        spec = self.generic.populate(rng, ego, agents, extra)
        for given, got in zip(agents, spec.agents, strict=False):
            if (given.route, given.start_s, given.beta) != (got.route, got.start_s, got.beta):
                raise RuntimeError("GenericEpisodes.populate reordered the given agents")
        episode = InteractionEpisode(
            spec=spec,
            setting=setting,
            variant=variant,
            site=case.site.id,
            intersection=case.site.intersection,
            intersection_kind=case.site.intersection_kind,
            addon=addon,
            interacting=tuple(a.agent_id for a in spec.agents[: len(agents)]),
            arrival_offsets=(),
        )
        return episode, offsets

    def _lead(self, beta: float, offset: int) -> float:
        """Route length from a vehicle's start to the site point, metres (before the slack)."""
        return (ARRIVAL_STEPS + offset) * self.sim.speed(beta) * self.sim.dt

    def route_through(
        self,
        rng: np.random.Generator,
        site: ConflictSite,
        lane: str,
        lead: float,
        reserve: float = 0.0,
    ) -> tuple[tuple[str, ...], float]:
        """A route through ``lane`` of ``site`` and a start on it ``lead`` before the site point.

        Args:
            rng: Source of the lane draws (uniform among the successors and predecessors).
            site: The conflict site.
            lane: The site lane the route passes.
            lead: Route length from the start to the site point, metres (the start is
                ``ARRIVAL_SLACK_M`` closer).
            reserve: Route length needed behind the start besides ``START_MARGIN_M``, metres.

        Returns:
            The route [predecessors…, lane, successor, successor], as few predecessors as leave at
            least ``reserve + START_MARGIN_M`` of route before the start; the start's arc length
            along it, metres.
        """
        net = self.network
        after = choose_lane(rng, net.successors(lane))
        route = [lane, after, choose_lane(rng, net.successors(after))]
        start = site.s[site.lanes.index(lane)] - lead + ARRIVAL_SLACK_M
        while start - reserve < START_MARGIN_M:
            first = choose_lane(rng, net.predecessors(route[0]))
            route.insert(0, first)
            start += net.lane(first).length
        return tuple(route), start

    def _setback(self, route: tuple[str, ...], s_lead: float) -> float:
        """Least arc length behind ``s_lead`` (on a ``SETBACK_STEP_M`` grid) at which the
        footprint gap to a vehicle at ``s_lead`` is at least the follow distance, metres."""
        sim = self.sim
        need = sim.follow_distance + 2.0 * sim.footprint_radius
        # A chord is never longer than its arc, so the search starts at the straight-road answer.
        back = need + SETBACK_STEP_M * np.arange(math.ceil(need / SETBACK_STEP_M) + 1)
        x0, y0, _ = self.network.route_poses(route, s_lead)
        x, y, _ = self.network.route_poses(route, s_lead - back)
        gap = np.hypot(x - x0, y - y0) - 2.0 * sim.footprint_radius
        ok = np.flatnonzero(gap >= sim.follow_distance)
        if ok.size == 0:
            raise RuntimeError(f"no set-back behind s = {s_lead:.3f} on route {route} fits C")
        return float(back[ok[0]])

    def _verified(
        self, drafts: list[tuple[InteractionEpisode, tuple[int, ...]]]
    ) -> list[InteractionEpisode]:
        """The drafts with their measured arrival offsets, after checking them against design."""
        episodes = [episode for episode, _ in drafts]
        if not episodes:
            return []
        arrivals = self.nominal_arrivals(episodes)
        verified = []
        for (episode, designed), arrival in zip(drafts, arrivals, strict=True):
            n = len(episode.interacting)
            if np.any(arrival[: n + 1] < 0):
                raise RuntimeError(f"{episode.site}: a vehicle never reached the site: {arrival}")
            measured = tuple(int(a - arrival[0]) for a in arrival[1 : n + 1])
            checked = measured if episode.setting != 2 else measured[:1]
            if checked != designed or arrival[0] != ARRIVAL_STEPS:
                raise RuntimeError(
                    f"setting {episode.setting} at {episode.site}: arrival steps "
                    f"{arrival.tolist()} "
                    f"do not match the designed offsets {designed}"
                )
            verified.append(replace(episode, arrival_offsets=measured))
        return verified

    # ------------------------------------------------------------------ measuring
    def nominal_arrivals(self, episodes: Sequence[InteractionEpisode]) -> NDArray[np.int64]:
        """Steps at which the ego, B and C reach the site point, each driving alone, always going.

        Each vehicle is the only one of its own world (as its ego) and goes every step; its
        arrival is the first step after which its arc length is at or past the site point.

        Returns:
            (E, 3) int64: the arrival steps of the ego, B and C; −1 where the setting has no such
            vehicle or it did not arrive within ``SimConfig.max_steps``.

        Raises:
            SpecError: if an episode names an unknown site or interacting agent, or a vehicle's
                route does not pass through the site.
        """
        vehicles: list[AgentSpec] = []
        site_s: list[float] = []
        slot: list[tuple[int, int]] = []
        for e, episode in enumerate(episodes):
            site = self._site_by_id.get(episode.site)
            if site is None:
                raise SpecError(f"episode {e}: unknown conflict site {episode.site!r}")
            by_id = {a.agent_id: a for a in episode.spec.agents}
            missing = [i for i in episode.interacting if i not in by_id]
            if missing or len(episode.interacting) > 2:
                raise SpecError(
                    f"episode {e}: interacting agents {episode.interacting} must be at most 2 ids "
                    "of its agents"
                )
            for k, vehicle in enumerate(
                [episode.spec.ego, *(by_id[i] for i in episode.interacting)]
            ):
                vehicles.append(vehicle)
                site_s.append(site_arc_length(self.network, site, vehicle.route, e))
                slot.append((e, k))
        arrivals = np.full((len(episodes), 3), -1, np.int64)
        for where, step in zip(
            slot, solo_arrivals(self.network, self.sim, vehicles, site_s), strict=True
        ):
            arrivals[where] = step
        return arrivals


def _sign_patterns(setting: int, variant: Variant) -> tuple[tuple[int, ...], ...]:
    """The signs of the agents' arrival perturbations, one episode per pattern."""
    agents = 1 if setting in (1, 2) else 2
    if variant == "essential":
        return ((0,) * agents,)
    return tuple(itertools.product((-1, 1), repeat=agents))


def _draw_offset(rng: np.random.Generator, sign: int) -> int:
    if sign == 0:
        return 0
    options = EARLY_OFFSETS if sign < 0 else LATE_OFFSETS
    return options[int(rng.integers(len(options)))]


def choose_lane(rng: np.random.Generator, options: tuple[str, ...]) -> str:
    """One lane id of ``options`` (a lane's successors or predecessors), drawn uniformly."""
    return options[int(rng.integers(len(options)))]
