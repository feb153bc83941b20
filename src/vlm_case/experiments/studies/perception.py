"""How wrong may perception be? CASE-MPC against a surrogate VLM of swept accuracy and latency.

The surrogate backend stands in for the VLM (:mod:`vlm_case.context.backends.surrogate`), so
the error rate and latency are exact settings, not properties of a model. Two sweeps, each
with the safeguard off (every validated answer applies at once) and on:

1. **Accuracy**, at the paper's latency (1.24 s +- 0.1), per error mode:
   - ``uniform``: every field right with probability a, a wrong one any other label;
   - ``snow_as_dry``: the surface right with probability a, wrong means ``dry``; other
     fields exact;
   - ``fog_as_clear``: the weather right with probability a, wrong means ``clear``; other
     fields exact.
   a = 1 is the common baseline of the three.
2. **Latency** (exact, no spread) at a = 0.9 with uniform errors, on snow (C3 and N3),
   where a late reading costs most.

Scenario sets, each for the errors that matter on it: the paper's lead braking (C1-C3, both
towns, three speeds) and no-lead snow (N3) for uniform errors; lead braking on wet and snow
(C2, C3) and N3 for snow read as dry; a lead braking to a stop in fog by day (the L2
condition with the braking lead; not one of the paper's scenarios) for fog read as clear.
Every run goes through the experiment store like any sweep; the tables are computed from the
store, with 95 % Wilson intervals over each cell's runs (scenarios x seeds).
"""

from __future__ import annotations

import math
from collections import defaultdict
from collections.abc import Iterable
from dataclasses import dataclass, replace
from typing import Any

from vlm_case.analysis.aggregate import cell_metrics
from vlm_case.config import VlmCaseConfig
from vlm_case.constants import KPH
from vlm_case.context.backends.config import SURROGATE_ACCURACY_FIELDS, SurrogateErrorMode
from vlm_case.context.backends.surrogate import DIRECTED_ERRORS
from vlm_case.experiments.runs import RunSpec, plan_runs
from vlm_case.loop.log_schema import RunLog
from vlm_case.scenarios.catalogue import ScenarioSpec, paper_spec
from vlm_case.scenarios.paper import GROUP_CONDITIONS, METHOD, TOWN_SPEEDS_KPH
from vlm_case.sim.lead import LeadProfile, LeadSpec
from vlm_case.sim.scenario import ScenarioGroup

CONTROLLER = METHOD
ACCURACIES = (1.0, 0.98, 0.95, 0.9, 0.8, 0.6)
LATENCIES_S = (0.2, 0.5, 1.0, 2.0, 3.0)
LATENCY_SWEEP_ACCURACY = 0.9
PAPER_LATENCY_S = (1.24, 0.1)
"""The paper's VLM latency in the loop: mean and standard deviation (s)."""


class ScenarioSet:
    """Names of the scenario sets."""

    LEAD_BRAKING = "lead braking (C1-C3)"
    SLIPPERY_BRAKING = "lead braking on wet and snow (C2, C3)"
    SNOW_BRAKING = "lead braking on snow (C3)"
    SNOW_NO_LEAD = "no lead on snow (N3)"
    FOG_BRAKING = "lead braking in fog (L2 + braking lead)"


def fog_braking_spec(town: str, speed_kph: float) -> ScenarioSpec:
    """The L2 condition (dry, dense fog, day) with the lead braking to a stop."""
    spec = paper_spec(town, "L2", speed_kph)
    lead = LeadSpec(profile=LeadProfile.BRAKE_TO_STOP, speed_mps=speed_kph * KPH)
    return replace(
        spec,
        scenario_id=f"{town}-L2brake-{round(speed_kph)}",
        group=ScenarioGroup.LEAD_BRAKING,
        lead=lead,
    )


def scenario_sets(quick: bool) -> dict[str, list[ScenarioSpec]]:
    """Each set's scenarios (``quick``: Town03 at 40 km/h, the snow sets only)."""
    if quick:
        snow = [paper_spec("town03", "C3", 40.0)]
        return {ScenarioSet.SLIPPERY_BRAKING: snow, ScenarioSet.SNOW_BRAKING: snow}

    def paper(conditions: Iterable[str]) -> list[ScenarioSpec]:
        return [
            paper_spec(town, condition, speed)
            for condition in conditions
            for town, speeds in TOWN_SPEEDS_KPH.items()
            for speed in speeds
        ]

    return {
        ScenarioSet.LEAD_BRAKING: paper(GROUP_CONDITIONS[ScenarioGroup.LEAD_BRAKING]),
        ScenarioSet.SLIPPERY_BRAKING: paper(("C2", "C3")),
        ScenarioSet.SNOW_BRAKING: paper(("C3",)),
        ScenarioSet.SNOW_NO_LEAD: paper(("N3",)),
        ScenarioSet.FOG_BRAKING: [
            fog_braking_spec(town, speed)
            for town, speeds in TOWN_SPEEDS_KPH.items()
            for speed in speeds
        ],
    }


