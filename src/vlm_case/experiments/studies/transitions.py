"""Does the car slow before the snow? CASE-MPC where the road's surface changes before a curve.

On each shipped town the route's curve is found from its curvature; the road changes from
dry to snow (and, the other way, from snow to dry) at several distances before the curve's
entry. The camera renders the new surface where it begins, so a reader of the frames can see
it coming. CASE-MPC drives each scenario with the context from one of these *arms*:

- ``camera``: the embedded classifier reading the rendered frames (every 2 s);
- ``view-oracle``: the least-grip surface within :data:`VIEW_RANGE_M` ahead, exact, every
  2 s: what a reader that reports snow as soon as it is in view would give;
- ``oracle``: the surface under the wheels, exact, every 2 s (the paper's oracle);
- ``wheels``: the surface under the wheels at every control step: a context that changes
  as soon as, and only once, the wheels are on the new surface.

Per run, from the stored log: the speed where the surface changes, at the curve's entry and
at its sharpest point, against the curve's friction-limited speed on its true surface
(``sqrt(mu g / |kappa|)`` at the sharpest point); where the context in force took the new
surface, relative to the change; the least lane clearance and the outcome.
"""

from __future__ import annotations

import enum
import math
from collections import Counter, defaultdict
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from vlm_case.analysis.aggregate import Stat
from vlm_case.analysis.sections import rounded
from vlm_case.config import VlmCaseConfig
from vlm_case.constants import GRAVITY_MPS2
from vlm_case.context.labels import RoadSurface
from vlm_case.experiments.runs import RunSpec, plan_runs
from vlm_case.loop.log_schema import RunLog
from vlm_case.scenarios.catalogue import ScenarioSpec, SurfaceChange, paper_spec
from vlm_case.scenarios.paper import METHOD, TOWN_SPEEDS_KPH
from vlm_case.sim.route import Route, load_route

CONTROLLER = METHOD
CURVE_CURVATURE_1PM = 1.0 / 200.0
"""A stretch whose |curvature| exceeds this (radius under 200 m) counts as a curve."""
VIEW_RANGE_M = 40.0
"""How far ahead the view-oracle sees the surface: in the rendered frames a change of
surface is a clear band in the image's lower half from about 40 m (design notes)."""
DISTANCES_M = (100.0, 50.0, 25.0)
"""Where the surface changes, before the curve's entry."""


class Arm(enum.StrEnum):
    """Where CASE-MPC's context comes from (see module docstring)."""

    CAMERA = "camera"
    VIEW_ORACLE = "view-oracle"
    ORACLE = "oracle"
    WHEELS = "wheels"

    def config(self, base: VlmCaseConfig) -> VlmCaseConfig:
        """``base`` with this arm's context backend, period and look-ahead."""
        context = base.context
        if self is Arm.CAMERA:
            context = replace(context, backend="classifier")
        elif self is Arm.VIEW_ORACLE:
            context = replace(context, backend="oracle", oracle_lookahead_m=VIEW_RANGE_M)
        elif self is Arm.ORACLE:
            context = replace(context, backend="oracle", oracle_lookahead_m=0.0)
        else:
            context = replace(
                context,
                backend="oracle",
                oracle_lookahead_m=0.0,
                period_s=base.loop.control_period_s,
            )
        return replace(base, context=context)


class Direction(enum.StrEnum):
    """Which way the surface changes."""

    DRY_TO_SNOW = "dry_to_snow"
    SNOW_TO_DRY = "snow_to_dry"

    @property
    def surfaces(self) -> tuple[RoadSurface, RoadSurface]:
        """The surface before and after the change."""
        if self is Direction.DRY_TO_SNOW:
            return RoadSurface.DRY, RoadSurface.SNOW
        return RoadSurface.SNOW, RoadSurface.DRY

    @property
    def condition_id(self) -> str:
        """The paper's condition the run starts in (its weather and light throughout)."""
        return "N1" if self is Direction.DRY_TO_SNOW else "N3"


@dataclass(frozen=True, slots=True)
class Curve:
    """A route's curve on the course's arc length.

    Attributes:
        start_s_m: where |curvature| first exceeds :data:`CURVE_CURVATURE_1PM`.
        peak_s_m: where it is largest.
        end_s_m: where it falls below the threshold again.
        peak_curvature_1pm: |curvature| at the peak.
    """

    start_s_m: float
    peak_s_m: float
    end_s_m: float
    peak_curvature_1pm: float


