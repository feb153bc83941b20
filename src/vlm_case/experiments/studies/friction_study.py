"""The friction-estimate study (:class:`~.protocol.Study`): its cases, plan and measures from
:mod:`.friction`, its tables, figure and REPORT section here."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from vlm_case.analysis.plotting import pyplot, save_figure
from vlm_case.analysis.sections import formatted, markdown_table
from vlm_case.experiments.studies.friction import (
    BLACK_ICE_FRICTION,
    Arm,
    ArmResult,
    RunMeasures,
    measure_run,
    plan_study,
    summarise_arms,
)
from vlm_case.experiments.studies.protocol import StudyData, finding_rows, run_and_finding_tables

NEEDS_LOGS = True  # the loop's mu along the slippery road


plan = plan_study


measure = measure_run
summarise = summarise_arms


RESULT_HEADERS = (
    "case",
    "scenarios",
    "context",
    "success",
    "outcomes",
    "tyres overruled (runs)",
    "first overruled after (m)",
    "mean abs mu error",
    "min clearance (m)",
    "min TTC (s)",
)


def _result_cells(r: ArmResult) -> tuple[object, ...]:
    m = r.means
    outcomes = ", ".join(f"{k} {v}" for k, v in sorted(r.outcomes.items()))
    return (
        r.case,
        r.group,
        r.arm,
        f"{r.successes}/{r.runs}",
        outcomes,
        f"{r.overruled}/{r.runs}",
        formatted(m["overruled_m"], 1),
        formatted(m["mu_error"], 2),
        formatted(m["min_clearance_m"], 2),
        formatted(m["min_ttc_s"], 2),
    )


def _totals(results: list[ArmResult]) -> list[str]:
    lines = []
    for case in dict.fromkeys(r.case for r in results):
        for arm in dict.fromkeys(r.arm for r in results if r.case is case):
            chosen = [r for r in results if r.case is case and r.arm is arm]
            lines.append(
                f"- {case}, {arm}: {sum(r.successes for r in chosen)}/"
                f"{sum(r.runs for r in chosen)} runs succeed"
            )
    return lines


TITLE = "Beyond the paper: a friction estimate that checks the camera"
INTRO = f"""
CASE-MPC with the friction estimate from the car's own dynamics (`context.friction_estimate`,
off in the paper's runs; `vlm-case study friction`) against the same controller without it,
where the context's mu is wrong. Snow read as dry: the surrogate reads every snowy road dry (the
other fields exact, the paper's latency); the correct context is the oracle's. Black ice: a
stretch of friction {BLACK_ICE_FRICTION:g} that looks and reads dry (the oracle answers its label).
'Overruled' is where the loop's mu first fell below the context's on the slippery road, in
metres into it; the mu error is the loop's mu against the true one there. Seeds {{seeds}}, {{runs}}
runs.
"""
"""The section's opening paragraph (a template of the seeds and runs)."""


def blocks(results: list[ArmResult]) -> list[list[str]]:
    """The section's totals and table."""
    return [_totals(results), markdown_table(RESULT_HEADERS, map(_result_cells, results))]


def figures(data: StudyData, directory: Path) -> list[Path]:
    """For one run of each case with the estimate (the first seed): the true mu, the
    context's, the estimate with its bounds and the loop's, along the course."""
    measures: list[RunMeasures] = data.measures
    logs = data.logs
    plt = pyplot()
    directory.mkdir(parents=True, exist_ok=True)
    examples: dict[str, RunMeasures] = {}
    for m in measures:
        if m.planned.arm is Arm.WRONG_WITH_ESTIMATE and m.planned.run.key in logs:
            examples.setdefault(str(m.planned.case), m)
    if not examples:
        return []
    figure, axes = plt.subplots(1, len(examples), figsize=(5.0 * len(examples), 3.2))
    for axis, (case, m) in zip(np.atleast_1d(axes), examples.items(), strict=True):
        log = logs[m.planned.run.key]
        s = np.asarray(log["s_m"], dtype=float)
        axis.plot(s, log["mu_true"], color="black", label="true mu")
        axis.plot(s, log["mu_context"], color="#2166ac", linestyle="--", label="context's mu")
        axis.fill_between(
            s, log["mu_estimate_low"], log["mu_estimate_high"], color="#b2182b", alpha=0.2
        )
        axis.plot(s, log["mu_estimate"], color="#b2182b", linewidth=0.8, label="estimate")
        axis.plot(s, log["mu_loop"], color="#1b7837", label="loop's mu")
        axis.set_title(f"{case}: {m.planned.run.scenario.scenario_id}", fontsize=9)
        axis.set_xlabel("course arc length (m)")
        axis.set_ylim(0.0, 1.25)
        axis.grid(alpha=0.3)
    np.atleast_1d(axes)[0].set_ylabel("friction coefficient")
    np.atleast_1d(axes)[0].legend(fontsize=6, loc="upper right")
    figure.tight_layout()
    return save_figure(figure, directory, "friction_estimate")


tables = run_and_finding_tables("friction")


def cli_lines(results: list[ArmResult]) -> list[str]:
    """A line per case, scenario group and arm."""
    return [f"{r.case}, {r.group}, {r.arm}: {r.successes}/{r.runs} success" for r in results]


cli_cases = finding_rows
