"""Scenarios as data: the paper's 66, and any a user describes.

A :class:`ScenarioSpec` is a value that says everything about a scenario (its course, true
conditions, speeds, lead and surfaces along the way) and builds the simulator's
:class:`~vlm_case.sim.scenario.Scenario` and :class:`~vlm_case.sim.route.Route` from it. The
paper's groups (:mod:`vlm_case.scenarios.paper`) are :func:`paper_catalogue`; user-defined
scenarios come from YAML (:mod:`vlm_case.scenarios.scenario_file`). A route other than a
shipped town's travels as its CSV text, so a spec is self-contained: a worker on another
machine needs no file of ours.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass, field, replace

from vlm_case.constants import KPH
from vlm_case.context.labels import RoadSurface, SceneContext
from vlm_case.scenarios.paper import (
    EGO_TARGET_WITH_LEAD_KPH,
    GROUP_CONDITIONS,
    GROUP_CONTROLLERS,
    TOWN_SPEEDS_KPH,
    Group,
    get_condition,
)
from vlm_case.sim.camera.weather import CarlaConditions
from vlm_case.sim.config import RoadConfig
from vlm_case.sim.lead import LeadProfile, LeadSpec
from vlm_case.sim.route import TOWNS, Route, load_route, read_route_csv, route_from_samples
from vlm_case.sim.scenario import Scenario, ScenarioGroup
from vlm_case.sim.surfaces import SurfaceProfile
from vlm_case.validation import (
    ConfigError,
    InvalidInputError,
    require_finite,
    require_in_range,
    require_positive,
)


@dataclass(frozen=True, slots=True)
class RouteSpec:
    """Where a scenario drives: a shipped town's route, or route samples of any map.

    Attributes:
        name: the route's name (a town, or what the user called it).
        csv_text: the route CSV (as ``vlm-case route`` writes it); None for a shipped town.
    """

    name: str
    csv_text: str | None = field(default=None, repr=False)

    def __post_init__(self) -> None:
        if self.csv_text is None and self.name not in TOWNS:
            raise ConfigError(f"route: {self.name!r} is not a shipped town ({', '.join(TOWNS)})")
        if self.csv_text is not None:
            read_route_csv(self.name, text=self.csv_text)  # header and numbers, named errors

    @property
    def digest(self) -> str:
        """What identifies the course: the town's name, or the SHA-256 of the samples."""
        if self.csv_text is None:
            return self.name
        return hashlib.sha256(self.csv_text.encode()).hexdigest()

    def load(self) -> Route:
        """The course: run-up, route and extension."""
        if self.csv_text is None:
            return load_route(self.name)
        return route_from_samples(self.name, read_route_csv(self.name, text=self.csv_text))


@dataclass(frozen=True, slots=True)
class SurfaceChange:
    """The road turns to ``surface`` at ``from_m`` along the route (0 = the route's start;
    the 150 m run-up lies before it); ``friction``, if given, is that stretch's true
    friction in place of the world's value for the surface (``dry`` with 0.15: black ice)."""

    from_m: float
    surface: RoadSurface
    friction: float | None = None

    def __post_init__(self) -> None:
        require_finite("from_m", self.from_m)
        if not isinstance(self.surface, RoadSurface):
            raise ConfigError(f"surface: {self.surface!r} is not one of dry, wet, snow")
        if self.friction is not None:
            require_in_range("friction", self.friction, 0.0, 1.5, low_inclusive=False)


@dataclass(frozen=True, slots=True)
class ScenarioSpec:
    """One scenario as data (see module docstring).

    Attributes:
        scenario_id: unique within a catalogue, e.g. ``town04-C3-90``.
        group: the experiment group (no lead, constant lead, lead braking).
        condition_id: the paper's condition (N1-N3, L1-L5, C1-C3) or ``"custom"``.
        route: the course.
        context: the true scene context where the route starts.
        conditions: the weather and lights the camera renders.
        target_speed_mps: the ego's target speed.
        lead: the lead's profile, or None.
        surfaces: where the surface changes along the route (none: the context's surface
            everywhere).
        swept_speed_kph: the speed the paper sweeps (the ego target without a lead, else the
            lead's), the tables' key.
    """

    scenario_id: str
    group: ScenarioGroup
    condition_id: str
    route: RouteSpec
    context: SceneContext
    conditions: CarlaConditions
    target_speed_mps: float
    lead: LeadSpec | None
    surfaces: tuple[SurfaceChange, ...] = ()
    swept_speed_kph: float = 0.0

    def __post_init__(self) -> None:
        require_positive("target_speed_mps", self.target_speed_mps)
        starts = [change.from_m for change in self.surfaces]
        if starts != sorted(starts) or len(set(starts)) != len(starts):
            raise ConfigError("surfaces: from_m must strictly increase")

    def build(self, road: RoadConfig, route: Route | None = None) -> tuple[Scenario, Route]:
        """The simulator's scenario and its course (``route`` if already loaded)."""
        course = route if route is not None else self.route.load()
        profile = None
        if self.surfaces:
            start = course.route_start_s_m
            starts = [0.0] + [start + change.from_m for change in self.surfaces]
            surfaces = [self.context.road_surface] + [change.surface for change in self.surfaces]
            frictions = [None] + [change.friction for change in self.surfaces]
            # A change at or before the course's start replaces the starting surface.
            while len(starts) > 1 and starts[1] <= 0.0:
                del starts[0], surfaces[0], frictions[0]
                starts[0] = 0.0
            overrides = tuple(frictions) if any(f is not None for f in frictions) else ()
            profile = SurfaceProfile(tuple(starts), tuple(surfaces), overrides)
        context = self.context
        if profile is not None:
            context = replace(context, road_surface=profile.at(0.0))
        scenario = Scenario(
            town=self.route.name,
            condition_id=self.condition_id,
            context=context,
            group=self.group,
            target_speed_mps=self.target_speed_mps,
            lead=self.lead,
            surfaces=profile,
            road_friction=road.friction,
            conditions=self.conditions,
            name=self.scenario_id,
        )
        return scenario, course


