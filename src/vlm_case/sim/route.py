"""Routes: a lane centreline by arc length, with the lane frame (s, e_y, e_psi) around it.

A :class:`Route` holds lane-centre samples at uniform arc-length spacing: position, heading,
curvature and lane width. Between samples the centreline is taken as the circular arc that
leaves sample i with its heading and curvature, so positions and the projection of a world
pose into the lane frame are exact on arcs and straights (the CARLA routes are made of both).

The course a run drives is the mapped route with a straight run-up before it (both vehicles
start at rest there, docs/design.md, "Routes") and a straight extension after it (so a lead
ahead of a finishing ego still has road). Course arc length ``s_m`` starts at 0 at the
beginning of the run-up.
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from vlm_case.user_files import read_text_file, shown_path
from vlm_case.validation import ConfigError, brief

FloatArray = NDArray[np.float64]

ROUTE_COLUMNS = ("s_m", "x_m", "y_m", "heading_rad", "curvature_1pm", "lane_width_m")
"""Columns of a route CSV file, in order."""

TOWNS = {"town03": "town03_route.csv", "town04": "town04_route.csv"}
"""Routes shipped with the package (CARLA Town03 and Town04, see ``sim/data/SOURCE.md``)."""

DEFAULT_RUN_UP_M = 150.0
DEFAULT_EXTENSION_M = 600.0

MAX_CURVATURE_1PM = 0.2
"""Tightest lane centreline a route may have: a 5 m radius, below the vehicle's own turning
circle (wheelbase / tan(0.5 rad) = 5.3 m) and tighter than any hairpin of a public road."""


class RouteError(ConfigError):
    """A route is malformed: gaps, NaN, non-uniform spacing, inconsistent headings."""


@dataclass(frozen=True, slots=True)
class LanePose:
    """A pose in the lane frame: arc length, lateral offset (+ left), heading error (+ CCW)."""

    s_m: float
    lateral_offset_m: float
    heading_error_rad: float


def _wrap(angle: FloatArray | float) -> FloatArray | float:
    """Wrap an angle to (-pi, pi]."""
    wrapped: FloatArray | float = -((-np.asarray(angle) + math.pi) % (2.0 * math.pi) - math.pi)
    return wrapped


def _arc_offset(
    curvature: FloatArray | float, distance: FloatArray | float
) -> tuple[FloatArray, FloatArray]:
    """Displacement (along, across) after ``distance`` on an arc of ``curvature``."""
    k = np.asarray(curvature, dtype=np.float64)
    d = np.asarray(distance, dtype=np.float64)
    kd = k * d
    small = np.abs(kd) < 1e-9
    safe_k = np.where(small, 1.0, k)
    along = np.where(small, d - k**2 * d**3 / 6.0, np.sin(kd) / safe_k)
    across = np.where(small, 0.5 * k * d**2, (1.0 - np.cos(kd)) / safe_k)
    return along, across


@dataclass(frozen=True, eq=False)
class Route:
    """A lane centreline sampled every ``spacing_m`` of arc length (see module docstring).

    Attributes:
        name: what the route is (e.g. ``"town04"``).
        s_m: course arc length of each sample, uniform, starting at 0.
        x_m, y_m: centreline position (right-handed world frame, m).
        heading_rad: direction of travel, unwrapped (continuous), anticlockwise from +x.
        curvature_1pm: signed curvature, positive for a left turn.
        lane_width_m: width of the lane.
        route_start_s_m: course arc length where the mapped route begins (after the run-up).
        route_end_s_m: course arc length where the mapped route ends (before the extension).
    """

    name: str
    s_m: FloatArray
    x_m: FloatArray
    y_m: FloatArray
    heading_rad: FloatArray
    curvature_1pm: FloatArray
    lane_width_m: FloatArray
    route_start_s_m: float
    route_end_s_m: float

    def __post_init__(self) -> None:
        columns = (self.s_m, self.x_m, self.y_m, self.heading_rad, self.curvature_1pm)
        n = len(self.s_m)
        if n < 3:
            raise RouteError(f"route {self.name}: needs at least 3 samples, got {n}")
        for column_name, column in zip(ROUTE_COLUMNS, (*columns, self.lane_width_m), strict=True):
            if len(column) != n:
                raise RouteError(f"route {self.name}: column {column_name} has {len(column)} rows")
            if not np.isfinite(column).all():
                raise RouteError(f"route {self.name}: column {column_name} holds NaN or inf")
        steps = np.diff(self.s_m)
        spacing = float(steps[0])
        if spacing <= 0.0 or not np.allclose(steps, spacing, rtol=0.0, atol=1e-6):
            raise RouteError(f"route {self.name}: s_m must increase in uniform steps")
        if (self.lane_width_m <= 0.0).any():
            raise RouteError(f"route {self.name}: lane_width_m must be > 0")
        sharpest = int(np.argmax(np.abs(self.curvature_1pm)))
        if abs(self.curvature_1pm[sharpest]) > MAX_CURVATURE_1PM:
            raise RouteError(
                f"route {self.name}: curvature {self.curvature_1pm[sharpest]:.4g} 1/m at "
                f"s = {self.s_m[sharpest]:.2f} m is beyond any road (|curvature| <= "
                f"{MAX_CURVATURE_1PM} 1/m, a {1 / MAX_CURVATURE_1PM:.0f} m radius)"
            )
        chords = np.hypot(np.diff(self.x_m), np.diff(self.y_m))
        worst = float(np.max(np.abs(chords - spacing)))
        if worst > 0.05 * spacing + 1e-3:
            index = int(np.argmax(np.abs(chords - spacing)))
            raise RouteError(
                f"route {self.name}: gap or jump at s = {self.s_m[index]:.2f} m "
                f"(samples {chords[index]:.3f} m apart, spacing {spacing:.3f} m)"
            )
        travel = np.arctan2(np.diff(self.y_m), np.diff(self.x_m))
        mid_heading = self.heading_rad[:-1] + 0.5 * np.diff(self.heading_rad)
        mismatch = np.abs(_wrap(travel - mid_heading))
        if float(np.max(mismatch)) > 0.05:
            index = int(np.argmax(mismatch))
            raise RouteError(
                f"route {self.name}: heading disagrees with the positions at "
                f"s = {self.s_m[index]:.2f} m"
            )
        # Between samples the centreline is the arc leaving each sample with its heading and
        # curvature: it must arrive at the next sample, or the curvature column is wrong.
        along, across = _arc_offset(self.curvature_1pm[:-1], spacing)
        start = self.heading_rad[:-1]
        miss = np.hypot(
            self.x_m[:-1] + along * np.cos(start) - across * np.sin(start) - self.x_m[1:],
            self.y_m[:-1] + along * np.sin(start) + across * np.cos(start) - self.y_m[1:],
        )
        if float(np.max(miss)) > 0.02 * spacing + 2e-3:
            index = int(np.argmax(miss))
            raise RouteError(
                f"route {self.name}: curvature {self.curvature_1pm[index]:.4g} 1/m at "
                f"s = {self.s_m[index]:.2f} m disagrees with the positions (its arc misses "
                f"the next sample by {miss[index]:.3f} m)"
            )
        if not (self.s_m[0] <= self.route_start_s_m < self.route_end_s_m <= self.s_m[-1]):
            raise RouteError(f"route {self.name}: route start/end outside the samples")

    @property
    def spacing_m(self) -> float:
        """Arc length between samples."""
        return float(self.s_m[1] - self.s_m[0])

    @property
    def length_m(self) -> float:
        """Length of the mapped route (without run-up and extension)."""
        return self.route_end_s_m - self.route_start_s_m

    @property
    def end_s_m(self) -> float:
        """Course arc length of the last sample."""
        return float(self.s_m[-1])

    def _index(self, s_m: FloatArray | float) -> NDArray[np.intp]:
        raw = np.floor((np.asarray(s_m, dtype=np.float64) - self.s_m[0]) / self.spacing_m)
        return np.asarray(np.clip(raw, 0, len(self.s_m) - 2), dtype=np.intp)

    def position_at(self, s_m: FloatArray | float) -> tuple[FloatArray, FloatArray]:
        """Centreline position (x, y) at course arc length ``s_m`` (exact on arcs)."""
        i = self._index(s_m)
        distance = np.asarray(s_m, dtype=np.float64) - self.s_m[i]
        along, across = _arc_offset(self.curvature_1pm[i], distance)
        heading = self.heading_rad[i]
        cos_h, sin_h = np.cos(heading), np.sin(heading)
        return (
            self.x_m[i] + along * cos_h - across * sin_h,
            self.y_m[i] + along * sin_h + across * cos_h,
        )

    def heading_at(self, s_m: FloatArray | float) -> FloatArray:
        """Centreline heading (unwrapped) at ``s_m``."""
        i = self._index(s_m)
        distance = np.asarray(s_m, dtype=np.float64) - self.s_m[i]
        return np.asarray(self.heading_rad[i] + self.curvature_1pm[i] * distance)

    def curvature_at(self, s_m: FloatArray | float) -> FloatArray:
        """Curvature at ``s_m`` (linear between samples)."""
        return np.asarray(np.interp(s_m, self.s_m, self.curvature_1pm), dtype=np.float64)

    def lane_width_at(self, s_m: FloatArray | float) -> FloatArray:
        """Lane width at ``s_m``."""
        return np.asarray(np.interp(s_m, self.s_m, self.lane_width_m), dtype=np.float64)

    def max_abs_curvature_ahead(self, s_m: float, horizon_m: float) -> float:
        """Largest |curvature| over [s, s + horizon] (the preview for shared-budget braking)."""
        start = int(self._index(s_m))
        stop = int(self._index(s_m + horizon_m)) + 2
        return float(np.max(np.abs(self.curvature_1pm[start:stop])))

    def project(
        self, x_m: float, y_m: float, yaw_rad: float, s_hint_m: float | None = None
    ) -> LanePose:
        """Lane-frame pose of a world pose: arc length, lateral offset and heading error.

        1. Find the nearest sample (within 25 m of ``s_hint_m`` when given, else anywhere).
        2. Project onto the arc that leaves that sample (exact on arcs and straights); if the
           foot falls outside [sample, next sample), repeat from the sample just behind it, so
           that the projection inverts :meth:`position_at`.
        """
        if s_hint_m is None:
            window = slice(0, len(self.s_m))
        else:
            centre = int(self._index(s_hint_m))
            reach = int(25.0 / self.spacing_m) + 1
            window = slice(max(0, centre - reach), min(len(self.s_m), centre + reach + 1))
        dx = self.x_m[window] - x_m
        dy = self.y_m[window] - y_m
        index = int(np.argmin(dx * dx + dy * dy)) + (window.start or 0)
        last = len(self.s_m) - 2
        index = min(index, last)
        for _ in range(8):
            along, across = self._local_projection(index, x_m, y_m)
            # Use the arc of the sample just behind the foot point, as position_at does.
            step = math.floor(along / self.spacing_m + 1e-9)  # a foot on a sample stays put
            target = min(max(index + step, 0), last)
            if target == index:
                break
            index = target
        s_m = float(self.s_m[index] + along)
        heading = float(self.heading_at(s_m))
        return LanePose(s_m, across, float(_wrap(yaw_rad - heading)))

    def _local_projection(self, index: int, x_m: float, y_m: float) -> tuple[float, float]:
        """(arc length past sample ``index``, signed offset) of a point, on that sample's arc."""
        heading = float(self.heading_rad[index])
        k = float(self.curvature_1pm[index])
        dx, dy = x_m - float(self.x_m[index]), y_m - float(self.y_m[index])
        along = dx * math.cos(heading) + dy * math.sin(heading)
        across = -dx * math.sin(heading) + dy * math.cos(heading)
        if abs(k) < 1e-12:
            return along, across
        # On a circle of curvature k through the sample: the point's angle around the centre
        # gives the arc length, its distance from the centre the offset.
        arc = math.atan2(k * along, 1.0 - k * across) / k
        offset = (1.0 - math.hypot(1.0 - k * across, k * along)) / k
        return arc, offset


