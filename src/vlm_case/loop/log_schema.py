"""The per-step log of a run: a typed, versioned schema and the recorder that fills it.

Each column has a kind (float, integer, flag or text), a unit and a meaning. The schema's
version is stored with every log (``log.parquet``'s metadata); a reader of another version
refuses the log with a message instead of failing on a column. Bump
:data:`LOG_SCHEMA_VERSION` whenever a column is added, removed, renamed or changes meaning.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

LOG_SCHEMA_VERSION = 3
"""Version 1 was the untyped, all-float log of vlm-case 0.1 before the schema existed;
version 3 added the friction estimate's columns and ``mu_loop``."""


class ColumnKind(enum.StrEnum):
    """How a column's values are stored."""

    FLOAT = "float64"
    INT = "int64"
    FLAG = "bool"
    TEXT = "string"

    @property
    def dtype(self) -> Any:
        """The NumPy dtype of the column's array."""
        return {"float64": np.float64, "int64": np.int64, "bool": np.bool_, "string": object}[
            self.value
        ]


@dataclass(frozen=True, slots=True)
class Column:
    """One column of the log."""

    name: str
    kind: ColumnKind
    unit: str
    description: str


_F, _I, _B, _T = ColumnKind.FLOAT, ColumnKind.INT, ColumnKind.FLAG, ColumnKind.TEXT

LOG_SCHEMA: tuple[Column, ...] = (
    Column("time_s", _F, "s", "simulator time of the control step"),
    Column("s_m", _F, "m", "ego arc length along the course"),
    Column("x_m", _F, "m", "ego position x (world frame)"),
    Column("y_m", _F, "m", "ego position y (world frame)"),
    Column("yaw_rad", _F, "rad", "ego yaw"),
    Column("lateral_offset_m", _F, "m", "e_y, true offset from the lane centre (+ left)"),
    Column("heading_error_rad", _F, "rad", "e_psi, true heading minus lane heading"),
    Column("speed_mps", _F, "m/s", "true ego speed"),
    Column("gap_m", _F, "m", "true bumper-to-bumper gap to the lead (inf without one)"),
    Column("relative_speed_mps", _F, "m/s", "lead speed minus ego speed"),
    Column("ttc_s", _F, "s", "time to collision while closing (inf otherwise)"),
    Column("mu_true", _F, "1", "road friction under the ego"),
    Column("context_event", _T, "", "what the context runner did this step (answers, rejections)"),
    Column("context_in_force", _T, "", "the context in force, labels joined by /"),
    Column("context_age_s", _F, "s", "its age: since the last accepted answer's capture"),
    Column("context_status", _T, "", "waiting, current or stale"),
    Column("mu_context", _F, "1", "mu of the context in force"),
    Column("mu_estimate", _F, "1", "the dynamics' friction estimate, mean (nan: off)"),
    Column("mu_estimate_low", _F, "1", "its lower bound at the set confidence (nan: off)"),
    Column("mu_estimate_high", _F, "1", "its upper bound at the set confidence (nan: off)"),
    Column("mu_loop", _F, "1", "mu of the loop's theta: the context's, clipped by the estimate"),
    Column("o_f_context", _F, "1", "o_f of the context in force"),
    Column("mu_used", _F, "1", "mu the controller decided with (nan: it uses none)"),
    Column("o_f_used", _F, "1", "o_f the controller decided with (nan: it uses none)"),
    Column("accel_cmd_mps2", _F, "m/s^2", "commanded acceleration (nan if not applicable)"),
    Column("steer_cmd_rad", _F, "rad", "commanded steering angle (nan if not applicable)"),
    Column("accel_applied_mps2", _F, "m/s^2", "acceleration acting (after the lag)"),
    Column("steer_applied_rad", _F, "rad", "steering angle acting"),
    Column("friction_usage", _F, "1", "share of f_m mu_true g the acting action demands"),
    Column("grip_usage", _F, "1", "share of mu_true g (the road's whole grip) it demands"),
    Column("footprint_clearance_m", _F, "m", "yawed footprint's clearance to the nearer edge"),
    Column("lane_width_m", _F, "m", "lane width here"),
    Column("lead_s_m", _F, "m", "lead arc length (nan without one)"),
    Column("lead_x_m", _F, "m", "lead position x (nan without one)"),
    Column("lead_y_m", _F, "m", "lead position y (nan without one)"),
    Column("lead_speed_mps", _F, "m/s", "lead speed (0 without one)"),
    Column("lead_accel_mps2", _F, "m/s^2", "lead acceleration achieved (0 without one)"),
    Column("solve_time_s", _F, "s", "wall time of the controller's decision"),
    Column("iterations", _I, "1", "solver iterations"),
    Column("slack_used", _F, "1", "total slack on softened constraints"),
    Column("fallback", _B, "", "a fallback action replaced the controller's own"),
    Column("solver_status", _T, "", "the controller's status for this step"),
    Column("after_outcome", _B, "", "driven after the outcome was decided (a failure's overrun)"),
)
"""Columns of the per-step log, in order."""

LOG_COLUMNS: tuple[str, ...] = tuple(column.name for column in LOG_SCHEMA)
"""Column names, in order."""

COLUMN_KINDS: dict[str, ColumnKind] = {column.name: column.kind for column in LOG_SCHEMA}

RunLog = dict[str, NDArray[Any]]
"""A run's log: one array per column, all of equal length."""


class LogRecorder:
    """Collects one row per control step; every column must be given on every row."""

    def __init__(self) -> None:
        self._rows: dict[str, list[Any]] = {name: [] for name in LOG_COLUMNS}

    def add(self, **values: Any) -> None:
        """Append one row (keyword per column; extra or missing keys are errors)."""
        if values.keys() != self._rows.keys():
            missing = sorted(self._rows.keys() - values.keys())
            extra = sorted(values.keys() - self._rows.keys())
            raise KeyError(f"log row: missing {missing}, unknown {extra}")
        for name, value in values.items():
            self._rows[name].append(value)

    def arrays(self) -> RunLog:
        """The log so far, each column as an array of its kind."""
        return {
            name: np.asarray(self._rows[name], dtype=COLUMN_KINDS[name].dtype)
            for name in LOG_COLUMNS
        }
