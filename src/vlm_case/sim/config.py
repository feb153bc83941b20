"""The ``road`` section of the configuration tree: the friction the world's surfaces really
have (the physics, apart from the perception mapping Phi)."""

from __future__ import annotations

from dataclasses import field

from vlm_case.context.labels import RoadSurface
from vlm_case.validation import settings, within


@settings
class SurfaceFrictionConfig:
    """The true tyre-road friction coefficient of each surface (CARLA's calibration)."""

    dry: float = within(0.8, 0.0, 1.5, low_inclusive=False)
    wet: float = within(0.4, 0.0, 1.5, low_inclusive=False)
    snow: float = within(0.2, 0.0, 1.5, low_inclusive=False)

    def of(self, surface: RoadSurface) -> float:
        """The friction coefficient of a surface."""
        return float(getattr(self, surface.value))


@settings
class RoadConfig:
    """The world's road: the friction its surfaces really have.

    Attributes:
        friction: true friction per surface (independent of the perception mapping Phi).
    """

    friction: SurfaceFrictionConfig = field(default_factory=SurfaceFrictionConfig)
