"""When the camera is wrong and the tyres already say so: the friction estimate in the loop.

CASE-MPC with and without the friction estimate from the car's own dynamics
(:mod:`vlm_case.estimation.friction`), where the context's mu is wrong:

- **snow read as dry**: the paper's snowy scenarios (no lead N3, lead braking C3; both
  towns, three speeds) with the surrogate reading the surface as dry every time (other
  fields exact, the paper's latency); the reference is the oracle's context (the paper's
  CASE-MPC, no estimate);
- **black ice**: the paper's dry, clear noon (N1) with a stretch of friction 0.15 that
  looks and reads dry, from 100 or 50 m before each town's curve to its end; and the
  dry lead-braking condition (C1) with black ice from 50 m before the lead's braking point
  to the route's end (the lead brakes on it too). The oracle's context (it answers the
  labels: dry) is the camera that cannot see it.

Per run from the stored log: the outcome, where the tyres first overruled the context
(metres into the slippery stretch), the least lane clearance, the smallest TTC, and the
mean absolute error of the loop's mu against the true one on the slippery stretch.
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
from vlm_case.context.backends.config import SurrogateErrorMode
from vlm_case.context.labels import RoadSurface
from vlm_case.experiments.runs import RunSpec, plan_runs
from vlm_case.experiments.studies.perception import PAPER_LATENCY_S
from vlm_case.experiments.studies.transitions import first_curve
from vlm_case.loop.log_schema import RunLog
from vlm_case.scenarios.catalogue import ScenarioSpec, SurfaceChange, paper_spec
from vlm_case.scenarios.paper import METHOD, TOWN_SPEEDS_KPH
from vlm_case.sim.route import Route, load_route

CONTROLLER = METHOD
BLACK_ICE_FRICTION = 0.15
BLACK_ICE_BEFORE_CURVE_M = (100.0, 50.0)
BLACK_ICE_BEFORE_BRAKING_M = 50.0


class Case(enum.StrEnum):
    """What is wrong with the context."""

    SNOW_AS_DRY = "snow read as dry"  # a snowy road the camera reads as dry
    BLACK_ICE = "black ice"  # a stretch that looks and reads dry but has the grip of ice


class Arm(enum.StrEnum):
    """The context CASE-MPC decides with."""

    REFERENCE = "correct context"
    WRONG = "wrong context"
    WRONG_WITH_ESTIMATE = "wrong context + friction estimate"

    def config(self, base: VlmCaseConfig, case: Case) -> VlmCaseConfig:
        """``base`` with this arm's context for ``case``."""
        context = replace(base.context, backend="oracle")
        if case is Case.SNOW_AS_DRY and self is not Arm.REFERENCE:
            mean, spread = PAPER_LATENCY_S
            surrogate = replace(
                base.context.surrogate,
                error_mode=SurrogateErrorMode.SNOW_AS_DRY,
                road_surface_accuracy=0.0,
                weather_accuracy=1.0,
                time_of_day_accuracy=1.0,
                illumination_accuracy=1.0,
                latency_mean_s=mean,
                latency_std_s=spread,
            )
            context = replace(context, backend="surrogate", surrogate=surrogate)
        estimate = replace(base.context.friction_estimate, enabled=self is Arm.WRONG_WITH_ESTIMATE)
        return replace(base, context=replace(context, friction_estimate=estimate))


CASE_ARMS = {
    Case.SNOW_AS_DRY: (Arm.REFERENCE, Arm.WRONG, Arm.WRONG_WITH_ESTIMATE),
    Case.BLACK_ICE: (Arm.WRONG, Arm.WRONG_WITH_ESTIMATE),
}
"""The arms of each case (black ice has no correct context: no label says ice)."""


def black_ice_curve_spec(town: str, route: Route, before_m: float) -> ScenarioSpec:
    """N1 with black ice from ``before_m`` ahead of the curve to the curve's end."""
    curve = first_curve(route)
    start = route.route_start_s_m
    spec = paper_spec(town, "N1", max(TOWN_SPEEDS_KPH[town]))
    return replace(
        spec,
        scenario_id=f"{town}-N1-ice-{before_m:g}m-before-curve",
        surfaces=(
            SurfaceChange(curve.start_s_m - start - before_m, RoadSurface.DRY, BLACK_ICE_FRICTION),
            SurfaceChange(curve.end_s_m - start, RoadSurface.DRY),
        ),
    )


def black_ice_braking_spec(town: str, speed_kph: float, route: Route) -> ScenarioSpec:
    """C1 with black ice from 50 m before the lead's braking point to the end."""
    spec = paper_spec(town, "C1", speed_kph)
    assert spec.lead is not None  # a lead-braking scenario
    brake_at = spec.lead.brake_trigger_fraction * route.length_m
    return replace(
        spec,
        scenario_id=f"{town}-C1-ice-{round(speed_kph)}",
        surfaces=(
            SurfaceChange(
                brake_at - BLACK_ICE_BEFORE_BRAKING_M, RoadSurface.DRY, BLACK_ICE_FRICTION
            ),
        ),
    )


def case_scenarios(case: Case, quick: bool) -> list[tuple[str, ScenarioSpec]]:
    """The scenarios of a case, each with the group it is summarised in (``quick``:
    Town03 only, one scenario)."""
    towns = {"town03": TOWN_SPEEDS_KPH["town03"]} if quick else TOWN_SPEEDS_KPH
    if case is Case.SNOW_AS_DRY:
        conditions = ("N3",) if quick else ("N3", "C3")
        return [
            (f"{town} {condition}", paper_spec(town, condition, speed))
            for condition in conditions
            for town, speeds in towns.items()
            for speed in (speeds[-1:] if quick else speeds)
        ]
    specs = []
    for town, speeds in towns.items():
        route = load_route(town)
        distances = BLACK_ICE_BEFORE_CURVE_M[-1:] if quick else BLACK_ICE_BEFORE_CURVE_M
        specs += [
            (
                f"{town} N1, ice from {before:g} m before the curve",
                black_ice_curve_spec(town, route, before),
            )
            for before in distances
        ]
        if not quick:
            group = f"{town} C1, ice from {BLACK_ICE_BEFORE_BRAKING_M:g} m before the lead brakes"
            specs += [(group, black_ice_braking_spec(town, speed, route)) for speed in speeds]
    return specs


