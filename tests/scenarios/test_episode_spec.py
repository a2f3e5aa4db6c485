"""EpisodeSpec (midas.sim.spec): validation errors naming the vehicle and field, and plain-data
round trips. Kept beside the generator that produces specs."""

from __future__ import annotations

import dataclasses
import json
import math
from typing import Any

import numpy as np
import pytest

from midas.errors import SpecError
from midas.roads import RoadNetwork
from midas.sim import AgentSpec, EpisodeSpec, SimConfig

EGO = AgentSpec(("B1", "B7", "B4", "C1"), 10.5, 0.0, 0)
AGENTS = (
    AgentSpec(("B3", "B10", "B0"), 2.0, -0.5, 1),
    AgentSpec(("B5", "B11", "B2", "E7"), 4.0, 0.75, 2),
)
SPEC = EpisodeSpec(EGO, AGENTS, 1.5, seed=7)


def with_agent(k: int, **changes: Any) -> EpisodeSpec:
    agents = list(SPEC.agents)
    agents[k] = dataclasses.replace(agents[k], **changes)
    return dataclasses.replace(SPEC, agents=tuple(agents))


def test_valid_spec(neighborhood: RoadNetwork) -> None:
    SPEC.validate(neighborhood, SimConfig())
    assert SPEC.vehicles == (EGO, *AGENTS)
    EpisodeSpec(EGO, (), 0.5).validate(neighborhood, SimConfig())


def _long_route(network: RoadNetwork, lanes: int) -> tuple[str, ...]:
    route = ["B1"]
    while len(route) < lanes:
        route.append(network.successors(route[-1])[0])
    return tuple(route)


@pytest.mark.parametrize(
    ("make", "expected"),
    [
        (lambda: dataclasses.replace(SPEC, agents=tuple(AgentSpec(("B1",), 0.0, 0.0, i) for i in range(1, 27)), ego_priority=0.5), ["26 agents", "at most 25"]),
        (lambda: dataclasses.replace(SPEC, ego=dataclasses.replace(EGO, agent_id=3)), ["ego", "agent_id 0", "got 3"]),
        (lambda: with_agent(1, agent_id=1), ["agent ids", "distinct", "[1, 1]"]),
        (lambda: with_agent(0, agent_id=0), ["agent ids", "≥ 1"]),
        (lambda: dataclasses.replace(SPEC, ego_priority=2.0), ["ego_priority", "2.0"]),
        (lambda: dataclasses.replace(SPEC, ego_priority=1), ["ego_priority"]),
        (lambda: dataclasses.replace(SPEC, ego_priority=math.nan), ["ego_priority"]),
        (lambda: dataclasses.replace(SPEC, ego_priority=math.inf), ["ego_priority"]),
        (lambda: dataclasses.replace(SPEC, seed=-1), ["seed"]),
        (lambda: dataclasses.replace(SPEC, seed=1.5), ["seed"]),
        (lambda: with_agent(1, route=("B5", "Q7")), ["agent 2", "field 'route'", "'Q7'"]),
        (lambda: dataclasses.replace(SPEC, ego=dataclasses.replace(EGO, route=("B1", "ZZ"))), ["ego", "field 'route'", "'ZZ'"]),
        (lambda: with_agent(0, route=("B3", "B0")), ["agent 1", "field 'route'", "'B0' does not follow lane 'B3'"]),
        (lambda: with_agent(0, route=()), ["agent 1", "field 'route'", "at least one lane"]),
        (lambda: with_agent(0, start_s=-0.1), ["agent 1", "field 'start_s'", "-0.1"]),
        (lambda: with_agent(0, start_s=13 + 5 * math.pi + 13), ["agent 1", "field 'start_s'"]),
        (lambda: with_agent(0, start_s=math.nan), ["agent 1", "field 'start_s'"]),
        (lambda: dataclasses.replace(SPEC, ego=dataclasses.replace(EGO, start_s=1e6)), ["ego", "field 'start_s'"]),
        (lambda: with_agent(1, beta=1.5), ["agent 2", "field 'beta'", "1.5"]),
        (lambda: with_agent(1, beta=-1.01), ["agent 2", "field 'beta'"]),
        (lambda: with_agent(1, beta=math.nan), ["agent 2", "field 'beta'"]),
    ],
)  # fmt: skip
def test_validate_errors(neighborhood: RoadNetwork, make: Any, expected: list[str]) -> None:
    spec = make()
    with pytest.raises(SpecError) as info:
        spec.validate(neighborhood, SimConfig())
    for part in expected:
        assert part in str(info.value), (part, str(info.value))


