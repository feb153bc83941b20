"""A run as one value, its key, and what executing it yields.

:class:`RunSpec` holds everything that decides a run: the scenario, the resolved
configuration (which names the controller, its solver and the context backend) and the seed.
Its :attr:`~RunSpec.key` is a digest of all of it and of :data:`RESULTS_VERSION`, so a store
keyed by it never confuses two different runs, and a rerun of the same sweep finds the runs
it already has. :func:`execute_run` composes the run through the one composition
(:func:`vlm_case.episode.compose.compose_run`), drives it and returns a :class:`RunRecord`
ready to store; it runs in whichever process an executor picks.
"""

from __future__ import annotations

import functools
import hashlib
import io
import json
import math
import time
import traceback
from dataclasses import dataclass, replace
from typing import Any

import pyarrow.parquet as pq

from vlm_case import __version__
from vlm_case.config import VlmCaseConfig, dump_config
from vlm_case.scenarios.catalogue import RouteSpec, ScenarioSpec, group_plan, paper_catalogue
from vlm_case.scenarios.paper import GROUP_CONTROLLERS, Group
from vlm_case.sim.route import Route
from vlm_case.validation import check_seeds, json_safe, to_plain

RESULTS_VERSION = 6
"""Bumped whenever a change of the simulator, controllers or metrics changes what a run
records; it is part of every run's key, so a store never mixes results of two versions.

2: the plant's kinematic model near standstill holds its acceleration to mu g (it moved a
car from rest at any friction); the perception study's lead speed in m/s is ``kph * KPH``
like the catalogue's (it was ``kph / 3.6``, one ulp apart at 70 km/h).

3: the real-time iteration (the ``rti`` mode, and the backup of a failed fatrop or IPOPT
solve) is one compiled QP-data function and HPIPM's conic, exiting at residuals of 1e-5,
with at most 30 HPIPM iterations instead of 15 (it was CasADi's ``sqpmethod`` with one
iteration); a run whose backup fires can differ from version 2's.

4: the ``rti`` mode calls HPIPM directly (:mod:`vlm_case.control.mpc.hpipm_qp`), the initial
state's step folded into stage 0; its steps differ from version 3's where HPIPM stopped at
its iteration cap. fatrop and IPOPT runs record what they recorded at version 3 (their RTI
backup still goes through CasADi's conic interface).

5: the ``rti`` mode's HPIPM exits at residuals of 1e-3 instead of 1e-5 and starts from a
barrier parameter ``mu0`` of 100 instead of HPIPM's 10 (:data:`~vlm_case.control.mpc.rti.
DIRECT_QP_OPTIONS`), about a fifth fewer interior-point iterations; its steps move within
HPIPM's tolerance. fatrop and IPOPT runs record what they recorded at versions 3 and 4.

6: the ``rti`` mode's QPs are solved by the interior-point method of
:mod:`vlm_case.control.mpc.ocp_ipm` (the slacks eliminated before its Riccati recursion)
instead of HPIPM, to the same tolerance of 1e-3; its steps move within that tolerance, and it
converges on QPs where HPIPM stopped at its iteration cap. fatrop and IPOPT runs record what
they recorded at versions 3 to 5."""


@dataclass(frozen=True)
class RunSpec:
    """One run of a sweep (see module docstring)."""

    scenario: ScenarioSpec
    config: VlmCaseConfig
    seed: int

    @property
    def controller(self) -> str:
        """The controller's name."""
        return self.config.controller.name

    @property
    def solver(self) -> str | None:
        """The MPC's solver, or None for a controller without one."""
        return self.config.controller.solver

    @property
    def context_backend(self) -> str:
        """The context backend's name."""
        return self.config.context.backend

    def identity(self) -> dict[str, Any]:
        """Everything the key digests, as plain data."""
        scenario = to_plain(self.scenario)
        scenario["route"] = {"name": self.scenario.route.name, "digest": self.scenario.route.digest}
        return {
            "results_version": RESULTS_VERSION,
            "scenario": scenario,
            "seed": self.seed,
            "config": to_plain(self.config),
        }

    @functools.cached_property
    def key(self) -> str:
        """A 24-hex-digit digest of :meth:`identity` (the run's key in a store)."""
        text = json.dumps(json_safe(self.identity()), sort_keys=True, separators=(",", ":"))
        return hashlib.sha256(text.encode()).hexdigest()[:24]


