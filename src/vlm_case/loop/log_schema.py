"""The per-step log of a run: a typed, versioned schema and the recorder that fills it.

Each column has a kind (float, integer, flag or text), a unit and a meaning. The schema's
version is stored with every log (``log.parquet``'s metadata); a reader of another version
refuses the log with a message instead of failing on a column. Bump
:data:`LOG_SCHEMA_VERSION` whenever a column is added, removed, renamed or changes meaning.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass, field, fields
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


def _column(unit: str, description: str) -> Any:
    """A log column's field: its unit and meaning travel in the field's metadata."""
    return field(metadata={"unit": unit, "description": description})


@dataclass(frozen=True, slots=True)
class LogRow:
    """One control step of a run's log: the one declaration of its columns.

    Each field is a column; its annotation gives the column's kind (``float``, ``int``,
    ``bool`` for a flag, ``str`` for text) and its metadata the unit and meaning.
    :data:`LOG_SCHEMA` is read from this class, so a column is added, renamed or removed
    here alone (and :data:`LOG_SCHEMA_VERSION` bumped).
    """

    time_s: float = _column("s", "simulator time of the control step")
    s_m: float = _column("m", "ego arc length along the course")
    x_m: float = _column("m", "ego position x (world frame)")
    y_m: float = _column("m", "ego position y (world frame)")
    yaw_rad: float = _column("rad", "ego yaw")
    lateral_offset_m: float = _column("m", "e_y, true offset from the lane centre (+ left)")
    heading_error_rad: float = _column("rad", "e_psi, true heading minus lane heading")
    speed_mps: float = _column("m/s", "true ego speed")
    gap_m: float = _column("m", "true bumper-to-bumper gap to the lead (inf without one)")
    relative_speed_mps: float = _column("m/s", "lead speed minus ego speed")
    ttc_s: float = _column("s", "time to collision while closing (inf otherwise)")
    mu_true: float = _column("1", "road friction under the ego")
    context_event: str = _column("", "what the context runner did this step (answers, rejections)")
    context_in_force: str = _column("", "the context in force, labels joined by /")
    context_age_s: float = _column("s", "its age: since the last accepted answer's capture")
    context_status: str = _column("", "waiting, current or stale")
    mu_context: float = _column("1", "mu of the context in force")
    mu_estimate: float = _column("1", "the dynamics' friction estimate, mean (nan: off)")
    mu_estimate_low: float = _column("1", "its lower bound at the set confidence (nan: off)")
    mu_estimate_high: float = _column("1", "its upper bound at the set confidence (nan: off)")
    mu_loop: float = _column("1", "mu of the loop's theta: the context's, clipped by the estimate")
    o_f_context: float = _column("1", "o_f of the context in force")
    mu_used: float = _column("1", "mu the controller decided with (nan: it uses none)")
    o_f_used: float = _column("1", "o_f the controller decided with (nan: it uses none)")
    accel_cmd_mps2: float = _column("m/s^2", "commanded acceleration (nan if not applicable)")
    steer_cmd_rad: float = _column("rad", "commanded steering angle (nan if not applicable)")
    accel_applied_mps2: float = _column("m/s^2", "acceleration acting (after the lag)")
    steer_applied_rad: float = _column("rad", "steering angle acting")
    friction_usage: float = _column("1", "share of f_m mu_true g the acting action demands")
    grip_usage: float = _column("1", "share of mu_true g (the road's whole grip) it demands")
    footprint_clearance_m: float = _column("m", "yawed footprint's clearance to the nearer edge")
    lane_width_m: float = _column("m", "lane width here")
    lead_s_m: float = _column("m", "lead arc length (nan without one)")
    lead_x_m: float = _column("m", "lead position x (nan without one)")
    lead_y_m: float = _column("m", "lead position y (nan without one)")
    lead_speed_mps: float = _column("m/s", "lead speed (0 without one)")
    lead_accel_mps2: float = _column("m/s^2", "lead acceleration achieved (0 without one)")
    solve_time_s: float = _column("s", "wall time of the controller's decision")
    iterations: int = _column("1", "solver iterations")
    slack_used: float = _column("1", "total slack on softened constraints")
    fallback: bool = _column("", "a fallback action replaced the controller's own")
    solver_status: str = _column("", "the controller's status for this step")
    after_outcome: bool = _column("", "driven after the outcome was decided (a failure's overrun)")


_KINDS = {
    "float": ColumnKind.FLOAT,
    "int": ColumnKind.INT,
    "bool": ColumnKind.FLAG,
    "str": ColumnKind.TEXT,
}

LOG_SCHEMA: tuple[Column, ...] = tuple(
    Column(f.name, _KINDS[str(f.type)], f.metadata["unit"], f.metadata["description"])
    for f in fields(LogRow)
)
"""Columns of the per-step log, in order (read from :class:`LogRow`)."""

LOG_COLUMNS: tuple[str, ...] = tuple(column.name for column in LOG_SCHEMA)
"""Column names, in order."""

COLUMN_KINDS: dict[str, ColumnKind] = {column.name: column.kind for column in LOG_SCHEMA}

RunLog = dict[str, NDArray[Any]]
"""A run's log: one array per column, all of equal length."""


class LogRecorder:
    """Collects one :class:`LogRow` per control step."""

    def __init__(self) -> None:
        self._rows: dict[str, list[Any]] = {name: [] for name in LOG_COLUMNS}

    def add(self, row: LogRow) -> None:
        """Append one row."""
        for name, values in self._rows.items():
            values.append(getattr(row, name))

    def arrays(self) -> RunLog:
        """The log so far, each column as an array of its kind."""
        return {
            name: np.asarray(self._rows[name], dtype=COLUMN_KINDS[name].dtype)
            for name in LOG_COLUMNS
        }
