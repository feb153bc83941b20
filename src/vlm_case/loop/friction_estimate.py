"""A friction estimate from the vehicle's own dynamics, fused with the context's mu.

The tyres tell how much grip there is only when they are worked: a tyre's force rises
linearly with its slip at first, whatever the road, and bends over towards its peak
``mu F_z`` as the slip grows. So a pair (slip, normalised force) measured by a car's own
sensors says which peak friction the tyre can have. The estimator keeps a posterior over
mu on a grid:

1. **Sensors** (:func:`read_sensors`): wheel speeds and the ground speed give each axle's
   longitudinal slip; the yaw rate, steering angle and side-slip angle (what an ESC
   side-slip observer estimates; here the plant's with noise) give the slip angles; the IMU's
   longitudinal and lateral accelerations give each axle's force per unit load (the
   longitudinal one with the load transfer and the drive's or the brakes' split between
   the axles; the lateral one ``|a_y| / g``, as a steady turn loads both axles alike).
2. **Likelihood** (:func:`log_likelihood`): the controller chooses the force and the tyre
   answers with slip, so the estimator's nominal tyre (the magic formula with mu as its
   peak factor and a slip stiffness that does not depend on mu) is inverted: for every mu
   of the grid, the slip that would carry the measured force, against the measured slip,
   with the slip's noise and the force's error carried through the curve's slope (near the
   peak a small change of force is a large change of slip, so a reading there is vague
   about slip but firm about mu). For a mu whose peak lies below the measured slip the
   wheel is sliding (or locked): its slip is then set by the wheel, and the force is scored
   at that slip on the falling branch. A force beyond a mu's peak rules that mu out, and
   so does an axle's whole delivered force. A linear tyre scores every mu above the force
   alike (a lower bound only); a tyre near its peak pins mu down. A tyre far from its peak,
   or sliding in the other direction (a locked wheel has lost its side force), is not
   read in that direction. Combined slip short of that still lowers a tyre's force below
   the pure-slip prediction, so the estimate errs low (towards caution) then.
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

import functools
import math
from collections import deque
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from vlm_case.context.settings import FrictionEstimateConfig
from vlm_case.sim.vehicle import PlantState
from vlm_case.sim.vehicle_params import TyreParameters, VehicleParameters

GRAVITY_MPS2 = 9.81
MU_GRID = np.round(np.arange(0.05, 1.2001, 0.01), 2)
"""The friction values the posterior is kept over."""
DRIFT_STEP_M = 10.0
"""The random walk is applied each time the car has driven this far (finer steps would be
below the grid's resolution)."""
PRIOR_SHARE = 1e-4
"""The share of the flat prior mixed in at each reading."""
COMBINED_SLIP_LIMIT = 0.05
"""Beyond this slip (or slip angle, rad) in one direction, a tyre's force in the other falls
well below its pure-slip value (a wheel locked under braking loses its side force): that
other direction is then not read, as it would read as a slippery road."""


def normalised_force(
    slip: float | NDArray[np.float64],
    mu: NDArray[np.float64],
    stiffness: float,
    shape: float,
    curvature: float,
    offset_rad: float = 0.0,
) -> NDArray[np.float64]:
    """The magic formula's force per unit load at ``slip`` for each ``mu``:
    ``mu sin(C atan(B x - E (B x - atan(B x))) + offset)`` with ``B = K / (C mu)``."""
    b_x = stiffness / (shape * mu) * slip
    core = shape * np.arctan(b_x - curvature * (b_x - np.arctan(b_x)))
    return np.asarray(mu * np.sin(core + offset_rad))


@dataclass(frozen=True, slots=True)
class TyreReading:
    """One control step's sensor reading of the tyres, per axle (front, rear).

    Attributes:
        slips: the magic formula's longitudinal input ``p_hx1 - slip`` (positive driving).
        slip_angles_rad: slip angles.
        forces_x: longitudinal force / load (positive driving), from the IMU's a_x, the load
            transfer and how the drive or the brakes split the force between the axles.
        loads_n: the axle loads (the formula's vertical shift scales with them).
        force_y: |a_y| / g from the IMU (each axle's share in a steady turn).
        slip_std, slip_angle_std_rad: the standard deviations the sensor noise gives the
            slips and the slip angles.
    """

    slips: tuple[float, float]
    slip_angles_rad: tuple[float, float]
    forces_x: tuple[float, float]
    force_y: float
    loads_n: tuple[float, float]
    slip_std: float
    slip_angle_std_rad: float


def read_sensors(
    state: PlantState,
    previous_speed_mps: float,
    period_s: float,
    vehicle: VehicleParameters,
    config: FrictionEstimateConfig,
    rng: np.random.Generator,
) -> TyreReading:
    """What a car's sensors say about its tyres this step (with the configured noise)."""
    speed = state.speed_mps + rng.normal(0.0, config.speed_noise_mps)
    beta = state.slip_angle_rad + rng.normal(0.0, config.side_slip_noise_rad)
    yaw_rate = state.yaw_rate_radps + rng.normal(0.0, config.yaw_rate_noise_radps)
    omega_f = state.front_wheel_speed_radps + rng.normal(0.0, config.wheel_speed_noise_radps)
    omega_r = state.rear_wheel_speed_radps + rng.normal(0.0, config.wheel_speed_noise_radps)
    lf, lr = vehicle.cg_to_front_axle_m, vehicle.cg_to_rear_axle_m
    radius, steer, floor = vehicle.wheel_radius_m, state.steer_rad, config.min_speed_mps
    forward = max(speed * math.cos(beta), floor)
    lateral = speed * math.sin(beta)
    alpha_f = math.atan((lateral + yaw_rate * lf) / forward) - steer
    alpha_r = math.atan((lateral - yaw_rate * lr) / forward)
    wheel_f = speed * math.cos(beta) * math.cos(steer) + (lateral + lf * yaw_rate) * math.sin(steer)
    wheel_r = speed * math.cos(beta)
    slip_f = (wheel_f - radius * omega_f) / max(wheel_f, floor)
    slip_r = (wheel_r - radius * omega_r) / max(wheel_r, floor)
    accel_x = (state.speed_mps - previous_speed_mps) / period_s
    accel_x += rng.normal(0.0, config.imu_noise_mps2)
    accel_y = state.speed_mps * state.yaw_rate_radps + rng.normal(0.0, config.imu_noise_mps2)
    # Axle loads with the load transfer; each axle's share of the longitudinal force.
    mass, wheelbase = vehicle.mass_kg, vehicle.wheelbase_m
    load_f = mass * (GRAVITY_MPS2 * lr - accel_x * vehicle.cg_height_m) / wheelbase
    load_r = mass * (GRAVITY_MPS2 * lf + accel_x * vehicle.cg_height_m) / wheelbase
    if accel_x >= 0.0:
        share_f = vehicle.drive_front_share
    elif vehicle.brake_front_share is not None:
        share_f = vehicle.brake_front_share
    else:
        share_f = load_f / (mass * GRAVITY_MPS2)
    force = mass * accel_x
    load_f, load_r = max(load_f, 1.0), max(load_r, 1.0)
    shift = vehicle.tyre.p_hx1
    return TyreReading(
        slips=(shift - slip_f, shift - slip_r),
        slip_angles_rad=(alpha_f, alpha_r),
        forces_x=(share_f * force / load_f, (1.0 - share_f) * force / load_r),
        force_y=abs(accel_y) / GRAVITY_MPS2,
        loads_n=(load_f, load_r),
        slip_std=math.hypot(radius * config.wheel_speed_noise_radps, config.speed_noise_mps)
        / forward,
        slip_angle_std_rad=math.hypot(
            config.side_slip_noise_rad, max(lf, lr) * config.yaw_rate_noise_radps / forward
        ),
    )


@dataclass(frozen=True)
class _InverseTyre:
    """The magic formula's core ``c(u) = C atan(B' u - E (B' u - atan(B' u)))`` with
    ``B' = K / C`` tabulated for inversion: the force per unit load is
    ``mu sin(c(x / mu) + offset)`` at slip ``x``, so a force ``f`` is carried, rising to
    the peak, at the slip ``mu c^-1(asin(f / mu) - offset)``."""

    u: NDArray[np.float64]
    core: NDArray[np.float64]
    slope: NDArray[np.float64]

    @classmethod
    def build(cls, stiffness: float, shape: float, curvature: float) -> _InverseTyre:
        # Fine to u = 2 (the rising branch of every mu), coarse on to a locked wheel's 1 / mu.
        u = np.concatenate([np.linspace(0.0, 2.0, 8001), np.linspace(2.0, 25.0, 4601)[1:]])
        b_u = stiffness / shape * u
        core = shape * np.arctan(b_u - curvature * (b_u - np.arctan(b_u)))
        return cls(u, core, np.gradient(core, u))

    def _rising(
        self,
        ratio: NDArray[np.float64],
        slip: float,
        sign: float,
        offset_rad: float,
        slip_std: float,
        variance: float,
    ) -> NDArray[np.float64]:
        """log p(slip | force, mu) with the slip on the rising branch."""
        theta = np.arcsin(ratio)
        target = np.clip(theta - sign * offset_rad, 0.0, self.core[-1])
        u = np.interp(target, self.core, self.u)
        # |df/dx| = cos(theta) c'(u): the force's error as slip.
        slope = np.cos(theta) * np.interp(u, self.u, self.slope)
        spread = slip_std**2 + variance / np.maximum(slope, 1e-6) ** 2
        predicted = sign * MU_GRID * u
        return np.asarray(-0.5 * (slip - predicted) ** 2 / spread - 0.5 * np.log(spread))

    def _sliding(
        self,
        force: float,
        slip: float,
        sign: float,
        offset_rad: float,
        slip_std: float,
        variance: float,
    ) -> NDArray[np.float64]:
        """log p(force | slip, mu) past the peak: a sliding (or locked) wheel's slip is set
        by the wheel, not by the force, so the force is scored at the measured slip."""
        u = abs(slip) / MU_GRID
        core = np.interp(u, self.u, self.core)
        predicted = MU_GRID * np.sin(core + sign * offset_rad)
        slope = np.abs(np.cos(core + sign * offset_rad)) * np.interp(u, self.u, self.slope)
        spread = variance + (slope * slip_std) ** 2
        return np.asarray(-0.5 * (abs(force) - predicted) ** 2 / spread - 0.5 * np.log(spread))

    def score(
        self, slip: float, force: float, offset_rad: float, slip_std: float, variance: float
    ) -> NDArray[np.float64]:
        """log-likelihood of each mu of the grid (signed slip and force: the offset acts with
        the force's sign): on the rising branch where the slip is below that mu's peak,
        past it otherwise."""
        sign = 1.0 if force >= 0.0 else -1.0
        ratio = np.minimum(abs(force) / MU_GRID, 1.0 - 1e-9)
        # A force beyond a mu's peak is scored as the peak plus the excess's improbability.
        excess = np.maximum(abs(force) - MU_GRID, 0.0)
        peak_u = float(np.interp(np.pi / 2 - sign * offset_rad, self.core, self.u))
        past_peak = abs(slip) > MU_GRID * peak_u
        score = np.where(
            past_peak,
            self._sliding(force, slip, sign, offset_rad, slip_std, variance),
            self._rising(ratio, slip, sign, offset_rad, slip_std, variance),
        )
        return np.asarray(score - 0.5 * excess**2 / variance)


@functools.lru_cache(maxsize=8)
def _inverse_tyres(tyre: TyreParameters) -> tuple[_InverseTyre, _InverseTyre]:
    """The longitudinal and lateral inverse curves of a tyre."""
    return (
        _InverseTyre.build(tyre.p_kx1, tyre.p_cx1, tyre.p_ex1),
        _InverseTyre.build(abs(tyre.p_ky1), tyre.p_cy1, tyre.p_ey1),
    )


def _worked(force: float, slip: float, slip_std: float, stiffness: float, min_force: float) -> bool:
    """Whether a channel is read: at least ``min_force``, or a slip twice what that force
    would take on the initial slope and well clear of the slip's noise."""
    sliding = max(2.0 * min_force / abs(stiffness), 4.0 * slip_std)
    return abs(force) >= min_force or abs(slip) >= sliding


def log_likelihood(
    reading: TyreReading,
    tyre: TyreParameters,
    config: FrictionEstimateConfig,
    weight: float = 1.0,
) -> NDArray[np.float64]:
    """The log-likelihood of each mu of :data:`MU_GRID` given one reading (both axles,
    both directions; a channel with less force than ``min_force`` and no clear slide is
    skipped, and so is one whose tyre slides in the other direction).
    ``weight`` tempers the reading (readings whose errors are correlated count as fewer).
    """
    variance = config.model_error**2 + (config.imu_noise_mps2 / GRAVITY_MPS2) ** 2
    longitudinal, lateral = _inverse_tyres(tyre)
    score = np.zeros(MU_GRID.size)
    for slip, slip_angle, force_x, load in zip(
        reading.slips, reading.slip_angles_rad, reading.forces_x, reading.loads_n, strict=True
    ):
        # A tyre far from its peak says nothing about it (its slope does not depend on mu):
        # such a channel would only carry the model's errors. A small force at a large slip
        # is a sliding tyre, and says much.
        skid = abs(slip - tyre.p_hx1) > COMBINED_SLIP_LIMIT
        drift = abs(slip_angle) > COMBINED_SLIP_LIMIT
        if not drift and _worked(force_x, slip, reading.slip_std, tyre.p_kx1, config.min_force):
            score += longitudinal.score(
                slip, force_x, load * tyre.p_vx1, reading.slip_std, variance
            )
        if not skid and _worked(
            reading.force_y, slip_angle, reading.slip_angle_std_rad, tyre.p_ky1, config.min_force
        ):
            score += lateral.score(
                abs(slip_angle), reading.force_y, 0.0, reading.slip_angle_std_rad, variance
            )
        # The road delivered the axle's whole force, so mu is at least its magnitude:
        # this bounds what combined slip (braking in a turn) would otherwise read as less.
        delivered = math.hypot(force_x, reading.force_y)
        score -= 0.5 * np.maximum(delivered - MU_GRID, 0.0) ** 2 / variance
    return score * weight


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
        vehicle: VehicleParameters,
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