def test_start_s_bounds_are_half_open(neighborhood: RoadNetwork) -> None:
    length = neighborhood.route_length(AGENTS[0].route)
    with_agent(0, start_s=0.0).validate(neighborhood, SimConfig())
    with_agent(0, start_s=length - 1e-9).validate(neighborhood, SimConfig())
    with pytest.raises(SpecError, match="start_s"):
        with_agent(0, start_s=length).validate(neighborhood, SimConfig())
    with_agent(0, beta=-1.0).validate(neighborhood, SimConfig())
    with_agent(0, beta=1.0).validate(neighborhood, SimConfig())


def test_route_capacity(neighborhood: RoadNetwork) -> None:
    sim = SimConfig()
    fits = _long_route(neighborhood, sim.max_route_lanes)
    dataclasses.replace(SPEC, agents=(AgentSpec(fits, 1.0, 0.0, 1),)).validate(neighborhood, sim)
    too_long = _long_route(neighborhood, sim.max_route_lanes + 1)
    spec = dataclasses.replace(SPEC, agents=(AgentSpec(too_long, 1.0, 0.0, 1),))
    with pytest.raises(SpecError, match=r"agent 1: route has 33 lanes.*max_route_lanes"):
        spec.validate(neighborhood, sim)


def test_agent_limit_follows_the_config(neighborhood: RoadNetwork) -> None:
    with pytest.raises(SpecError, match="2 agents given; a world holds at most 1"):
        SPEC.validate(neighborhood, SimConfig(max_agents=2))


# ----------------------------------------------------------------------------- plain data
def test_round_trip(episodes: Any) -> None:
    assert EpisodeSpec.from_dict(SPEC.to_dict()) == SPEC
    assert EpisodeSpec.from_dict(json.loads(json.dumps(SPEC.to_dict()))) == SPEC
    for seed in range(3):
        spec = episodes.draw(np.random.default_rng(seed), 8)
        assert EpisodeSpec.from_dict(json.loads(json.dumps(spec.to_dict()))) == spec
    assert AgentSpec.from_dict(EGO.to_dict()) == EGO
    assert SPEC.to_dict()["ego"] == {
        "route": ["B1", "B7", "B4", "C1"],
        "start_s": 10.5,
        "beta": 0.0,
        "agent_id": 0,
    }


def test_missing_seed_defaults_to_zero() -> None:
    data = SPEC.to_dict()
    del data["seed"]
    assert EpisodeSpec.from_dict(data).seed == 0


@pytest.mark.parametrize(
    ("edit", "field"),
    [
        (lambda d: d.pop("ego"), "'ego'"),
        (lambda d: d.pop("agents"), "'agents'"),
        (lambda d: d.pop("ego_priority"), "'ego_priority'"),
        (lambda d: d["ego"].pop("route"), "'route'"),
        (lambda d: d["agents"][1].pop("beta"), "'beta'"),
        (lambda d: d["agents"][0].pop("start_s"), "'start_s'"),
        (lambda d: d["agents"][0].pop("agent_id"), "'agent_id'"),
    ],
)
def test_from_dict_missing_field(edit: Any, field: str) -> None:
    data = json.loads(json.dumps(SPEC.to_dict()))
    edit(data)
    with pytest.raises(SpecError, match=f"missing field {field}"):
        EpisodeSpec.from_dict(data)


@pytest.mark.parametrize(
    "edit",
    [
        lambda d: d["ego"].update(start_s="far"),
        lambda d: d.update(ego_priority=None),
        lambda d: d.update(agents=None),
        lambda d: d["agents"][0].update(agent_id="one"),
    ],
)
def test_from_dict_malformed_field(edit: Any) -> None:
    data = json.loads(json.dumps(SPEC.to_dict()))
    edit(data)
    with pytest.raises(SpecError, match="malformed field"):
        EpisodeSpec.from_dict(data)


def test_episode_records_take_no_lax_values() -> None:
    """Issue 13: strings, fractional ids, bools, NaN and seeds beyond 2⁶⁴ − 1 are refused, not
    converted."""
    import copy
    import math

    import numpy as np

    from midas.errors import SpecError
    from midas.roads import builtin_map
    from midas.scenarios import GenericEpisodes
    from midas.sim.spec import EpisodeSpec

    spec = GenericEpisodes(builtin_map()).draw(np.random.default_rng(0), 2)
    good = spec.to_dict()
    assert EpisodeSpec.from_dict(good) == spec
    for path, value in (
        (("seed",), 2**64),
        (("seed",), 1.5),
        (("ego_priority",), "0.5"),
        (("agents", 0, "beta"), "0.5"),
        (("agents", 0, "agent_id"), 1.7),
        (("agents", 0, "agent_id"), True),
        (("ego", "beta"), math.nan),
        (("agents",), {"0": 1}),
    ):
        bad = copy.deepcopy(good)
        parent = bad
        for key in path[:-1]:
            parent = parent[key]
        parent[path[-1]] = value
        with pytest.raises(SpecError, match="malformed field"):
            EpisodeSpec.from_dict(bad)
