"""Road friction along the course: mu_true as a piecewise-constant function of arc length."""

from __future__ import annotations

import bisect
from dataclasses import dataclass

from vlm_case.validation import ConfigError, require_finite, require_in_range


@dataclass(frozen=True, slots=True)
class FrictionProfile:
    """Friction coefficient per stretch of road: ``values[i]`` from ``starts_m[i]`` on.

    ``FrictionProfile.uniform(0.2)`` is a snowy road; ``FrictionProfile((0, 400, 450),
    (0.8, 0.4, 0.8))`` has a wet patch from 400 m to 450 m of course arc length.
    """

    starts_m: tuple[float, ...]
    values: tuple[float, ...]

    def __post_init__(self) -> None:
        if not self.starts_m or len(self.starts_m) != len(self.values):
            raise ConfigError("friction profile: starts_m and values need the same, >0 length")
        for i, (start, value) in enumerate(zip(self.starts_m, self.values, strict=True)):
            require_finite(f"starts_m[{i}]", start)
            require_in_range(f"values[{i}]", value, 0.0, 1.5, low_inclusive=False)
        if list(self.starts_m) != sorted(self.starts_m) or self.starts_m[0] > 0.0:
            raise ConfigError("friction profile: starts_m must increase and begin at or before 0")

    @classmethod
    def uniform(cls, value: float) -> FrictionProfile:
        """The same friction everywhere."""
        return cls((0.0,), (value,))

    def at(self, s_m: float) -> float:
        """Friction coefficient at course arc length ``s_m``."""
        index = max(0, bisect.bisect_right(self.starts_m, s_m) - 1)
        return self.values[index]