def route_from_samples(
    name: str,
    samples: dict[str, FloatArray],
    *,
    run_up_m: float = DEFAULT_RUN_UP_M,
    extension_m: float = DEFAULT_EXTENSION_M,
) -> Route:
    """Build a course from route samples: straight run-up + route + straight extension.

    Args:
        name: route name.
        samples: arrays for each of :data:`ROUTE_COLUMNS`, uniform in ``s_m``.
        run_up_m: straight road before the route (both vehicles start on it at rest).
        extension_m: straight road after the route's end.
    """
    if run_up_m < 0.0 or extension_m < 0.0:
        raise RouteError("run_up_m and extension_m must be >= 0")
    s = np.asarray(samples["s_m"], dtype=np.float64)
    steps = np.diff(s)
    if s.size < 3 or not np.isfinite(s).all():
        raise RouteError(f"route {name}: s_m needs at least 3 finite samples")
    spacing = float(steps[0])
    if spacing <= 0.0 or not np.allclose(steps, spacing, rtol=0.0, atol=1e-6):
        raise RouteError(f"route {name}: s_m must increase in uniform steps")
    heading = np.unwrap(np.asarray(samples["heading_rad"], dtype=np.float64))
    x, y = (np.asarray(samples[c], dtype=np.float64) for c in ("x_m", "y_m"))
    before = np.arange(round(run_up_m / spacing), 0, -1) * spacing
    after = np.arange(1, round(extension_m / spacing) + 1) * spacing
    width = np.asarray(samples["lane_width_m"], dtype=np.float64)
    curvature = np.asarray(samples["curvature_1pm"], dtype=np.float64)
    start_h, end_h = heading[0], heading[-1]
    columns = {
        "x_m": [x[0] - before * math.cos(start_h), x, x[-1] + after * math.cos(end_h)],
        "y_m": [y[0] - before * math.sin(start_h), y, y[-1] + after * math.sin(end_h)],
        "heading_rad": [np.full(before.size, start_h), heading, np.full(after.size, end_h)],
        "curvature_1pm": [np.zeros(before.size), curvature, np.zeros(after.size)],
        "lane_width_m": [np.full(before.size, width[0]), width, np.full(after.size, width[-1])],
    }
    joined = {key: np.concatenate(parts) for key, parts in columns.items()}
    course_s = np.arange(joined["x_m"].size, dtype=np.float64) * spacing
    start = before.size * spacing
    return Route(
        name=name,
        s_m=course_s,
        route_start_s_m=start,
        route_end_s_m=start + float(s[-1] - s[0]),
        **joined,
    )