def first_curve(route: Route, step_m: float = 1.0) -> Curve:
    """The route's first curve after its start.

    Raises:
        ValueError: the route has no curve.
    """
    s = np.arange(route.route_start_s_m, route.route_end_s_m, step_m)
    kappa = np.abs(route.curvature_at(s))
    inside = np.nonzero(kappa > CURVE_CURVATURE_1PM)[0]
    if inside.size == 0:
        raise ValueError(f"route {route.name!r}: no curve of radius under 200 m")
    start = int(inside[0])
    after = np.nonzero(kappa[start:] <= CURVE_CURVATURE_1PM)[0]
    end = start + int(after[0]) if after.size else s.size - 1
    peak = start + int(np.argmax(kappa[start : end + 1]))
    return Curve(float(s[start]), float(s[peak]), float(s[end]), float(kappa[peak]))


@dataclass(frozen=True, slots=True)
class Transition:
    """One scenario of the study: a town, a direction and where the change lies."""

    town: str
    direction: Direction
    distance_m: float

    @property
    def scenario_id(self) -> str:
        """E.g. ``town04-dry_to_snow-50m``."""
        return f"{self.town}-{self.direction}-{self.distance_m:g}m"

    def spec(self, route: Route) -> ScenarioSpec:
        """The scenario: the paper's no-lead condition with the change before the curve."""
        curve = first_curve(route)
        change_route_m = curve.start_s_m - route.route_start_s_m - self.distance_m
        spec = paper_spec(self.town, self.direction.condition_id, max(TOWN_SPEEDS_KPH[self.town]))
        return replace(
            spec,
            scenario_id=self.scenario_id,
            surfaces=(SurfaceChange(change_route_m, self.direction.surfaces[1]),),
        )


@dataclass(frozen=True)
class PlannedRun:
    """A run of the study with its transition and arm.

    Attributes:
        transition: the town, the direction of the change and its distance before the curve.
        arm: where the context comes from.
        run: what is driven.
    """

    transition: Transition
    arm: Arm
    run: RunSpec


def plan_study(config: VlmCaseConfig, seeds: tuple[int, ...], quick: bool) -> list[PlannedRun]:
    """Every run: towns x directions x distances x arms x seeds (``quick``: Town03 dry to
    snow 50 m before the curve with the camera and the wheels, 2 runs per seed)."""
    towns = ("town03",) if quick else tuple(TOWN_SPEEDS_KPH)
    directions = (Direction.DRY_TO_SNOW,) if quick else tuple(Direction)
    distances = (50.0,) if quick else DISTANCES_M
    arms = (Arm.CAMERA, Arm.WHEELS) if quick else tuple(Arm)
    planned = []
    for town in towns:
        route = load_route(town)
        for direction in directions:
            for distance in distances:
                transition = Transition(town, direction, distance)
                spec = transition.spec(route)
                for arm in arms:
                    for run in plan_runs([spec], (CONTROLLER,), seeds, arm.config(config)):
                        planned.append(PlannedRun(transition, arm, run))
    return planned


@dataclass(frozen=True)
class RunMeasures:
    """What one run did around the change and the curve (speeds in km/h).

    Attributes:
        switch_m: where the context in force first held the new surface, from the change
            (negative: before the wheels reached it; nan: never).
        peak_speed_ratio: the largest speed / local friction-limited speed over the curve.
    """

    planned: PlannedRun
    outcome: str
    speed_at_change_kph: float
    speed_at_curve_kph: float
    speed_at_peak_kph: float
    curve_limit_kph: float
    peak_speed_ratio: float
    switch_m: float
    min_clearance_m: float

    @property
    def success(self) -> bool:
        """Whether the run succeeded."""
        return self.outcome == "success"

    def row(self) -> dict[str, Any]:
        """The CSV row."""
        t = self.planned.transition
        return {
            "town": t.town,
            "direction": str(t.direction),
            "distance_before_curve_m": t.distance_m,
            "arm": str(self.planned.arm),
            "seed": self.planned.run.seed,
            "outcome": self.outcome,
            "speed_at_change_kph": rounded(self.speed_at_change_kph),
            "speed_at_curve_entry_kph": rounded(self.speed_at_curve_kph),
            "speed_at_curve_peak_kph": rounded(self.speed_at_peak_kph),
            "curve_limit_kph": rounded(self.curve_limit_kph),
            "peak_speed_ratio": rounded(self.peak_speed_ratio, 3),
            "context_switch_from_change_m": rounded(self.switch_m),
            "min_clearance_m": rounded(self.min_clearance_m, 3),
        }


