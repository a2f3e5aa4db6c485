"""Episode specifications: who drives where, how fast, with what priority."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from midas.errors import MapError, SpecError
from midas.roads.network import RoadNetwork
from midas.sim.config import SimConfig
from midas.validate import require_int, require_number, short_repr

#: How a non-ego agent decides, in the order of the kernels' codes: ``oracle`` by the TTC rule
#: (with its ``ttc_scale``), ``car-follower`` as the Car Follower baseline (it stops only while
#: the car ahead on its route is within ``SimConfig.follow_distance``, and yields to no one).
AGENT_DRIVERS: tuple[str, ...] = ("oracle", "car-follower")
#: The longest reaction delay an agent may have, steps (1 s at dt = 0.1 s).
MAX_REACTION_STEPS = 10


@dataclass(frozen=True)
class AgentSpec:
    """One vehicle of an episode.

    Attributes:
        route: Lane ids from the vehicle's start lane to its goal lane; the goal is the route's end.
        start_s: Start position, metres of arc length from the start of ``route[0]``.
        beta: Driver type β ∈ [−1, 1] (speed 2.7β + 8.3 m/s by default).
        agent_id: Identifier; the ego has id 0, other agents ids ≥ 1. Among agents, the smaller id
            has priority in a tie.
        driver: How the agent decides (``AGENT_DRIVERS``); the ego's is ``oracle`` (it is driven
            from outside; the world still evaluates the Oracle's rule for it).
        ttc_scale: Scale of the agent's Oracle threshold, ``ttc_scale · ttc_travel / v`` seconds:
            above 1 it yields to vehicles farther away, below 1 only to nearer ones, 0 to none.
            The ego's is 1. The paper's traffic (every data set) is ``oracle`` at 1.
        reaction_steps: The agent acts on its driver's decision of this many steps before (during
            an episode's first steps, on its first decision): 0 (the paper's) to
            ``MAX_REACTION_STEPS``. The ego's is 0.
    """

    route: tuple[str, ...]
    start_s: float
    beta: float
    agent_id: int
    driver: str = "oracle"
    ttc_scale: float = 1.0
    reaction_steps: int = 0

    def to_dict(self) -> dict[str, Any]:
        """Plain-data form (for files); ``driver``, ``ttc_scale`` and ``reaction_steps`` only
        where not the default, so that the paper's episodes are written as before."""
        data: dict[str, Any] = {
            "route": list(self.route),
            "start_s": self.start_s,
            "beta": self.beta,
            "agent_id": self.agent_id,
        }
        if self.driver != "oracle":
            data["driver"] = self.driver
        if self.ttc_scale != 1.0:
            data["ttc_scale"] = self.ttc_scale
        if self.reaction_steps != 0:
            data["reaction_steps"] = self.reaction_steps
        return data

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> AgentSpec:
        """Inverse of :meth:`to_dict` (values checked by :meth:`EpisodeSpec.validate`)."""
        if not isinstance(data, dict):
            raise TypeError(f"a vehicle must be an object, got {type(data).__name__}")
        route = data["route"]
        if not isinstance(route, list | tuple) or not all(isinstance(r, str) for r in route):
            raise TypeError(f"'route' must be a list of lane ids, got {repr(route)[:80]}")
        driver = data.get("driver", "oracle")
        if not isinstance(driver, str):
            raise TypeError(f"'driver' must be a string, got {short_repr(driver)}")
        return cls(
            tuple(route),
            require_number("start_s", data["start_s"]),
            require_number("beta", data["beta"]),
            require_int("agent_id", data["agent_id"], 0, MAX_AGENT_ID),
            driver,
            require_number("ttc_scale", data.get("ttc_scale", 1.0)),
            require_int("reaction_steps", data.get("reaction_steps", 0), 0, MAX_REACTION_STEPS),
        )


#: The largest episode seed: the worlds hold it as a uint64.
MAX_SEED = 2**64 - 1
#: The largest agent id: the worlds hold it as an int32.
MAX_AGENT_ID = 2**31 - 1


