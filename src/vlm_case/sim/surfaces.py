"""The road's surfaces along the course, and the friction each really has.

The physics is not the perception: the true friction of each surface is a setting of the
world (:class:`vlm_case.sim.config.RoadConfig`), apart from what the perception mapping Phi
(:class:`vlm_case.context.config.FrictionTableConfig`) makes the controller *assume* a surface
means; the two start out equal (the paper calibrated Phi in CARLA so that they are), and a
study may mis-calibrate either without changing the other.
"""

from __future__ import annotations

import bisect
from dataclasses import dataclass

from vlm_case.context.labels import RoadSurface
from vlm_case.sim.config import SurfaceFrictionConfig
from vlm_case.sim.friction import FrictionProfile
from vlm_case.validation import ConfigError, require_finite, require_in_range


@dataclass(frozen=True, slots=True)
class SurfaceProfile:
    """The surface per stretch of road: ``surfaces[i]`` from ``starts_m[i]`` (course arc length).

    ``SurfaceProfile.uniform(RoadSurface.SNOW)`` is a snowy road; ``SurfaceProfile((0, 550),
    (RoadSurface.DRY, RoadSurface.SNOW))`` turns to snow 550 m into the course.

    ``frictions`` (empty, or one per stretch) overrides the world's table on a stretch: a
    stretch that looks and reads ``dry`` with friction 0.15 is black ice. None keeps the
    table's value.
    """

    starts_m: tuple[float, ...]
    surfaces: tuple[RoadSurface, ...]
    frictions: tuple[float | None, ...] = ()

    def __post_init__(self) -> None:
        if not self.starts_m or len(self.starts_m) != len(self.surfaces):
            raise ConfigError("surfaces: starts_m and surfaces need the same, >0 length")
        if self.frictions and len(self.frictions) != len(self.surfaces):
            raise ConfigError("surfaces: frictions must be empty or one per stretch")
        for i, value in enumerate(self.frictions):
            if value is not None:
                require_in_range(f"frictions[{i}]", value, 0.0, 1.5, low_inclusive=False)
        for i, (start, surface) in enumerate(zip(self.starts_m, self.surfaces, strict=True)):
            require_finite(f"starts_m[{i}]", start)
            if not isinstance(surface, RoadSurface):
                raise ConfigError(f"surfaces[{i}]: {surface!r} is not one of dry, wet, snow")
        if list(self.starts_m) != sorted(self.starts_m) or self.starts_m[0] > 0.0:
            raise ConfigError("surfaces: starts_m must increase and begin at or before 0")

    @classmethod
    def uniform(cls, surface: RoadSurface) -> SurfaceProfile:
        """The same surface everywhere."""
        return cls((0.0,), (surface,))

    def at(self, s_m: float) -> RoadSurface:
        """The surface at course arc length ``s_m``."""
        index = max(0, bisect.bisect_right(self.starts_m, s_m) - 1)
        return self.surfaces[index]

    def least_grip_over(
        self, start_m: float, end_m: float, table: SurfaceFrictionConfig
    ) -> RoadSurface:
        """The surface label of least friction by ``table`` anywhere on ``[start_m, end_m]``
        (what is in view: an override such as black ice does not show)."""
        if end_m < start_m:
            raise ConfigError(f"least_grip_over: end {end_m} m is before start {start_m} m")
        first = max(0, bisect.bisect_right(self.starts_m, start_m) - 1)
        last = max(0, bisect.bisect_right(self.starts_m, end_m) - 1)
        return min(self.surfaces[first : last + 1], key=table.of)

    def friction(self, table: SurfaceFrictionConfig) -> FrictionProfile:
        """The true friction along the road: the world's table, or a stretch's override."""
        overrides = self.frictions or (None,) * len(self.surfaces)
        values = tuple(
            table.of(surface) if value is None else value
            for surface, value in zip(self.surfaces, overrides, strict=True)
        )
        return FrictionProfile(self.starts_m, values)
