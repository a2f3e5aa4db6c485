"""Typed, validated configuration of the simulator (dynamics, Oracle, reward, observation)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields
from typing import Any, Literal, get_args

from midas.errors import ConfigError
from midas.validate import is_finite_number, require_int, require_number, require_positive

#: Observation feature groups, in row order, with their widths (``waypoints`` is 2 per waypoint).
FEATURE_GROUPS: tuple[str, ...] = ("position", "velocity", "heading", "waypoints", "ttc", "gap")
#: Names of the reward terms, in the order of ``World.reward_terms``' last axis.
REWARD_TERMS: tuple[str, ...] = ("time", "speed", "timeout", "stalemate", "collision", "follow")

CollisionShape = Literal["circle", "rectangle"]
#: The footprint shapes of ``SimConfig.collision_shape``.
COLLISION_SHAPES: tuple[str, ...] = get_args(CollisionShape)


@dataclass(frozen=True)
class RewardConfig:
    """Coefficients (w, b) of the reward terms, each worth w·β + b (paper appendix, eq. 8).

    Attributes:
        time: Paid every step.
        speed: Paid when the ego moved this step.
        timeout: Paid on the step that reaches ``max_steps``.
        stalemate: Paid while the ego and every agent in its observation range have stood still
            for ``SimConfig.stalemate_steps`` consecutive steps.
        collision: Paid on the ego's collision.
        follow_weight: Scale of the follow penalty weight·(tanh(d/2) − 1), paid while the footprint
            gap d to the nearest vehicle ahead on the ego's route is within
            ``SimConfig.follow_reward_range`` (β-independent, in [−weight, 0]).
    """

    time: tuple[float, float] = (-0.05, -0.15)
    speed: tuple[float, float] = (0.5, 1.5)
    timeout: tuple[float, float] = (-5.0, -20.0)
    stalemate: tuple[float, float] = (-0.5, -1.5)
    collision: tuple[float, float] = (-5.0, -45.0)
    follow_weight: float = 1.0

    def __post_init__(self) -> None:
        for f in ("time", "speed", "timeout", "stalemate", "collision"):
            value = getattr(self, f)
            if (
                not isinstance(value, tuple)
                or len(value) != 2
                or not all(is_finite_number(v) for v in value)
            ):
                raise ConfigError(
                    f"reward.{f} must be a pair (w, b) of finite numbers, got {value!r}"
                )
        require_number("reward.follow_weight", self.follow_weight)
        if self.follow_weight < 0:
            raise ConfigError(f"reward.follow_weight must be ≥ 0, got {self.follow_weight}")


#: Upper bounds of the physical settings, in their units: far beyond any town street, well below
#: values that make the geometry meaningless (a step of 10³⁰⁸ s reaches every goal at once, a
#: vehicle of 10³⁰⁸ m overflows the contact test and never collides).
_PHYSICAL_BOUNDS: dict[str, float] = {
    "dt": 1.0,
    "vehicle_length": 50.0,
    "vehicle_width": 50.0,
    "collision_margin": 50.0,
    "goal_tolerance": 50.0,
    "ttc_travel": 1000.0,
    "follow_distance": 1000.0,
    "observation_range": 1000.0,
    "waypoint_spacing": 100.0,
    "position_scale": 1e6,
    "velocity_scale": 1e6,
    "follow_reward_range": 1000.0,
    "front_lookahead": 10000.0,
}
_BOUND_REASON = "a town's scale: seconds and metres"
#: The fastest a driver type may drive, m/s (360 km/h).
MAX_SPEED = 100.0

#: The SimConfig fields that shape what the ego observes (its features and their scales, the
#: TTCs' horizon): a network trained under other values of them reads its inputs wrongly.
OBSERVATION_FIELDS: tuple[str, ...] = (
    "dt",
    "horizon_steps",
    "observation_range",
    "num_waypoints",
    "waypoint_spacing",
    "features",
    "position_scale",
    "velocity_scale",
    "max_agents",
)


@dataclass(frozen=True)
class SimConfig:
    """Simulator settings. Defaults follow the paper, then the original implementation.

    Attributes:
        dt: Step length, seconds.
        max_steps: Episode time limit T_max, steps (the episode is truncated when reached).
        horizon_steps: Prediction horizon of the TTC tables, steps (2 s at dt = 0.1 s).
        speed_slope: w of the desired speed v = w·β + b, m/s.
        speed_offset: b of the desired speed, m/s.
        collision_shape: ``"circle"`` (the original: centres closer than the two footprints'
            circumscribed radii plus ``collision_margin``) or ``"rectangle"`` (oriented
            rectangles, each grown by half the margin on every side, overlap).
        vehicle_length: Footprint length, metres.
        vehicle_width: Footprint width, metres.
        collision_margin: δ_collision, metres.
        ttc_travel: An agent considers the others whose TTC is within this much of its own travel,
            metres (threshold ttc_travel / v seconds).
        follow_distance: The Car Follower stops while the footprint gap to a vehicle ahead on its
            route is within this, metres (1 + 0.3·9.2).
        observation_range: The ego observes agents whose footprint gap is within this, metres.
        num_waypoints: K, waypoints of each agent's route ahead in the observation.
        waypoint_spacing: Arc-length spacing of those waypoints, metres.
        features: Observation feature groups switched on, a subset of ``FEATURE_GROUPS``.
        position_scale: Positions and waypoints are divided by this (metres) and clipped to [−1, 1].
        velocity_scale: Velocities are divided by this (m/s) and clipped to [−1, 1].
        action_noise: Probability p that a non-ego agent's action is flipped each step.
        goal_tolerance: A vehicle has reached its goal within this arc length of its route's end.
        stalemate_steps: Consecutive standstill steps that make a stalemate.
        follow_reward_range: Range of the follow penalty, metres of footprint gap.
        front_lookahead: How far ahead along its route a vehicle looks for the car ahead, metres.
        max_agents: Rows per world (ego included): 26 in the paper.
        max_route_lanes: Capacity of a route, lanes.
        reward: Reward coefficients.
    """

    dt: float = 0.1
    max_steps: int = 200
    horizon_steps: int = 20
    speed_slope: float = 2.7
    speed_offset: float = 8.3
    collision_shape: CollisionShape = "circle"
    vehicle_length: float = 2.0
    vehicle_width: float = 2.0
    collision_margin: float = 1.0
    ttc_travel: float = 9.2
    follow_distance: float = 3.76
    observation_range: float = 10.0
    num_waypoints: int = 10
    waypoint_spacing: float = 1.0
    features: tuple[str, ...] = FEATURE_GROUPS
    position_scale: float = 25.0
    velocity_scale: float = 22.0
    action_noise: float = 0.0
    goal_tolerance: float = 0.5
    stalemate_steps: int = 4
    follow_reward_range: float = 10.0
    front_lookahead: float = 40.0
    max_agents: int = 26
    max_route_lanes: int = 32
    reward: RewardConfig = field(default_factory=RewardConfig)

    def __post_init__(self) -> None:
        def positive(name: str) -> None:
            require_positive(name, getattr(self, name))

        def positive_int(name: str, low: int = 1, high: int = 1_000_000) -> None:
            # The upper bound keeps the arrays the counts size, and the float copies the kernels
            # read (midas.sim.state.Constants), within reach.
            require_int(name, getattr(self, name), low, high)

        for name in (
            "dt",
            "vehicle_length",
            "vehicle_width",
            "ttc_travel",
            "follow_distance",
            "observation_range",
            "waypoint_spacing",
            "position_scale",
            "velocity_scale",
            "follow_reward_range",
            "front_lookahead",
        ):
            positive(name)
        for name in ("max_steps", "stalemate_steps"):
            positive_int(name)
        positive_int("horizon_steps", 1, 1000)
        positive_int("num_waypoints", 0, 1000)
        positive_int("max_agents", 2)
        positive_int("max_route_lanes", 2, 1000)
        if self.max_agents > 64:
            raise ConfigError(f"max_agents must be at most 64, got {self.max_agents}")
        if self.collision_shape not in COLLISION_SHAPES:
            raise ConfigError(
                f"collision_shape must be one of {', '.join(map(repr, COLLISION_SHAPES))}, "
                f"got {self.collision_shape!r}"
            )
        for name in (
            "collision_margin",
            "goal_tolerance",
            "action_noise",
            "speed_slope",
            "speed_offset",
        ):
            require_number(name, getattr(self, name))
        if self.collision_margin < 0:
            raise ConfigError(f"collision_margin must be ≥ 0, got {self.collision_margin}")
        if self.goal_tolerance < 0:
            raise ConfigError(f"goal_tolerance must be ≥ 0, got {self.goal_tolerance}")
        if not (0.0 <= self.action_noise <= 1.0):
            raise ConfigError(
                f"action_noise must be a probability in [0, 1], got {self.action_noise}"
            )
        for name, bound in _PHYSICAL_BOUNDS.items():
            if getattr(self, name) > bound:
                raise ConfigError(
                    f"{name} must be at most {bound:g} ({_BOUND_REASON}), got {getattr(self, name)}"
                )
        low = self.speed_offset - abs(self.speed_slope)
        if low <= 0:
            raise ConfigError(
                "speed_slope and speed_offset must give a positive speed for every β in [−1, 1] "
                f"(got v(β) = {self.speed_slope}·β + {self.speed_offset})"
            )
        if self.speed_offset + abs(self.speed_slope) > MAX_SPEED:
            raise ConfigError(
                f"speed_slope and speed_offset must keep every speed at most {MAX_SPEED:g} m/s "
                f"(got v(β) = {self.speed_slope}·β + {self.speed_offset})"
            )
        features = self.features
        if (
            not isinstance(features, tuple)
            or not features
            or not all(isinstance(g, str) and g in FEATURE_GROUPS for g in features)
            or len(set(features)) != len(features)
        ):
            raise ConfigError(
                f"features must be distinct names from {', '.join(FEATURE_GROUPS)} "
                f"(at least one), got {self.features!r}"
            )
        if self.features == ("waypoints",) and self.num_waypoints == 0:
            raise ConfigError("features select only waypoints but num_waypoints is 0")
        if not isinstance(self.reward, RewardConfig):
            raise ConfigError("reward must be a RewardConfig")

    # ------------------------------------------------------------------ derived values
    @property
    def footprint_radius(self) -> float:
        """Radius of a footprint's circumscribed circle, metres (√2 for 2 m × 2 m)."""
        return math.hypot(self.vehicle_length, self.vehicle_width) / 2.0

    @property
    def collision_distance(self) -> float:
        """Centre distance below which circular footprints collide, metres (2√2 + 1)."""
        return 2.0 * self.footprint_radius + self.collision_margin

    @property
    def max_speed(self) -> float:
        """Fastest desired speed, m/s."""
        return self.speed_offset + abs(self.speed_slope)

    def speed(self, beta: float) -> float:
        """Desired speed of a driver of type β, m/s."""
        return self.speed_slope * beta + self.speed_offset

    def feature_widths(self) -> dict[str, int]:
        """Width of each feature group that is switched on, in row order."""
        widths = {
            "position": 2,
            "velocity": 2,
            "heading": 2,
            "waypoints": 2 * self.num_waypoints,
            "ttc": 4,
            "gap": 1,
        }
        return {g: widths[g] for g in FEATURE_GROUPS if g in self.features}

    @property
    def num_features(self) -> int:
        """Width F of an observation row."""
        return sum(self.feature_widths().values())

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> SimConfig:
        """Build from a plain mapping (e.g. a parsed config file), rejecting unknown keys."""
        names = {f.name for f in fields(cls)}
        unknown = sorted(set(data) - names)
        if unknown:
            raise ConfigError(
                f"unknown simulator setting(s) {', '.join(unknown)}; known: {', '.join(sorted(names))}"
            )
        values = dict(data)
        if "reward" in values and not isinstance(values["reward"], dict | RewardConfig):
            raise ConfigError(f"reward must be an object of reward terms, got {values['reward']!r}")
        if "reward" in values and isinstance(values["reward"], dict):
            rnames = {f.name for f in fields(RewardConfig)}
            bad = sorted(set(values["reward"]) - rnames)
            if bad:
                raise ConfigError(
                    f"unknown reward term(s) {', '.join(bad)}; known: {', '.join(sorted(rnames))}"
                )
            reward: dict[str, Any] = {
                k: tuple(v) if isinstance(v, list) else v for k, v in values["reward"].items()
            }
            values["reward"] = RewardConfig(**reward)
        if "features" in values and isinstance(values["features"], list):
            values["features"] = tuple(values["features"])
        return cls(**values)