@dataclass(frozen=True)
class EpisodeSpec:
    """The initial state of one episode: the ego first, then up to ``max_agents − 1`` agents.

    Attributes:
        ego: The ego vehicle (``agent_id`` 0).
        agents: The other vehicles, driven by the Oracle.
        ego_priority: The ego's tie-break rank among the agents: in a tie between the ego and agent
            k, the ego has priority iff ``ego_priority < k.agent_id``. Drawn per episode; never
            observed by the ego.
        seed: Seed of the episode's own random draws (the agents' action noise).
    """

    ego: AgentSpec
    agents: tuple[AgentSpec, ...]
    ego_priority: float
    seed: int = 0

    @property
    def vehicles(self) -> tuple[AgentSpec, ...]:
        """Ego first, then the agents."""
        return (self.ego, *self.agents)

    def validate(self, network: RoadNetwork, config: SimConfig) -> None:
        """Check the spec against a map and the simulator's limits.

        Raises:
            SpecError: naming the vehicle and the field that is wrong.
        """
        if len(self.agents) > config.max_agents - 1:
            raise SpecError(
                f"{len(self.agents)} agents given; a world holds at most {config.max_agents - 1} "
                "besides the ego"
            )
        if self.ego.agent_id != 0:
            raise SpecError(f"the ego must have agent_id 0, got {self.ego.agent_id}")
        ids = [a.agent_id for a in self.agents]
        if any(
            isinstance(i, bool) or not isinstance(i, int) or not 1 <= i <= MAX_AGENT_ID for i in ids
        ) or len(set(ids)) != len(ids):
            raise SpecError(
                f"agent ids must be distinct integers ≥ 1 and < 2³¹, got {short_repr(ids)}"
            )
        if not math.isfinite(self.ego_priority) or self.ego_priority in ids:
            raise SpecError(
                f"ego_priority must be a finite number different from every agent id, got "
                f"{self.ego_priority}"
            )
        if (
            isinstance(self.seed, bool)
            or not isinstance(self.seed, int)
            or not 0 <= self.seed <= MAX_SEED
        ):
            raise SpecError(f"seed must be an integer in [0, 2⁶⁴ − 1], got {self.seed!r}")
        for k, vehicle in enumerate(self.vehicles):
            who = "ego" if k == 0 else f"agent {vehicle.agent_id}"
            if len(vehicle.route) > config.max_route_lanes:
                raise SpecError(
                    f"{who}: route has {len(vehicle.route)} lanes; at most "
                    f"{config.max_route_lanes} (SimConfig.max_route_lanes)"
                )
            try:
                network.check_route(vehicle.route)
            except MapError as exc:
                raise SpecError(f"{who}: field 'route': {exc}") from None
            length = network.route_length(vehicle.route)
            if not (math.isfinite(vehicle.start_s) and 0.0 <= vehicle.start_s < length):
                raise SpecError(
                    f"{who}: field 'start_s' = {vehicle.start_s} must lie in [0, {length:.3f}) "
                    "(the route's length)"
                )
            if not (math.isfinite(vehicle.beta) and -1.0 <= vehicle.beta <= 1.0):
                raise SpecError(f"{who}: field 'beta' = {vehicle.beta} must lie in [−1, 1]")
            if vehicle.driver not in AGENT_DRIVERS:
                raise SpecError(
                    f"{who}: field 'driver' = {short_repr(vehicle.driver)} must be one of "
                    f"{', '.join(map(repr, AGENT_DRIVERS))}"
                )
            scale = vehicle.ttc_scale
            if isinstance(scale, bool) or not isinstance(scale, int | float):
                raise SpecError(f"{who}: field 'ttc_scale' must be a number, got {scale!r}")
            if not (math.isfinite(scale) and scale >= 0.0):
                raise SpecError(f"{who}: field 'ttc_scale' = {scale} must be finite and ≥ 0")
            delay = vehicle.reaction_steps
            if (
                isinstance(delay, bool)
                or not isinstance(delay, int)
                or not 0 <= delay <= MAX_REACTION_STEPS
            ):
                raise SpecError(
                    f"{who}: field 'reaction_steps' must be an integer in [0, "
                    f"{MAX_REACTION_STEPS}], got {delay!r}"
                )
            if k == 0 and (vehicle.driver != "oracle" or scale != 1.0 or delay != 0):
                raise SpecError(
                    "ego: it is driven from outside; its 'driver' must be 'oracle', its "
                    f"'ttc_scale' 1 and its 'reaction_steps' 0 (got {vehicle.driver!r}, {scale}, "
                    f"{delay})"
                )

    def to_dict(self) -> dict[str, Any]:
        """Plain-data form (for files)."""
        return {
            "ego": self.ego.to_dict(),
            "agents": [a.to_dict() for a in self.agents],
            "ego_priority": self.ego_priority,
            "seed": self.seed,
        }

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> EpisodeSpec:
        """Inverse of :meth:`to_dict`; raises SpecError naming a missing or mistyped field."""
        try:
            if not isinstance(data, dict) or not isinstance(data["agents"], list):
                raise TypeError("an episode is an object with a list of 'agents'")
            return cls(
                AgentSpec.from_dict(data["ego"]),
                tuple(AgentSpec.from_dict(a) for a in data["agents"]),
                require_number("ego_priority", data["ego_priority"]),
                require_int("seed", data.get("seed", 0), 0, MAX_SEED),
            )
        except KeyError as exc:
            raise SpecError(f"episode record: missing field {exc.args[0]!r}") from None
        except (TypeError, ValueError) as exc:
            raise SpecError(f"episode record: malformed field ({exc})") from None