def plan_runs(
    scenarios: list[ScenarioSpec],
    controllers: tuple[str, ...],
    seeds: tuple[int, ...],
    config: VlmCaseConfig,
) -> list[RunSpec]:
    """Every (scenario, controller, seed) over one resolved configuration.

    Raises:
        InvalidInputError: a seed outside 0..2**63 - 1, or a scenario that asks a speed beyond the
            vehicle's top speed.
    """
    check_seeds("seeds", seeds)
    from vlm_case.episode.compose import check_speeds  # loads the simulator

    for spec in scenarios:
        check_speeds(spec, config)
    runs: list[RunSpec] = []
    for spec in scenarios:
        for name in controllers:
            section = replace(config.controller, name=name)
            resolved = replace(config, controller=section)
            runs.extend(RunSpec(spec, resolved, seed) for seed in seeds)
    return runs


def plan_group(
    group: Group, controllers: tuple[str, ...] | None, seeds: tuple[int, ...], config: VlmCaseConfig
) -> list[RunSpec]:
    """The runs of a paper group (its controllers unless ``controllers`` is given)."""
    runs: list[RunSpec] = []
    for scenario_group, names in group_plan(group).items():
        chosen = controllers if controllers is not None else names
        runs += plan_runs(paper_catalogue((scenario_group,)), chosen, seeds, config)
    return runs


def plan_user_scenarios(
    specs: list[ScenarioSpec],
    controllers: tuple[str, ...] | None,
    seeds: tuple[int, ...],
    config: VlmCaseConfig,
) -> list[RunSpec]:
    """The runs of user scenarios (each with its group's controllers unless told)."""
    runs: list[RunSpec] = []
    for spec in specs:
        paper_group = GROUP_CONTROLLERS[Group(spec.group.value)]  # its group's in the paper
        chosen = controllers if controllers is not None else paper_group
        runs += plan_runs([spec], chosen, seeds, config)
    return runs


@dataclass(frozen=True)
class RunRecord:
    """A finished run, ready to store.

    Attributes:
        key: the run's key.
        summary: the run's summary (outcome, metrics, what was driven).
        config_yaml: the resolved configuration the run used.
        log_parquet: the per-step log as Parquet bytes (Arrow schema of the run log).
        timings: wall seconds spent composing, driving, in the controller, and encoding.
    """

    key: str
    summary: dict[str, Any]
    config_yaml: str
    log_parquet: bytes
    timings: dict[str, float]


@dataclass(frozen=True)
class RunFailure:
    """A run that raised instead of finishing (a bug or an environment problem)."""

    key: str
    error: str
    detail: str


@functools.lru_cache(maxsize=32)
def _course(route: RouteSpec) -> Route:
    """Each course once per process (a worker drives many runs on the same few)."""
    return route.load()


def execute_run(spec: RunSpec) -> RunRecord | RunFailure:
    """Compose, drive and encode one run; a raised error comes back as a :class:`RunFailure`."""
    try:
        return _execute(spec)
    except Exception as error:  # a sweep records it and goes on
        return RunFailure(spec.key, f"{type(error).__name__}: {error}", traceback.format_exc())


def _execute(spec: RunSpec) -> RunRecord:
    from vlm_case.episode.compose import compose_run  # loads the simulator
    from vlm_case.episode.storage import log_table

    start = time.perf_counter()
    scenario, route = spec.scenario.build(spec.config.road, _course(spec.scenario.route))
    run = compose_run(spec.config, scenario, seed=spec.seed, route=route)
    composed = time.perf_counter()
    result = run.drive()
    driven = time.perf_counter()
    buffer = io.BytesIO()
    pq.write_table(log_table(result.log, spec.key), buffer, compression="zstd")
    summary = result.summary()
    summary.update(
        key=spec.key,
        swept_speed_kph=spec.scenario.swept_speed_kph,
        vlm_case_version=__version__,
        results_version=RESULTS_VERSION,
    )
    solve_s = float(sum(t for t in result.log["solve_time_s"] if math.isfinite(t)))
    end = time.perf_counter()
    timings = {
        "compose_s": composed - start,
        "drive_s": driven - composed,
        "controller_s": solve_s,
        "encode_s": end - driven,
        "wall_s": end - start,
    }
    return RunRecord(
        key=spec.key,
        summary=json_safe(summary),
        config_yaml=dump_config(spec.config),
        log_parquet=buffer.getvalue(),
        timings=timings,
    )
