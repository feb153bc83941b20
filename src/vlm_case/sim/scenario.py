"""The paper's scenarios: a town, a condition and a swept speed (SPEC §6).

No-lead N1-N3 sweep the ego's target speed; constant-lead L1-L5 and lead-braking C1-C3 sweep
the lead's speed while the ego targets 60 km/h on Town03 and 90 km/h on Town04. The road's
surface is the condition's, uniform along the course unless a profile is given; its friction
is the world's (:class:`vlm_case.sim.surfaces.RoadConfig`), not the perception mapping's.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass, field, replace

from vlm_case.context.conditions import get_condition
from vlm_case.context.labels import SceneContext
from vlm_case.sim.camera.weather import SCENARIO_CONDITIONS, CarlaConditions
from vlm_case.sim.config import RoadConfig, SurfaceFrictionConfig
from vlm_case.sim.friction import FrictionProfile
from vlm_case.sim.lead import LeadBrakeModel, LeadProfile, LeadSpec
from vlm_case.sim.surfaces import SurfaceProfile
from vlm_case.validation import InvalidInputError, require_positive

KPH = 1.0 / 3.6

TOWN_SPEEDS_KPH: dict[str, tuple[float, ...]] = {
    "town03": (40.0, 50.0, 60.0),
    "town04": (70.0, 80.0, 90.0),
}
"""The speeds swept on each town."""

EGO_TARGET_WITH_LEAD_KPH: dict[str, float] = {"town03": 60.0, "town04": 90.0}
"""The ego's target speed in the constant-lead and lead-braking groups."""


class ScenarioGroup(enum.StrEnum):
    """The paper's three experiment groups."""

    NO_LEAD = "no_lead"
    CONSTANT_LEAD = "constant_lead"
    LEAD_BRAKING = "lead_braking"


_GROUP_BY_PREFIX = {
    "N": ScenarioGroup.NO_LEAD,
    "L": ScenarioGroup.CONSTANT_LEAD,
    "C": ScenarioGroup.LEAD_BRAKING,
}


@dataclass(frozen=True, slots=True)
class Scenario:
    """One scenario: where, under which condition, how fast, with which lead.

    Attributes:
        town: ``"town03"`` or ``"town04"``.
        condition_id: N1-N3, L1-L5 or C1-C3.
        context: the condition's true scene context (its surface: where the course starts).
        group: the experiment group.
        target_speed_mps: the ego's target speed.
        lead: the lead's profile, or None without a lead.
        surfaces: the road's surface along the course (the context's surface everywhere
            unless given).
        road_friction: the true friction of each surface (the world's, not Phi's).
        conditions: the CARLA-style weather and lights the camera renders.
        name: the scenario's id when it is not one of the paper's (see ``scenario_id``).
    """

    town: str
    condition_id: str
    context: SceneContext
    group: ScenarioGroup
    target_speed_mps: float
    lead: LeadSpec | None
    surfaces: SurfaceProfile | None = None
    road_friction: SurfaceFrictionConfig = field(default_factory=SurfaceFrictionConfig)
    conditions: CarlaConditions | None = None
    name: str | None = None

    def __post_init__(self) -> None:
        require_positive("target_speed_mps", self.target_speed_mps)
        if self.surfaces is None:
            uniform = SurfaceProfile.uniform(self.context.road_surface)
            object.__setattr__(self, "surfaces", uniform)
        if self.conditions is None and self.condition_id in SCENARIO_CONDITIONS:
            object.__setattr__(self, "conditions", SCENARIO_CONDITIONS[self.condition_id])

    @property
    def surface_profile(self) -> SurfaceProfile:
        """The road's surfaces along the course."""
        assert self.surfaces is not None  # set in __post_init__
        return self.surfaces

    @property
    def friction(self) -> FrictionProfile:
        """The true road friction along the course."""
        return self.surface_profile.friction(self.road_friction)

    def truth_at(self, s_m: float) -> SceneContext:
        """The true scene context at course arc length ``s_m`` (the surface under the car)."""
        return self.truth_ahead(s_m, 0.0)

    def truth_ahead(self, s_m: float, lookahead_m: float) -> SceneContext:
        """The true context with the least-grip surface within ``lookahead_m`` ahead of
        ``s_m`` (``truth_at`` when 0): what a reader of the road in view would report."""
        surface = self.surface_profile.least_grip_over(s_m, s_m + lookahead_m, self.road_friction)
        if surface is self.context.road_surface:
            return self.context
        return replace(self.context, road_surface=surface)

    @property
    def scenario_id(self) -> str:
        """A stable id, e.g. ``town04-C3-90`` (``-ideal-lead`` when the lead ignores grip),
        or the ``name`` a user-defined scenario was given."""
        if self.name is not None:
            return self.name
        swept = self.lead.speed_mps if self.lead is not None else self.target_speed_mps
        ideal = self.lead is not None and self.lead.brake_model is LeadBrakeModel.IDEAL
        return f"{self.town}-{self.condition_id}-{round(swept / KPH)}" + (
            "-ideal-lead" if ideal else ""
        )


def make_scenario(
    town: str,
    condition_id: str,
    speed_kph: float,
    road: RoadConfig | None = None,
) -> Scenario:
    """Build a scenario; ``speed_kph`` is the ego target (N) or the lead speed (L, C).

    Args:
        town: ``"town03"`` or ``"town04"``.
        condition_id: N1-N3, L1-L5 or C1-C3.
        speed_kph: the swept speed.
        road: the world's true friction per surface (the defaults if omitted).

    Raises:
        InvalidInputError: unknown town or condition, or a non-positive speed.
    """
    key = town.lower()
    if key not in TOWN_SPEEDS_KPH:
        raise InvalidInputError(f"unknown town {town!r}; known: {', '.join(TOWN_SPEEDS_KPH)}")
    try:
        condition = get_condition(condition_id)
    except ValueError as error:
        raise InvalidInputError(str(error)) from None
    if not speed_kph > 0.0:
        raise InvalidInputError(f"speed_kph: must be > 0, got {speed_kph!r}")
    world = road if road is not None else RoadConfig()
    group = _GROUP_BY_PREFIX[condition.condition_id[0]]
    if group is ScenarioGroup.NO_LEAD:
        return Scenario(
            key,
            condition.condition_id,
            condition.context,
            group,
            speed_kph * KPH,
            None,
            road_friction=world.friction,
        )
    profile = (
        LeadProfile.BRAKE_TO_STOP
        if group is ScenarioGroup.LEAD_BRAKING
        else LeadProfile.CONSTANT_SPEED
    )
    lead = LeadSpec(profile=profile, speed_mps=speed_kph * KPH)
    target = EGO_TARGET_WITH_LEAD_KPH[key] * KPH
    return Scenario(
        key,
        condition.condition_id,
        condition.context,
        group,
        target,
        lead,
        road_friction=world.friction,
    )


def paper_scenarios(road: RoadConfig | None = None) -> list[Scenario]:
    """The paper's 66 scenarios (18 no-lead, 30 constant-lead, 18 lead-braking)."""
    groups = (("N1", "N2", "N3"), ("L1", "L2", "L3", "L4", "L5"), ("C1", "C2", "C3"))
    return [
        make_scenario(town, condition, speed, road)
        for conditions in groups
        for condition in conditions
        for town, speeds in TOWN_SPEEDS_KPH.items()
        for speed in speeds
    ]