def paper_spec(town: str, condition_id: str, speed_kph: float) -> ScenarioSpec:
    """One of the paper's scenarios: ``speed_kph`` is the ego target (N) or lead speed (L, C).

    Any speed may be asked for (the paper sweeps :data:`~.paper.TOWN_SPEEDS_KPH`).

    Raises:
        InvalidInputError: an unknown town or condition, or a speed that is not > 0.
    """
    key = town.lower() if isinstance(town, str) else town
    if key not in TOWN_SPEEDS_KPH:
        raise InvalidInputError(f"unknown town {town!r}; known: {', '.join(TOWN_SPEEDS_KPH)}")
    try:
        condition = get_condition(condition_id)
    except ValueError as error:
        raise InvalidInputError(str(error)) from None
    if not speed_kph > 0.0:
        raise InvalidInputError(f"speed_kph: must be > 0, got {speed_kph!r}")
    lead = None
    target_kph = speed_kph
    if condition.group is not ScenarioGroup.NO_LEAD:
        profile = (
            LeadProfile.BRAKE_TO_STOP
            if condition.group is ScenarioGroup.LEAD_BRAKING
            else LeadProfile.CONSTANT_SPEED
        )
        lead = LeadSpec(profile=profile, speed_mps=speed_kph * KPH)
        target_kph = EGO_TARGET_WITH_LEAD_KPH[key]
    return ScenarioSpec(
        scenario_id=f"{key}-{condition.condition_id}-{round(speed_kph)}",
        group=condition.group,
        condition_id=condition.condition_id,
        route=RouteSpec(key),
        context=condition.context,
        conditions=condition.look,
        target_speed_mps=target_kph * KPH,
        lead=lead,
        swept_speed_kph=speed_kph,
    )


def paper_scenario(
    town: str, condition_id: str, speed_kph: float, road: RoadConfig | None = None
) -> Scenario:
    """The simulator's scenario of :func:`paper_spec` (on the world's ``road``, the default
    friction table if omitted); its course is ``load_route(town)``."""
    scenario, _ = paper_spec(town, condition_id, speed_kph).build(
        road if road is not None else RoadConfig()
    )
    return scenario


def paper_catalogue(groups: tuple[ScenarioGroup, ...] = tuple(ScenarioGroup)) -> list[ScenarioSpec]:
    """The paper's scenarios of ``groups`` (all three: 18 no-lead, 30 constant-lead, 18
    lead-braking), in the paper's order: condition, town, speed."""
    return [
        paper_spec(town, condition, speed)
        for group in groups
        for condition in GROUP_CONDITIONS[group]
        for town, speeds in TOWN_SPEEDS_KPH.items()
        for speed in speeds
    ]


def group_plan(group: Group) -> dict[ScenarioGroup, tuple[str, ...]]:
    """The scenario groups behind a selectable group, each with the paper's controllers.

    ``all`` is every run behind Tables 2-5: no-lead with its three controllers, constant-lead
    with its four, lead braking with the four of Table 2 and the two ablation variants.
    """
    if group is Group.ALL:
        braking = GROUP_CONTROLLERS[Group.LEAD_BRAKING] + tuple(
            name
            for name in GROUP_CONTROLLERS[Group.ABLATION]
            if name not in GROUP_CONTROLLERS[Group.LEAD_BRAKING]
        )
        return {
            ScenarioGroup.NO_LEAD: GROUP_CONTROLLERS[Group.NO_LEAD],
            ScenarioGroup.CONSTANT_LEAD: GROUP_CONTROLLERS[Group.CONSTANT_LEAD],
            ScenarioGroup.LEAD_BRAKING: braking,
        }
    return {group.scenario_group: GROUP_CONTROLLERS[group]}