def _is_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def read_route_csv(path: Path | str, text: str | None = None) -> dict[str, FloatArray]:
    """Read a route CSV (columns :data:`ROUTE_COLUMNS`), validating its header and numbers."""
    source = shown_path(path)
    content = text if text is not None else read_text_file(Path(path), "route file", RouteError)
    try:
        rows = list(csv.reader(content.splitlines()))
    except csv.Error as error:  # e.g. a field over the csv module's 128 kB limit
        raise RouteError(f"{source}: not a route CSV ({error})") from None
    if not rows or tuple(rows[0]) != ROUTE_COLUMNS:
        raise RouteError(f"{source}: header must be {','.join(ROUTE_COLUMNS)}")
    values: list[list[float]] = []
    for line, row in enumerate(rows[1:], start=2):
        if len(row) != len(ROUTE_COLUMNS):
            raise RouteError(
                f"{source}: line {line}: {len(row)} values, every row needs {len(ROUTE_COLUMNS)}"
            )
        try:
            values.append([float(value) for value in row])
        except ValueError:
            bad = next(value for value in row if not _is_number(value))
            raise RouteError(f"{source}: line {line}: {brief(bad)} is not a number") from None
    data = np.array(values, dtype=np.float64).reshape(-1, len(ROUTE_COLUMNS))
    return {name: data[:, i] for i, name in enumerate(ROUTE_COLUMNS)}


