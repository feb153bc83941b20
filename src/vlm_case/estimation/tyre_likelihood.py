"""The likelihood of each friction coefficient given one sensor reading of the tyres.

The controller chooses the force and the tyre answers with slip, so the estimator's nominal
tyre (the plant's magic formula, :mod:`vlm_case.vehicle.tyres`, with mu as its peak factor
and a slip stiffness that does not depend on mu) is inverted: for every mu of the grid, the
slip that would carry the measured force, against the measured slip, with the slip's noise
and the force's error carried through the curve's slope. See
:mod:`vlm_case.estimation.friction` for the whole method.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from vlm_case.constants import GRAVITY_MPS2
from vlm_case.estimation.config import FrictionEstimateConfig
from vlm_case.estimation.sensors import TyreReading
from vlm_case.vehicle.config import TyreConfig
from vlm_case.vehicle.tyres import magic_core

MU_GRID = np.round(np.arange(0.05, 1.2001, 0.01), 2)
"""The friction values the posterior is kept over."""
COMBINED_SLIP_LIMIT = 0.05
"""Beyond this slip (or slip angle, rad) in one direction, a tyre's force in the other falls
well below its pure-slip value (a wheel locked under braking loses its side force): that
other direction is then not read, as it would read as a slippery road."""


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
        core = magic_core(stiffness / shape, shape, curvature, u)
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
def _inverse_tyres(tyre: TyreConfig) -> tuple[_InverseTyre, _InverseTyre]:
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
    tyre: TyreConfig,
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
