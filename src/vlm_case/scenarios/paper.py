"""What the paper fixes, in one place: its conditions, towns and speeds, which controllers ran
in which group, what it calls them, and what it found.

Everything else reads this module: the scenario catalogue, the tables and figures, the
report's side-by-side with the paper, the studies and the command line.

- **Conditions** (N1-N3, L1-L5, C1-C3): the paper's supplementary scenario files define each
  by its CARLA weather preset, streetlights, the ego's lights and a snow overlay (the camera's
  look, in CARLA's terms) together with the context a perfect model reports (the files'
  ``snow_slush`` surface is our ``snow``). The looks use CARLA 0.9.16's presets
  (:mod:`vlm_case.sim.camera.weather`); ``HeavyFogNoon`` is ours, as the files name a
  ``HeavyFog`` that CARLA does not define.
- **Towns and speeds**: no-lead runs sweep the ego's target speed, the lead groups the lead's
  speed with the ego at 60 km/h on Town03 and 90 km/h on Town04.
- **Controllers per group**: those of the paper's Tables 2-5.
- **Claims**: the paper's findings that the report sets beside our runs.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass, replace

from vlm_case.context.labels import (
    IlluminationAssistance,
    RoadSurface,
    SceneContext,
    TimeOfDay,
    Weather,
)
from vlm_case.sim.camera.weather import PRESETS, CarlaConditions, VehicleLights
from vlm_case.sim.scenario import ScenarioGroup


@dataclass(frozen=True, slots=True)
class Condition:
    """One of the paper's evaluation conditions.

    Attributes:
        condition_id: N1-N3, L1-L5 or C1-C3.
        group: the experiment group it belongs to.
        label: as the tables print it (``"C3 snow"``).
        description: in words (``"snow, clear night, strong light"``).
        context: the context a perfect model reports.
        look: the CARLA weather and lights the camera renders.
    """

    condition_id: str
    group: ScenarioGroup
    label: str
    description: str
    context: SceneContext
    look: CarlaConditions


_NO_LEAD, _CONSTANT, _BRAKING = (
    ScenarioGroup.NO_LEAD,
    ScenarioGroup.CONSTANT_LEAD,
    ScenarioGroup.LEAD_BRAKING,
)
_DRY, _WET, _SNOW = RoadSurface.DRY, RoadSurface.WET, RoadSurface.SNOW
_CLEAR, _RAIN, _FOG = Weather.CLEAR, Weather.HEAVY_RAIN, Weather.DENSE_FOG
_DAY, _NIGHT = TimeOfDay.DAY, TimeOfDay.NIGHT
_NONE, _PARTIAL, _STRONG = (
    IlluminationAssistance.NONE,
    IlluminationAssistance.PARTIAL,
    IlluminationAssistance.STRONG,
)
_HIGH, _LOW = VehicleLights.HIGH, VehicleLights.LOW
_CLEAR_NOON, _HARD_RAIN_NIGHT = PRESETS["ClearNoon"], PRESETS["HardRainNight"]
_CLEAR_NIGHT = PRESETS["ClearNight"]


def _condition(
    condition_id: str,
    group: ScenarioGroup,
    label: str,
    description: str,
    context: tuple[RoadSurface, Weather, TimeOfDay, IlluminationAssistance],
    look: CarlaConditions,
) -> Condition:
    return Condition(condition_id, group, label, description, SceneContext(*context), look)


CONDITIONS: dict[str, Condition] = {
    c.condition_id: c
    for c in (
        _condition(
            "N1", _NO_LEAD, "N1 dry", "dry, clear noon", (_DRY, _CLEAR, _DAY, _NONE), _CLEAR_NOON
        ),
        _condition(
            "N2",
            _NO_LEAD,
            "N2 wet",
            "wet, hard rain, noon",
            (_WET, _RAIN, _DAY, _NONE),
            PRESETS["HardRainNoon"],
        ),
        _condition(
            "N3",
            _NO_LEAD,
            "N3 snow",
            "snow and slush, clear noon",
            (_SNOW, _CLEAR, _DAY, _NONE),
            replace(_CLEAR_NOON, snow=True),
        ),
        _condition(
            "L1", _CONSTANT, "L1 clear day", "clear day", (_DRY, _CLEAR, _DAY, _NONE), _CLEAR_NOON
        ),
        _condition(
            "L2",
            _CONSTANT,
            "L2 fog day",
            "fog, day",
            (_DRY, _FOG, _DAY, _NONE),
            PRESETS["HeavyFogNoon"],
        ),
        _condition(
            "L3",
            _CONSTANT,
            "L3 night strong",
            "clear night, strong light",
            (_DRY, _CLEAR, _NIGHT, _STRONG),
            replace(_CLEAR_NIGHT, streetlights=True, vehicle_lights=_HIGH),
        ),
        _condition(
            "L4",
            _CONSTANT,
            "L4 night partial",
            "clear night, partial light",
            (_DRY, _CLEAR, _NIGHT, _PARTIAL),
            replace(_CLEAR_NIGHT, vehicle_lights=_LOW),
        ),
        _condition(
            "L5",
            _CONSTANT,
            "L5 night none",
            "clear night, no light",
            (_DRY, _CLEAR, _NIGHT, _NONE),
            _CLEAR_NIGHT,
        ),
        _condition(
            "C1", _BRAKING, "C1 dry", "dry, clear day", (_DRY, _CLEAR, _DAY, _NONE), _CLEAR_NOON
        ),
        _condition(
            "C2",
            _BRAKING,
            "C2 wet",
            "wet, heavy rain, night, partial light",
            (_WET, _RAIN, _NIGHT, _PARTIAL),
            replace(_HARD_RAIN_NIGHT, vehicle_lights=_HIGH),
        ),
        _condition(
            "C3",
            _BRAKING,
            "C3 snow",
            "snow, clear night, strong light",
            (_SNOW, _CLEAR, _NIGHT, _STRONG),
            replace(_CLEAR_NIGHT, streetlights=True, vehicle_lights=_HIGH, snow=True),
        ),
    )
}
"""The paper's conditions by id, in the paper's order."""

GROUP_CONDITIONS: dict[ScenarioGroup, tuple[str, ...]] = {
    group: tuple(c.condition_id for c in CONDITIONS.values() if c.group is group)
    for group in ScenarioGroup
}
"""The conditions of each of the paper's groups."""


