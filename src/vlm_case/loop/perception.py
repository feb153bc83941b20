"""The perception side of one run: camera, context runner, mapping Phi and friction estimate.

Composition builds it (:func:`vlm_case.episode.compose.build_perception`); each control
step the loop asks it what the car knows now (:meth:`Perception.sense`):

1. when a frame is due, the camera renders one at the car's pose and the runner hands it,
   with the truth the oracle reads, to the backend off the control step;
2. the runner gives the context in force (the safeguard's, or the conservative one);
3. Phi maps it to theta;
4. with the friction estimate on, the tyres' reading overrules the context's mu where they
   contradict it (less grip at once, more grip after the safeguard's hold).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import NDArray

from vlm_case.context.config import MappingConfig
from vlm_case.context.in_force import ContextInForce, ContextStatus
from vlm_case.context.mapping import to_parameters
from vlm_case.context.runner import ContextEvent, ContextRunner
from vlm_case.envelope.parameters import EnvelopeParameters
from vlm_case.estimation.friction import FrictionEstimate, FrictionEstimator
from vlm_case.sim.camera.feed import CameraFeed
from vlm_case.sim.route import LanePose
from vlm_case.sim.scenario import Scenario
from vlm_case.vehicle.state import PlantState


@dataclass(frozen=True, slots=True)
class Reading:
    """What the car knows at one step.

    Attributes:
        in_force: the context in force, its age and status.
        theta: the envelope parameters the loop hands the controller.
        mu_context: the mu of the context in force (before the friction estimate).
        estimate: the friction estimate's posterior summary (None when it is off).
    """

    in_force: ContextInForce
    theta: EnvelopeParameters
    mu_context: float
    estimate: FrictionEstimate | None


class Perception:
    """The camera (if the backend reads images), the runner, Phi and the friction estimate.

    Args:
        runner: the context runner around the run's backend.
        mapping: Phi's tables.
        period_s: the control period (the estimate's step).
        lookahead_m: the truth a request carries has the least-grip surface within this
            distance ahead (0: the surface under the car).
        camera: the front camera, or None for a backend that reads no image.
        estimator: the friction estimate, or None when it is off.
    """

    def __init__(
        self,
        runner: ContextRunner,
        mapping: MappingConfig,
        *,
        period_s: float,
        lookahead_m: float = 0.0,
        camera: CameraFeed | None = None,
        estimator: FrictionEstimator | None = None,
    ) -> None:
        self.runner = runner
        self.mapping = mapping
        self.camera = camera
        self.estimator = estimator
        self._period_s = period_s
        self._lookahead_m = lookahead_m
        in_force = ContextInForce(runner.safeguard.context, math.inf, ContextStatus.WAITING)
        theta = to_parameters(in_force.context, mapping)
        estimate = None if estimator is None else estimator.estimate
        self.reading = Reading(in_force, theta, theta.friction_coeff, estimate)

    @property
    def backend_name(self) -> str:
        """The context backend's name."""
        return self.runner.backend.name

    def sense(
        self,
        time_s: float,
        scenario: Scenario,
        pose: LanePose,
        lead_s_m: float | None,
        state: PlantState,
        previous_speed_mps: float,
        driven_m: float,
    ) -> Reading:
        """What the car knows at ``time_s`` (the steps of the module docstring)."""
        # 1. A frame when one is due, read off this step.
        if self.runner.capture_due(time_s):
            truth = scenario.truth_ahead(pose.s_m, self._lookahead_m)
            self.runner.submit(time_s, self._frame(pose, lead_s_m), truth)
        # 2-3. The context in force, and its theta under Phi.
        in_force = self.runner.update(time_s)
        theta = to_parameters(in_force.context, self.mapping)
        mu_context = theta.friction_coeff
        estimate = None
        if self.estimator is not None:
            # 4. The tyres overrule the context's mu where they contradict it.
            estimate = self.estimator.update(state, previous_speed_mps, self._period_s, driven_m)
            fused = self.estimator.fuse(mu_context, time_s)
            theta = replace(theta, friction_coeff=fused)
        self.reading = Reading(in_force, theta, mu_context, estimate)
        return self.reading

    def _frame(self, pose: LanePose, lead_s_m: float | None) -> NDArray[np.uint8] | None:
        """The front camera now, if the backend reads images."""
        if self.camera is None:
            return None
        return self.camera.frame(pose.s_m, pose.lateral_offset_m, pose.heading_error_rad, lead_s_m)

    def drain_events(self) -> list[ContextEvent]:
        """What the runner did with its frames since the last call."""
        return self.runner.drain_events()

    def close(self) -> None:
        """Release the context worker and the camera."""
        self.runner.close()
        if self.camera is not None:
            self.camera.close()
