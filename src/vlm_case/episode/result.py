"""A finished run as a value: what was driven, with which configuration, how it ended."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from vlm_case.config import VlmCaseConfig
from vlm_case.loop.closed_loop import ClosedLoop
from vlm_case.loop.log_schema import LOG_SCHEMA_VERSION, RunLog
from vlm_case.loop.metrics import RunMetrics
from vlm_case.loop.outcome import Outcome
from vlm_case.sim.scenario import Scenario


@dataclass(frozen=True)
class EpisodeResult:
    """A finished run: its outcome, metrics and per-step log.

    Attributes:
        scenario: what was driven.
        config: the resolved configuration every part of the run used.
        controller: the controller's name.
        context_backend: the context backend's name.
        seed: the run's seed.
        outcome: the one outcome label (:class:`vlm_case.loop.outcome.Outcome`).
        paper_outcome: the outcome as the paper counts it (a failure's mode at the point the
            paper ends a failed run; see :mod:`vlm_case.loop.outcome`); equal to
            ``outcome`` for every other run.
        reason: a sentence on why the run ended.
        metrics: the run's metrics.
        route_name: the course driven.
        route_start_s_m: course arc length where the mapped route begins.
        route_end_s_m: course arc length where it ends.
        log: per-step columns (:class:`vlm_case.loop.log_schema.LogRow`).
    """

    scenario: Scenario
    config: VlmCaseConfig
    controller: str
    context_backend: str
    seed: int
    outcome: Outcome
    paper_outcome: Outcome
    reason: str
    metrics: RunMetrics
    route_name: str
    route_start_s_m: float
    route_end_s_m: float
    log: RunLog = field(repr=False)

    @classmethod
    def of(
        cls, loop: ClosedLoop, config: VlmCaseConfig, controller: str, seed: int
    ) -> EpisodeResult:
        """The result of a loop whose outcome is decided (raises before)."""
        ended = loop.result()
        route = loop.world.route
        return cls(
            scenario=loop.world.scenario,
            config=config,
            controller=controller,
            context_backend=loop.perception.backend_name,
            seed=seed,
            outcome=ended.outcome,
            paper_outcome=ended.paper_outcome,
            reason=ended.reason,
            metrics=ended.metrics,
            route_name=route.name,
            route_start_s_m=route.route_start_s_m,
            route_end_s_m=route.route_end_s_m,
            log=ended.log,
        )

    @property
    def solver(self) -> str | None:
        """The MPC solver mode the run used, or None for a controller without one."""
        return self.config.controller.solver

    def summary(self) -> dict[str, Any]:
        """The run summary (what ``summary.json`` holds)."""
        return {
            "scenario_id": self.scenario.scenario_id,
            "route": self.route_name,
            "route_start_s_m": self.route_start_s_m,
            "route_end_s_m": self.route_end_s_m,
            "town": self.scenario.town,
            "condition": self.scenario.condition_id,
            "group": str(self.scenario.group),
            "target_speed_mps": self.scenario.target_speed_mps,
            "lead_speed_mps": None if self.scenario.lead is None else self.scenario.lead.speed_mps,
            "controller": self.controller,
            "solver": self.solver,
            "context_backend": self.context_backend,
            "safeguard": self.config.context.safeguard.enabled,
            "realtime": self.config.context.realtime,
            "seed": self.seed,
            "outcome": str(self.outcome),
            "paper_outcome": str(self.paper_outcome),
            "reason": self.reason,
            "log_schema_version": LOG_SCHEMA_VERSION,
            **self.metrics.to_json(),
        }