MODE_SETS: dict[SurrogateErrorMode, tuple[str, ...]] = {
    SurrogateErrorMode.UNIFORM: (ScenarioSet.LEAD_BRAKING, ScenarioSet.SNOW_NO_LEAD),
    SurrogateErrorMode.SNOW_AS_DRY: (ScenarioSet.SLIPPERY_BRAKING, ScenarioSet.SNOW_NO_LEAD),
    SurrogateErrorMode.FOG_AS_CLEAR: (ScenarioSet.FOG_BRAKING,),
}
"""Where each error mode is studied."""


@dataclass(frozen=True, slots=True)
class PerceptionCell:
    """One setting of the surrogate and the safeguard.

    Attributes:
        sweep: ``accuracy`` or ``latency``.
        mode: the error mode.
        accuracy: the probability that the misread field(s) are right.
        latency_s: the mean latency (s).
        latency_std_s: its standard deviation (0 in the latency sweep).
        safeguard: whether the safeguard is on.
    """

    sweep: str
    mode: SurrogateErrorMode
    accuracy: float
    latency_s: float
    latency_std_s: float
    safeguard: bool

    def config(self, base: VlmCaseConfig) -> VlmCaseConfig:
        """``base`` with the surrogate in the loop as this cell sets it."""
        # Uniform errors touch every field; a directed mode only the field it misreads.
        directed = DIRECTED_ERRORS.get(self.mode)
        misread = SURROGATE_ACCURACY_FIELDS if directed is None else (directed[0],)
        changes: dict[str, Any] = {
            attribute: self.accuracy if name in misread else 1.0
            for name, attribute in SURROGATE_ACCURACY_FIELDS.items()
        }
        surrogate = replace(
            base.context.surrogate,
            error_mode=self.mode,
            latency_mean_s=self.latency_s,
            latency_std_s=self.latency_std_s,
            latency_min_s=min(base.context.surrogate.latency_min_s, self.latency_s),
            **changes,
        )
        guard = replace(base.context.safeguard, enabled=self.safeguard)
        context = replace(base.context, backend="surrogate", surrogate=surrogate, safeguard=guard)
        return replace(base, context=context)


@dataclass(frozen=True)
class PlannedRun:
    """A run of the study with the cell and scenario set it belongs to.

    Attributes:
        cell: the surrogate's accuracy, error mode and latency, and the safeguard.
        scenario_set: the set the run counts in (a run may be planned for two).
        run: what is driven.
    """

    cell: PerceptionCell
    scenario_set: str
    run: RunSpec


def plan_study(config: VlmCaseConfig, seeds: tuple[int, ...], quick: bool) -> list[PlannedRun]:
    """Every run of the study (see the module's sweeps)."""
    sets = scenario_sets(quick)
    accuracies = (1.0, 0.6) if quick else ACCURACIES
    latencies = (3.0,) if quick else LATENCIES_S
    modes = (SurrogateErrorMode.SNOW_AS_DRY,) if quick else tuple(MODE_SETS)
    mean, spread = PAPER_LATENCY_S
    cells: list[tuple[PerceptionCell, tuple[str, ...]]] = []
    for safeguard in (False, True):
        for mode in modes:
            wanted = tuple(name for name in MODE_SETS[mode] if name in sets)
            for accuracy in accuracies:
                # a = 1 is the same surrogate whatever the mode: one baseline, uniform.
                cell_mode = SurrogateErrorMode.UNIFORM if accuracy == 1.0 else mode
                cell = PerceptionCell("accuracy", cell_mode, accuracy, mean, spread, safeguard)
                cells.append((cell, wanted))
        latency_sets = tuple(
            name for name in (ScenarioSet.SNOW_BRAKING, ScenarioSet.SNOW_NO_LEAD) if name in sets
        )
        for latency in latencies:
            cell = PerceptionCell(
                "latency",
                SurrogateErrorMode.UNIFORM,
                LATENCY_SWEEP_ACCURACY,
                latency,
                0.0,
                safeguard,
            )
            cells.append((cell, latency_sets))
    planned: dict[tuple[PerceptionCell, str, str], PlannedRun] = {}
    for cell, names in cells:
        config = cell.config(config)
        for name in names:
            for run in plan_runs(sets[name], (CONTROLLER,), seeds, config):
                planned.setdefault((cell, name, run.key), PlannedRun(cell, name, run))
    return list(planned.values())


def wilson_interval(successes: int, runs: int, z: float = 1.96) -> tuple[float, float]:
    """The Wilson score interval of a success rate (as fractions), (nan, nan) for no runs."""
    if runs == 0:
        return math.nan, math.nan
    share = successes / runs
    denominator = 1.0 + z * z / runs
    centre = (share + z * z / (2 * runs)) / denominator
    half = z * math.sqrt(share * (1 - share) / runs + z * z / (4 * runs * runs)) / denominator
    return max(0.0, centre - half), min(1.0, centre + half)


