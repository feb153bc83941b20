"""A friction estimate from the vehicle's own dynamics, fused with the context's mu.

The tyres tell how much grip there is only when they are worked: a tyre's force rises
linearly with its slip at first, whatever the road, and bends over towards its peak
``mu F_z`` as the slip grows. So a pair (slip, normalised force) measured by a car's own
sensors says which peak friction the tyre can have. The estimator keeps a posterior over
mu on a grid:

1. **Sensors** (:func:`.sensors.read_sensors`): wheel speeds and the ground speed give each
   axle's longitudinal slip; the yaw rate, steering angle and side-slip angle (what an ESC
   side-slip observer estimates; here the plant's with noise) give the slip angles; the IMU's
   longitudinal and lateral accelerations give each axle's force per unit load (the
   longitudinal one with the load transfer and the drive's or the brakes' split between
   the axles; the lateral one ``|a_y| / g``, as a steady turn loads both axles alike).
2. **Likelihood** (:func:`.tyre_likelihood.log_likelihood`): the controller chooses the force
   and the tyre answers with slip, so the estimator's nominal tyre (the plant's magic formula
   with mu as its peak factor and a slip stiffness that does not depend on mu) is inverted: for
   every mu of the grid, the slip that would carry the measured force, against the measured
   slip, with the slip's noise and the force's error carried through the curve's slope (near the
   peak a small change of force is a large change of slip, so a reading there is vague about
   slip but firm about mu). For a mu whose peak lies below the measured slip the wheel is
   sliding (or locked): its slip is then set by the wheel, and the force is scored at that slip
   on the falling branch. A force beyond a mu's peak rules that mu out, and so does an axle's
   whole delivered force. A linear tyre scores every mu above the force alike (a lower bound
   only); a tyre near its peak pins mu down. A tyre far from its peak, or sliding in the other
   direction (a locked wheel has lost its side force), is not read in that direction. Combined
   slip short of that still lowers a tyre's force below the pure-slip prediction, so the
   estimate errs low (towards caution) then.
3. **Forgetting by distance** (:meth:`FrictionEstimator.update`): the road's grip may
   change along the way, so mu random-walks with distance (std ``drift_per_sqrt_m`` per
   square-root metre): old evidence widens as the car drives on, not while it stands; a
   small share of the flat prior keeps every mu possible, so a sudden change is found.
4. **Fusion** (:meth:`FrictionEstimator.fuse`): where the tyres contradict the context,
   they win. If the posterior's upper bound at the configured confidence is below the
   context's mu, the loop uses a cautious estimate, the posterior's lower quartile (the
   upper bound sat above the true mu by more than the envelope's friction margin absorbs,
   the mean somewhat above it, and the lower bound, widening between excitations, far
   below it; each made runs leave the road); if the lower bound is above it, the loop uses
   that bound (the least grip the tyres have shown). A lowering applies at once and is
   kept for ``hold_s`` after the evidence ends; a raising applies only once it has held for
   ``hold_s`` (the time the safeguard takes to confirm a relaxing answer).
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from vlm_case.estimation.config import FrictionEstimateConfig
from vlm_case.estimation.sensors import read_sensors
from vlm_case.estimation.tyre_likelihood import MU_GRID, log_likelihood
from vlm_case.vehicle.config import VehicleConfig
from vlm_case.vehicle.state import PlantState

DRIFT_STEP_M = 10.0
"""The random walk is applied each time the car has driven this far (finer steps would be
below the grid's resolution)."""
PRIOR_SHARE = 1e-4
"""The share of the flat prior mixed in at each reading."""


@dataclass(frozen=True, slots=True)
class FrictionEstimate:
    """The posterior's summary: mean, the lower and upper bounds at the confidence, and a
    cautious value (the lower quartile)."""

    mean: float
    low: float
    high: float
    cautious: float


class FrictionEstimator:
    """The posterior over mu and its fusion with the context (see module docstring).

    Args:
        config: the estimator's settings.
        vehicle: the car (tyre model, geometry).
        hold_s: how long evidence of more grip must hold before it relaxes the loop's mu.
        seed: the sensor noise's seed.
    """

    def __init__(
        self,
        config: FrictionEstimateConfig,
        vehicle: VehicleConfig,
        hold_s: float,
        seed: int,
    ) -> None:
        self.config = config
        self._vehicle = vehicle
        self._hold_s = hold_s
        self._rng = np.random.default_rng([seed, 3])
        self._prior = np.full(MU_GRID.size, 1.0 / MU_GRID.size)
        self._posterior = self._prior.copy()
        self._undrifted_m = 0.0
        self._held: deque[tuple[float, float, float]] = deque()
        self.estimate = self._summary()

    def update(
        self, state: PlantState, previous_speed_mps: float, period_s: float, distance_m: float
    ) -> FrictionEstimate:
        """Take one step's sensor reading after the car drove ``distance_m``."""
        self._undrifted_m += max(0.0, distance_m)
        if self._undrifted_m >= DRIFT_STEP_M:
            self._posterior = _drift(
                self._posterior, self.config.drift_per_sqrt_m * math.sqrt(self._undrifted_m)
            )
            self._undrifted_m = 0.0
        self._posterior = (1.0 - PRIOR_SHARE) * self._posterior + PRIOR_SHARE * self._prior
        if state.speed_mps >= self.config.min_speed_mps:
            reading = read_sensors(
                state, previous_speed_mps, period_s, self._vehicle, self.config, self._rng
            )
            weight = min(1.0, period_s / self.config.error_correlation_s)
            scores = log_likelihood(reading, self._vehicle.tyre, self.config, weight)
            weighted = self._posterior * np.exp(scores - scores.max())
            self._posterior = weighted / weighted.sum()
        self.estimate = self._summary()
        return self.estimate

    def _summary(self) -> FrictionEstimate:
        cumulative = np.cumsum(self._posterior)
        tail = 0.5 * (1.0 - self.config.confidence)
        last = MU_GRID.size - 1
        low = float(MU_GRID[min(int(np.searchsorted(cumulative, tail)), last)])
        high = float(MU_GRID[min(int(np.searchsorted(cumulative, 1.0 - tail)), last)])
        cautious = float(MU_GRID[min(int(np.searchsorted(cumulative, 0.25)), last)])
        return FrictionEstimate(float(self._posterior @ MU_GRID), low, high, cautious)

    def fuse(self, mu_context: float, time_s: float) -> float:
        """The loop's mu: the context's, or the tyres' where they contradict it (a lowering,
        to the cautious estimate, at once and held for ``hold_s``; a raising, to the lower
        bound, once it has held that long)."""
        estimate = self.estimate
        cap = estimate.cautious if estimate.high < mu_context else math.inf
        floor = estimate.low if estimate.low > mu_context else -math.inf
        self._held.append((time_s, cap, floor))
        while self._held and self._held[0][0] < time_s - self._hold_s - 1e-9:
            self._held.popleft()
        cap = min(item[1] for item in self._held)
        floor = min(item[2] for item in self._held)
        return min(cap, max(mu_context, floor))


def _drift(posterior: NDArray[np.float64], std: float) -> NDArray[np.float64]:
    """The posterior after a random walk of ``std`` in mu (a Gaussian blur on the grid)."""
    offsets = MU_GRID[:, None] - MU_GRID[None, :]
    kernel = np.exp(-0.5 * (offsets / max(std, 1e-9)) ** 2)
    kernel /= kernel.sum(axis=0, keepdims=True)
    blurred = kernel @ posterior
    return np.asarray(blurred / blurred.sum())
