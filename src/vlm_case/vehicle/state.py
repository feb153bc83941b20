"""The plant's state: the order of its vector and a readable view of it (no CasADi needed)."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from vlm_case.vehicle.config import VehicleConfig

FloatArray = NDArray[np.float64]

STATE_NAMES = (
    "x_m",
    "y_m",
    "steer_rad",
    "speed_mps",
    "yaw_rad",
    "yaw_rate_radps",
    "slip_angle_rad",
    "front_wheel_speed_radps",
    "rear_wheel_speed_radps",
    "accel_actual_mps2",
)
"""Plant state, in order: CommonRoad's nine STD states, then the lagged acceleration."""


def initial_state(
    p: VehicleConfig, *, x_m: float, y_m: float, yaw_rad: float, speed_mps: float = 0.0
) -> FloatArray:
    """A straight-ahead state with rolling wheels at ``speed_mps``."""
    state = np.zeros(len(STATE_NAMES))
    state[0], state[1], state[3], state[4] = x_m, y_m, speed_mps, yaw_rad
    state[7] = state[8] = speed_mps / p.wheel_radius_m
    return state


@dataclass(frozen=True, slots=True)
class PlantState:
    """A readable view of one plant state vector."""

    x_m: float
    y_m: float
    steer_rad: float
    speed_mps: float
    yaw_rad: float
    yaw_rate_radps: float
    slip_angle_rad: float
    front_wheel_speed_radps: float
    rear_wheel_speed_radps: float
    accel_actual_mps2: float

    @classmethod
    def from_vector(cls, vector: FloatArray) -> PlantState:
        """Name the entries of a state vector."""
        return cls(*np.asarray(vector, dtype=np.float64).tolist())

    def to_vector(self) -> FloatArray:
        """The state vector, in :data:`STATE_NAMES` order."""
        return np.array([getattr(self, f.name) for f in dataclasses.fields(self)])
