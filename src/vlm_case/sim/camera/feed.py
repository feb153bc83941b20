"""The ego's front camera in the loop: a frame at the car's pose whenever the context asks.

The loop makes a feed only for a backend that reads images, so a run with the oracle or the
surrogate never makes an OpenGL context; a feed makes its renderer at once, so a machine
that cannot render says so before the run starts. Frames show the scenario's CARLA-style
conditions with the seed's appearance nuisances (asphalt tint, roadside density, camera
shake, ...), the road as driven, a surface that changes along the road drawn where it
changes (so the camera sees the change ahead before the wheels reach it), and the lead where
it is.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from vlm_case.sim.camera.appearance import Appearance, appearance_for, with_surfaces
from vlm_case.sim.camera.renderer import Renderer, RendererUnavailableError
from vlm_case.sim.camera.scene import TOWN_LAYOUTS, SceneLayout
from vlm_case.sim.route import Route
from vlm_case.sim.scenario import Scenario
from vlm_case.validation import InvalidInputError


class CameraFeed:
    """Renders the front camera for one run.

    Args:
        scenario: what is driven (its conditions set the look).
        route: the course.
        size: (width, height) of the frames.
        seed: the run's seed (the appearance nuisances and roadside placement).
        reader: the name of the backend the frames are for (for the error message).

    Raises:
        InvalidInputError: the scenario has no camera conditions.
        RendererUnavailableError: no OpenGL context can be made here.
    """

    def __init__(
        self,
        scenario: Scenario,
        route: Route,
        size: tuple[int, int],
        seed: int,
        reader: str = "the context backend",
    ) -> None:
        if scenario.conditions is None:
            raise InvalidInputError(
                f"{scenario.scenario_id}: no camera conditions to render for the context"
            )
        self._route = route
        self._seed = seed
        self._appearance: Appearance = appearance_for(
            scenario.conditions, np.random.default_rng([seed, 1])
        )
        profile = scenario.surfaces
        if profile is not None and len(set(profile.surfaces)) > 1:
            # The surface changes along the road are drawn where they are, so the camera
            # sees a change ahead before the wheels reach it. A road of one surface keeps
            # the conditions' own look (the frames the classifier was trained on).
            self._appearance = with_surfaces(
                self._appearance, profile, np.random.default_rng([seed, 2])
            )
        self._layout: SceneLayout = TOWN_LAYOUTS.get(scenario.town, SceneLayout())
        try:
            self._renderer: Renderer | None = Renderer(*size)
        except RendererUnavailableError as error:
            raise RendererUnavailableError(
                f"context backend {reader!r} reads the front camera, which cannot render "
                f"here ({error}); a backend that needs no camera: --context oracle or surrogate"
            ) from None

    def frame(
        self,
        s_m: float,
        lateral_offset_m: float,
        heading_error_rad: float,
        lead_centre_s_m: float | None,
    ) -> NDArray[np.uint8]:
        """The camera image at the ego's pose (H x W x 3, uint8)."""
        if self._renderer is None:
            raise RuntimeError("the camera feed is closed")
        return self._renderer.render(
            self._route,
            s_m,
            self._appearance,
            lateral_offset_m=lateral_offset_m,
            heading_error_rad=heading_error_rad,
            lead_s_m=lead_centre_s_m,
            layout=self._layout,
            seed=self._seed,
        ).image

    def close(self) -> None:
        """Release the OpenGL context (if one was made)."""
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
