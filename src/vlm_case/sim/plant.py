"""The plant as an object: state, one control period per call, compiled when a C compiler exists.

:class:`Plant` advances the vehicle of :mod:`vlm_case.vehicle.dynamics` by one control period (held
command, held road friction) per :meth:`Plant.advance`. The CasADi stepper runs either
interpreted (CasADi's virtual machine, always available) or compiled to a shared library with
the system C compiler and cached on disk, which is about 2.5x faster; ``backend="auto"``
compiles when it can and falls back to the interpreter with a warning when it cannot.
"""

from __future__ import annotations

import functools
import math
import os
from pathlib import Path
from typing import Any

import casadi as ca
import numpy as np

from vlm_case.codegen import (
    CompileError,
    CompileMode,
    cache_dir,
    compiled_where_possible,
    load_compiled,
)
from vlm_case.sim.integrator import build_stepper
from vlm_case.validation import InvalidInputError, require_in_range
from vlm_case.vehicle.config import VehicleConfig
from vlm_case.vehicle.state import STATE_NAMES, FloatArray, PlantState


def compile_stepper(function: ca.Function) -> ca.Function:
    """Compile ``function`` to a cached shared library and load it (CompileError if no cc)."""

    def generate(folder: Path) -> Path:
        generator = ca.CodeGenerator("plant_step.c", {"with_header": False})
        generator.add(function)
        generator.generate(f"{folder}{os.sep}")
        return folder / "plant_step.c"

    def load(library: Path) -> ca.Function:
        return ca.external(function.name(), str(library))

    return load_compiled(generate, "plants", load, ("-O2",))


@functools.lru_cache(maxsize=8)
def _stepper(
    parameters: VehicleConfig, dt_s: float, substeps: int, mode: CompileMode, cache: Path
) -> tuple[ca.Function, bool]:
    """The period's stepper and whether it is compiled, built once per process for each
    vehicle, step and cache folder (building and loading it cost about 0.1 s, a tenth of
    a short run; a plant keeps its own buffers, so one function serves every plant)."""
    del cache  # part of the key only: a new cache folder is a new library
    stepper = build_stepper(parameters, dt_s, substeps)
    return compiled_where_possible(
        lambda: compile_stepper(stepper), stepper, mode, "plant", (CompileError, RuntimeError)
    )


class Plant:
    """The ego vehicle: holds the state and advances it one control period at a time.

    Args:
        parameters: the vehicle.
        dt_s: RK4 step (<= 2 ms; 1 ms by default).
        period_s: the control period one :meth:`advance` covers (a multiple of ``dt_s``).
        backend: compiled, interpreted, or auto (compiled when a C compiler exists).
    """

    def __init__(
        self,
        parameters: VehicleConfig | None = None,
        *,
        dt_s: float = 0.001,
        period_s: float = 0.05,
        backend: CompileMode | str = CompileMode.AUTO,
    ) -> None:
        self.parameters = parameters if parameters is not None else VehicleConfig()
        require_in_range("dt_s", dt_s, 0.0, 0.002, low_inclusive=False)
        substeps = round(period_s / dt_s)
        if substeps < 1 or abs(substeps * dt_s - period_s) > 1e-9:
            raise InvalidInputError(f"period_s: {period_s} is not a multiple of dt_s {dt_s}")
        self.dt_s = dt_s
        self.period_s = period_s
        self._stepper, compiled = _stepper(
            self.parameters, dt_s, substeps, CompileMode(backend), cache_dir("plants")
        )
        self.backend = CompileMode.COMPILED if compiled else CompileMode.INTERPRETED
        self._state = np.zeros(len(STATE_NAMES))
        self._view: PlantState | None = None
        # Evaluate through fixed buffers: no argument conversion on every call.
        self._command = np.zeros(2)
        self._friction = np.zeros(1)
        self._next = np.zeros(len(STATE_NAMES))
        buffer, self._evaluate = self._stepper.buffer()
        bind_argument: Any = buffer.set_arg  # CasADi reads each size from the memoryview
        bind_result: Any = buffer.set_res
        bind_argument(0, self._state.data)
        bind_argument(1, self._command.data)
        bind_argument(2, self._friction.data)
        bind_result(0, self._next.data)
        self._buffer = buffer  # keeps the bound buffers alive

    @property
    def state(self) -> PlantState:
        """The current state (one immutable view per state: a step reads it many times)."""
        if self._view is None:
            self._view = PlantState.from_vector(self._state)
        return self._view

    @property
    def state_vector(self) -> FloatArray:
        """The current state as a vector (a copy)."""
        return self._state.copy()

    def reset(self, state: FloatArray | PlantState) -> None:
        """Set the state (a vector in :data:`STATE_NAMES` order or a :class:`PlantState`)."""
        vector = state.to_vector() if isinstance(state, PlantState) else np.asarray(state, float)
        if vector.shape != (len(STATE_NAMES),) or not np.isfinite(vector).all():
            raise InvalidInputError(f"plant state must be {len(STATE_NAMES)} finite numbers")
        self._state[:] = vector
        self._view = None

    def advance(self, *, steer_rad: float, accel_mps2: float, friction: float) -> PlantState:
        """Integrate one control period with the command and road friction held.

        Args:
            steer_rad: commanded front steering angle.
            accel_mps2: commanded longitudinal acceleration.
            friction: road friction coefficient under the car.

        Raises:
            InvalidInputError: a command or the friction is not finite (never integrated).
        """
        if not (math.isfinite(steer_rad) and math.isfinite(accel_mps2)):
            raise InvalidInputError("plant command must be finite")
        require_in_range("friction", friction, 0.0, 1.5, low_inclusive=False)
        self._command[0], self._command[1] = steer_rad, accel_mps2
        self._friction[0] = friction
        self._evaluate()
        self._state[:] = self._next
        self._view = None
        return self.state
