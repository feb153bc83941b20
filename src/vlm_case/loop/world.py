"""The physical side of one run: the scenario, its course, the ego plant and the lead.

Composition builds the world (:func:`vlm_case.episode.compose.build_world`); the loop reads
where things are and advances it one control period at a time.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from vlm_case.sim.lead import LeadVehicle
from vlm_case.sim.plant import Plant
from vlm_case.sim.route import Route
from vlm_case.sim.scenario import Scenario


@dataclass
class World:
    """What is driven and where.

    Attributes:
        scenario: town, condition, speeds, lead and surfaces.
        route: the course (run-up, route, extension).
        plant: the ego vehicle, placed at its start.
        lead: the lead vehicle, or None without one.
        start_s_m: the ego's start on the course.
        half_lengths_m: the ego's half length plus the lead's (centre distance minus this is
            the bumper-to-bumper gap).
    """

    scenario: Scenario
    route: Route
    plant: Plant
    lead: LeadVehicle | None
    start_s_m: float
    half_lengths_m: float

    def gap_m(self, ego_s_m: float) -> float:
        """True bumper-to-bumper gap to the lead from the ego at ``ego_s_m`` (inf without one)."""
        return math.inf if self.lead is None else self.lead.s_m - ego_s_m - self.half_lengths_m

    def advance(
        self, steer_rad: float, accel_mps2: float, friction: float, period_s: float
    ) -> None:
        """One control period: the plant under the held command and friction, and the lead."""
        self.plant.advance(steer_rad=steer_rad, accel_mps2=accel_mps2, friction=friction)
        if self.lead is not None:
            self.lead.advance(period_s)