def measure_run(
    item: PlannedRun, summary: dict[str, Any], log: RunLog, route: Route
) -> RunMeasures:
    """A run's measures from its summary and per-step log."""
    curve = first_curve(route)
    scenario, _ = item.run.scenario.build(item.run.config.road, route)
    change_s = route.route_start_s_m + item.run.scenario.surfaces[0].from_m
    s = np.asarray(log["s_m"], dtype=float)
    speed_kph = 3.6 * np.asarray(log["speed_mps"], dtype=float)
    mu_true = np.asarray(log["mu_true"], dtype=float)

    # The log's s may stop short of a point (a run that left the road); nan then.
    def speed_at(point_m: float) -> float:
        if s.size == 0 or s[-1] < point_m:
            return math.nan
        return float(np.interp(point_m, s, speed_kph))

    limit_mu = scenario.friction.at(curve.peak_s_m)
    in_curve = (s >= curve.start_s_m) & (s <= curve.end_s_m)
    ratio = math.nan
    if in_curve.any():
        kappa = np.abs(route.curvature_at(s[in_curve]))
        local_limit = 3.6 * np.sqrt(mu_true[in_curve] * GRAVITY_MPS2 / np.maximum(kappa, 1e-9))
        ratio = float(np.max(speed_kph[in_curve] / local_limit))
    old, new = item.transition.direction.surfaces
    surfaces = [str(value).split("/")[0] for value in log["context_in_force"]]
    switch = math.nan
    held_old = [i for i, label in enumerate(surfaces) if label == old.value]
    if held_old:
        later = [i for i in range(held_old[-1] + 1, len(surfaces)) if surfaces[i] == new.value]
        if later:
            switch = float(s[later[0]] - change_s)
    clearance = np.asarray(log["footprint_clearance_m"], dtype=float)
    return RunMeasures(
        planned=item,
        outcome=str(summary["outcome"]),
        speed_at_change_kph=speed_at(change_s),
        speed_at_curve_kph=speed_at(curve.start_s_m),
        speed_at_peak_kph=speed_at(curve.peak_s_m),
        curve_limit_kph=3.6 * math.sqrt(limit_mu * GRAVITY_MPS2 / curve.peak_curvature_1pm),
        peak_speed_ratio=ratio,
        switch_m=switch,
        min_clearance_m=float(np.nanmin(clearance)) if clearance.size else math.nan,
    )


@dataclass(frozen=True)
class CaseResult:
    """One (transition, arm) over its seeds: means of the run measures.

    Attributes:
        within_limit: runs that stayed at or below the local friction-limited speed all
            through the curve (``peak_speed_ratio <= 1``).
    """

    transition: Transition
    arm: Arm
    runs: int
    successes: int
    within_limit: int
    outcomes: dict[str, int]
    means: dict[str, float]

    def row(self) -> dict[str, Any]:
        """The summary CSV row."""
        return {
            "town": self.transition.town,
            "direction": str(self.transition.direction),
            "distance_before_curve_m": self.transition.distance_m,
            "arm": str(self.arm),
            "runs": self.runs,
            "successes": self.successes,
            "within_limit": self.within_limit,
            **{name: rounded(value, 3) for name, value in self.means.items()},
            "outcomes": " ".join(f"{k}:{v}" for k, v in sorted(self.outcomes.items())),
        }


MEAN_FIELDS = (
    "speed_at_change_kph",
    "speed_at_curve_kph",
    "speed_at_peak_kph",
    "curve_limit_kph",
    "peak_speed_ratio",
    "switch_m",
    "min_clearance_m",
)


def summarise_cases(measures: list[RunMeasures]) -> list[CaseResult]:
    """Per (transition, arm), in plan order: successes, outcomes and the mean measures
    (each over the runs where it is finite)."""
    groups: dict[tuple[Transition, Arm], list[RunMeasures]] = defaultdict(list)
    for item in measures:
        groups[(item.planned.transition, item.planned.arm)].append(item)
    results = []
    for (transition, arm), items in groups.items():
        means = {name: Stat.of(getattr(m, name) for m in items).mean for name in MEAN_FIELDS}
        outcomes = Counter(item.outcome for item in items)
        results.append(
            CaseResult(
                transition=transition,
                arm=arm,
                runs=len(items),
                successes=sum(m.success for m in items),
                within_limit=sum(m.peak_speed_ratio <= 1.0 for m in items),
                outcomes=dict(outcomes),
                means=means,
            )
        )
    return results
