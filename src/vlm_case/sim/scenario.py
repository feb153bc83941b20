"""What the simulator drives: a town's course, the true conditions, speeds and the lead.

A :class:`Scenario` is built from a scenario's description
(:class:`vlm_case.scenarios.catalogue.ScenarioSpec`: the paper's, or a user's). The road's
surface is the context's, uniform along the course unless a profile is given; its friction is
the world's (:class:`vlm_case.sim.config.RoadConfig`), not the perception mapping's.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass, field, replace

from vlm_case.constants import KPH
from vlm_case.context.labels import SceneContext
from vlm_case.sim.camera.weather import CarlaConditions
from vlm_case.sim.config import SurfaceFrictionConfig
from vlm_case.sim.friction import FrictionProfile
from vlm_case.sim.lead import LeadBrakeModel, LeadSpec
from vlm_case.sim.surfaces import SurfaceProfile
from vlm_case.validation import require_positive


class ScenarioGroup(enum.StrEnum):
    """The three kinds of scenario, by the lead (the paper's experiment groups)."""

    NO_LEAD = "no_lead"  # the ego alone (the paper's N1-N3)
    CONSTANT_LEAD = "constant_lead"  # a lead at constant speed (L1-L5)
    LEAD_BRAKING = "lead_braking"  # a lead that brakes hard to a stop (C1-C3)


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