def get_condition(condition_id: str) -> Condition:
    """Look up a condition by id (e.g. ``"C3"``, any case), with a clear error for others.

    Raises:
        ValueError: an unknown id (the message lists the known ones).
    """
    try:
        return CONDITIONS[condition_id.upper()]
    except (KeyError, AttributeError):
        raise ValueError(
            f"unknown condition {condition_id!r}; known: {', '.join(CONDITIONS)}"
        ) from None


TOWN_SPEEDS_KPH: dict[str, tuple[float, ...]] = {
    "town03": (40.0, 50.0, 60.0),
    "town04": (70.0, 80.0, 90.0),
}
"""The speeds swept on each town (the ego's target without a lead, else the lead's)."""

EGO_TARGET_WITH_LEAD_KPH: dict[str, float] = {"town03": 60.0, "town04": 90.0}
"""The ego's target speed in the constant-lead and lead-braking groups (each town's top
swept speed)."""

PAPER_SEEDS = (0, 1, 2)
"""The three runs of each scenario."""


class Group(enum.StrEnum):
    """A selectable set of the paper's runs: one of its three groups, its ablation, or all."""

    NO_LEAD = ScenarioGroup.NO_LEAD.value
    CONSTANT_LEAD = ScenarioGroup.CONSTANT_LEAD.value
    LEAD_BRAKING = ScenarioGroup.LEAD_BRAKING.value
    ABLATION = "ablation"
    ALL = "all"

    @classmethod
    def _missing_(cls, value: object) -> Group | None:
        # The lead-braking group's name before it agreed with ScenarioGroup's.
        return cls.LEAD_BRAKING if value == "lead_brake" else None

    @property
    def scenario_group(self) -> ScenarioGroup:
        """The scenarios it drives (the ablation drives the lead-braking group's)."""
        if self is Group.ALL:
            raise ValueError("'all' spans every scenario group")
        if self is Group.ABLATION:
            return ScenarioGroup.LEAD_BRAKING
        return ScenarioGroup(self.value)