@dataclass(frozen=True)
class PlannedRun:
    """A run of the study with its case, scenario group and arm.

    Attributes:
        case: what is wrong with the context (snow read as dry, black ice).
        group: the scenario group the run is reported in.
        arm: the context the run reads and whether the friction estimate is on.
        run: what is driven.
    """

    case: Case
    group: str
    arm: Arm
    run: RunSpec


def plan_study(config: VlmCaseConfig, seeds: tuple[int, ...], quick: bool) -> list[PlannedRun]:
    """Every run: each case's scenarios x its arms x seeds (``quick``: Town03, snow read as
    dry on N3 at 60 km/h with and without the estimate, and black ice 50 m before the
    curve with the estimate; 3 runs per seed)."""
    planned = []
    for case, arms in CASE_ARMS.items():
        if quick:
            arms = (
                (Arm.WRONG, Arm.WRONG_WITH_ESTIMATE)
                if case is Case.SNOW_AS_DRY
                else (Arm.WRONG_WITH_ESTIMATE,)
            )
        for group, spec in case_scenarios(case, quick):
            for arm in arms:
                for run in plan_runs([spec], (CONTROLLER,), seeds, arm.config(config, case)):
                    planned.append(PlannedRun(case, group, arm, run))
    return planned


@dataclass(frozen=True)
class RunMeasures:
    """What one run did on its slippery road.

    Attributes:
        overruled_m: where the tyres first overruled the context, in metres past the start
            of the low-friction road (nan: never; the whole course for snow).
        mu_error: mean |mu of the loop - true mu| over the low-friction road.
    """

    planned: PlannedRun
    outcome: str
    overruled_m: float
    mu_error: float
    min_clearance_m: float
    min_ttc_s: float

    def row(self) -> dict[str, Any]:
        """The CSV row."""
        return {
            "case": str(self.planned.case),
            "scenarios": self.planned.group,
            "scenario": self.planned.run.scenario.scenario_id,
            "arm": str(self.planned.arm),
            "seed": self.planned.run.seed,
            "outcome": self.outcome,
            "overruled_after_m": rounded(self.overruled_m),
            "mu_abs_error": rounded(self.mu_error, 3),
            "min_clearance_m": rounded(self.min_clearance_m, 3),
            "min_ttc_s": rounded(self.min_ttc_s, 3),
        }


def measure_run(item: PlannedRun, summary: dict[str, Any], log: RunLog) -> RunMeasures:
    """A run's measures from its summary and per-step log."""
    s = np.asarray(log["s_m"], dtype=float)
    mu_true = np.asarray(log["mu_true"], dtype=float)
    slippery = mu_true < 0.5
    start = float(s[slippery][0]) if slippery.any() else math.nan
    overruled = np.asarray(log["mu_loop"], dtype=float) < np.asarray(log["mu_context"], dtype=float)
    where = np.nonzero(overruled & slippery)[0]
    error = (
        float(np.mean(np.abs(np.asarray(log["mu_loop"])[slippery] - mu_true[slippery])))
        if slippery.any()
        else math.nan
    )
    ttc = summary.get("min_ttc_s")
    clearance = summary.get("min_clearance_m")
    return RunMeasures(
        planned=item,
        outcome=str(summary["outcome"]),
        overruled_m=float(s[where[0]] - start) if where.size else math.nan,
        mu_error=error,
        min_clearance_m=math.nan if clearance is None else float(clearance),
        min_ttc_s=math.nan if ttc is None else float(ttc),
    )


@dataclass(frozen=True)
class ArmResult:
    """One (case, scenario group, arm) over its runs."""

    case: Case
    group: str
    arm: Arm
    runs: int
    successes: int
    outcomes: dict[str, int]
    overruled: int
    means: dict[str, float]

    def row(self) -> dict[str, Any]:
        """The summary CSV row."""
        return {
            "case": str(self.case),
            "scenarios": self.group,
            "arm": str(self.arm),
            "runs": self.runs,
            "successes": self.successes,
            "overruled_runs": self.overruled,
            **{name: rounded(value, 3) for name, value in self.means.items()},
            "outcomes": " ".join(f"{k}:{v}" for k, v in sorted(self.outcomes.items())),
        }


def summarise_arms(measures: list[RunMeasures]) -> list[ArmResult]:
    """Per (case, scenario group, arm), in plan order."""
    groups: dict[tuple[Case, str, Arm], list[RunMeasures]] = defaultdict(list)
    for item in measures:
        key = (item.planned.case, item.planned.group, item.planned.arm)
        groups[key].append(item)
    results = []
    for (case, group, arm), items in groups.items():
        outcomes = Counter(item.outcome for item in items)
        means = {
            name: Stat.of(getattr(m, name) for m in items).mean
            for name in ("mu_error", "min_clearance_m", "min_ttc_s", "overruled_m")
        }
        results.append(
            ArmResult(
                case=case,
                group=group,
                arm=arm,
                runs=len(items),
                successes=sum(m.outcome == "success" for m in items),
                outcomes=dict(outcomes),
                overruled=sum(math.isfinite(m.overruled_m) for m in items),
                means=means,
            )
        )
    return results