def load_route(
    town: str,
    *,
    run_up_m: float = DEFAULT_RUN_UP_M,
    extension_m: float = DEFAULT_EXTENSION_M,
) -> Route:
    """The shipped route of a town (``"town03"`` or ``"town04"``) as a course."""
    key = town.lower()
    if key not in TOWNS:
        raise RouteError(f"unknown town {town!r}; known: {', '.join(TOWNS)}")
    resource = resources.files("vlm_case.sim").joinpath("data", TOWNS[key])
    samples = read_route_csv(TOWNS[key], text=resource.read_text(encoding="utf-8"))
    return route_from_samples(key, samples, run_up_m=run_up_m, extension_m=extension_m)


def write_route_csv(samples: dict[str, FloatArray], path: Path) -> None:
    """Write route samples in the shipped CSV format (columns :data:`ROUTE_COLUMNS`)."""
    path.write_text(route_csv_text(samples), encoding="utf-8")


def route_csv_text(samples: dict[str, FloatArray]) -> str:
    """Route samples as the text of a route CSV (what :func:`write_route_csv` writes)."""
    formats = ("%.2f", "%.4f", "%.4f", "%.6f", "%.7f", "%.3f")
    heading = np.asarray(samples["heading_rad"])
    wrapped = dict(samples, heading_rad=np.asarray(_wrap(heading)))
    rows = [",".join(ROUTE_COLUMNS)]
    for i in range(len(samples["s_m"])):
        rows.append(
            ",".join(fmt % wrapped[c][i] for fmt, c in zip(formats, ROUTE_COLUMNS, strict=True))
        )
    return "\n".join(rows) + "\n"


def load_route_csv(
    path: Path, *, run_up_m: float = DEFAULT_RUN_UP_M, extension_m: float = DEFAULT_EXTENSION_M
) -> Route:
    """A course from a route CSV file of any map (as written by :func:`write_route_csv`)."""
    text = read_text_file(path, "route file", RouteError)
    return route_from_samples(
        path.stem, read_route_csv(path, text=text), run_up_m=run_up_m, extension_m=extension_m
    )