GROUP_CONTROLLERS: dict[Group, tuple[str, ...]] = {
    Group.NO_LEAD: ("base-mpc", "fixed-envelope-mpc", "case-mpc"),
    Group.CONSTANT_LEAD: ("base-mpc", "vlm-mpc", "fixed-envelope-mpc", "case-mpc"),
    Group.LEAD_BRAKING: ("base-mpc", "vlm-mpc", "fixed-envelope-mpc", "case-mpc"),
    Group.ABLATION: (
        "fixed-envelope-mpc",
        "visibility-only-mpc",
        "friction-only-mpc",
        "case-mpc",
    ),
}
"""The controllers each group is run with in the paper's tables (Tables 2-5)."""

CONTROLLER_LABELS: dict[str, str] = {
    "base-mpc": "Base MPC",
    "vlm-mpc": "VLM-MPC",
    "fixed-envelope-mpc": "Fixed-Envelope MPC",
    "visibility-only-mpc": "Visibility-only adaptation",
    "friction-only-mpc": "Friction-only adaptation",
    "case-mpc": "VLM-CASE-MPC (Ours)",
    "pure-pursuit": "Pure pursuit",
    "pure-pursuit+filter": "Pure pursuit + safety filter",
}
"""Controllers as the paper names them (and the project's two references)."""

METHOD = "case-mpc"
"""The paper's method, VLM-CASE-MPC."""


class ClaimKind(enum.StrEnum):
    """What a claim is measured by."""

    SUCCESS = "success"  # the share of the selected runs that succeed
    GAP_TREND = "gap_trend"  # the mean gap of successful runs, condition by condition


@dataclass(frozen=True, slots=True)
class Claim:
    """One of the paper's findings, and the runs that test it.

    Attributes:
        finding: what the paper finds, in words.
        published: the paper's figure for it.
        controllers: the runs' controllers (empty: every controller).
        conditions: the runs' conditions (empty: every condition).
        kind: how it is measured.
    """

    finding: str
    published: str
    controllers: tuple[str, ...] = ()
    conditions: tuple[str, ...] = ()
    kind: ClaimKind = ClaimKind.SUCCESS


_BRAKING_IDS = GROUP_CONDITIONS[ScenarioGroup.LEAD_BRAKING]

CLAIMS: tuple[Claim, ...] = (
    Claim("VLM-CASE-MPC succeeds in every run of every group", "198/198", (METHOD,)),
    Claim(
        "Base MPC leaves the lane on snow without a lead",
        "6/18 succeed, at the lowest speeds",
        ("base-mpc",),
        ("N3",),
    ),
    Claim(
        "Fixed-Envelope MPC leaves the lane on snow without a lead",
        "6/18 succeed, at the lowest speeds",
        ("fixed-envelope-mpc",),
        ("N3",),
    ),
    Claim(
        "Base MPC keeps no following margin in lead braking",
        "28/54 succeed (C2 50 %, C3 5.6 %: unsafe stops and lane departures)",
        ("base-mpc",),
        _BRAKING_IDS,
    ),
    Claim(
        "VLM-MPC follows safely but slides on low friction in lead braking",
        "41/54 succeed (4 heading errors on C2, 9 lane departures on C3)",
        ("vlm-mpc",),
        _BRAKING_IDS,
    ),
    Claim(
        "Fixed-Envelope MPC rarely fails behind the lead, slides on snow",
        "44/54 succeed (C3 50 %)",
        ("fixed-envelope-mpc",),
        _BRAKING_IDS,
    ),
    Claim(
        "Friction-only adaptation clears the snow condition",
        "18/18 on C3",
        ("friction-only-mpc",),
        ("C3",),
    ),
    Claim(
        "Visibility-only adaptation clears the wet night condition",
        "18/18 on C2",
        ("visibility-only-mpc",),
        ("C2",),
    ),
    Claim(
        "Every controller completes constant-lead following",
        "360/360",
        (),
        GROUP_CONDITIONS[ScenarioGroup.CONSTANT_LEAD],
    ),
    Claim(
        "VLM-CASE-MPC's mean gap widens from L1 to L5",
        "24.0 -> 47.6 m",
        (METHOD,),
        ("L1", "L5"),
        ClaimKind.GAP_TREND,
    ),
)
"""The paper's findings the report tests, in the order it lists them."""