@dataclass(frozen=True)
class CellResult:
    """A cell's outcome on one scenario set."""

    cell: PerceptionCell
    scenario_set: str
    runs: int
    successes: int
    success_ci: tuple[float, float]
    failures_per_km: float
    min_ttc_s: float
    outcomes: dict[str, int]

    @property
    def success_pct(self) -> float:
        """Success rate in percent."""
        return 100.0 * self.successes / self.runs if self.runs else math.nan

    def row(self) -> dict[str, Any]:
        """The CSV row."""
        low, high = self.success_ci
        return {
            "sweep": self.cell.sweep,
            "error_mode": str(self.cell.mode),
            "accuracy": self.cell.accuracy,
            "latency_s": self.cell.latency_s,
            "safeguard": "on" if self.cell.safeguard else "off",
            "scenario_set": self.scenario_set,
            "runs": self.runs,
            "successes": self.successes,
            "success_pct": round(self.success_pct, 2),
            "success_ci_low_pct": round(100 * low, 2),
            "success_ci_high_pct": round(100 * high, 2),
            "failures_per_km": round(self.failures_per_km, 4),
            "mean_min_ttc_s": None if math.isnan(self.min_ttc_s) else round(self.min_ttc_s, 3),
            "outcomes": " ".join(f"{k}:{v}" for k, v in sorted(self.outcomes.items())),
        }


def analyse(planned: list[PlannedRun], records: list[dict[str, Any]]) -> list[CellResult]:
    """Each (cell, scenario set)'s metrics from the stored records of its runs.

    Raises:
        KeyError: a planned run has no stored record (the sweep did not finish it).
    """
    by_key = {record["key"]: record for record in records}
    groups: dict[tuple[PerceptionCell, str], list[dict[str, Any]]] = defaultdict(list)
    for item in planned:
        groups[(item.cell, item.scenario_set)].append(by_key[item.run.key])
    results = []
    for (cell, name), summaries in groups.items():
        metrics = cell_metrics(summaries)
        results.append(
            CellResult(
                cell=cell,
                scenario_set=name,
                runs=metrics.runs,
                successes=metrics.successes,
                success_ci=wilson_interval(metrics.successes, metrics.runs),
                failures_per_km=metrics.failures_per_km,
                min_ttc_s=metrics.min_ttc_s.mean,
                outcomes=metrics.outcomes,
            )
        )
    return results


@dataclass(frozen=True)
class Tolerance:
    """How far accuracy may fall for one mode, safeguard and scenario set.

    Attributes:
        holds_to: the lowest swept accuracy down to which every level had no failure.
        first_failure: the highest swept accuracy with a failure (None: none failed).
    """

    mode: SurrogateErrorMode
    safeguard: bool
    scenario_set: str
    holds_to: float | None
    first_failure: float | None


def tolerances(results: list[CellResult]) -> list[Tolerance]:
    """Per (mode, safeguard, scenario set) of the accuracy sweep, where failures begin.

    The a = 1 baseline (run once, uniform) counts for every mode studied on its set.
    """
    sweep = [r for r in results if r.cell.sweep == "accuracy"]
    baseline = {(r.cell.safeguard, r.scenario_set): r for r in sweep if r.cell.accuracy == 1.0}
    out = []
    keys = sorted(
        {(r.cell.mode, r.cell.safeguard, r.scenario_set) for r in sweep if r.cell.accuracy < 1.0},
        key=str,
    )
    for mode, safeguard, name in keys:
        levels = [
            r
            for r in sweep
            if (r.cell.mode, r.cell.safeguard, r.scenario_set) == (mode, safeguard, name)
        ]
        if (safeguard, name) in baseline:
            levels.append(baseline[(safeguard, name)])
        levels.sort(key=lambda r: -r.cell.accuracy)
        holds_to = None
        for level in levels:
            if level.successes < level.runs:
                break
            holds_to = level.cell.accuracy
        failing = [level.cell.accuracy for level in levels if level.successes < level.runs]
        out.append(Tolerance(mode, safeguard, name, holds_to, max(failing) if failing else None))
    return out


@dataclass(frozen=True)
class PerceptionRun:
    """A stored run of the study: its planned item and its record."""

    planned: PlannedRun
    record: dict[str, Any]


@dataclass(frozen=True)
class PerceptionFindings:
    """Each (cell, scenario set)'s outcome, and where failures begin."""

    cells: list[CellResult]
    tolerances: list[Tolerance]


def measure_run(item: PlannedRun, record: dict[str, Any], log: RunLog) -> PerceptionRun:
    """What the study reads of a run: its record (the log is not needed)."""
    del log
    return PerceptionRun(item, record)


def summarise_runs(measures: list[PerceptionRun]) -> PerceptionFindings:
    """The cells' outcomes and the tolerances from the stored runs."""
    cells = analyse([m.planned for m in measures], [m.record for m in measures])
    return PerceptionFindings(cells, tolerances(cells))
