"""The ego's front camera: a headless OpenGL renderer of the route as driven.

* :mod:`.mount` — where the camera sits and how world points project to pixels (pure NumPy).
* :mod:`.weather` — CARLA-style weather and light settings, CARLA's presets, and the labels a
  correct reader gives them (the paper's conditions in these terms:
  :mod:`vlm_case.scenarios.paper`).
* :mod:`.appearance` — the shading parameters of one frame, from labels or CARLA settings,
  with per-seed nuisance factors.
* :mod:`.scene` — the geometry around the ego: road ribbon, verges, roadside objects, lead.
* :mod:`.uniforms` — what the shaders are given for one frame.
* :mod:`.renderer` — :class:`Renderer`, moderngl on an EGL context (Mesa llvmpipe on a CPU).
* :mod:`.feed` — the camera in the loop: a frame at the car's pose whenever the context asks.
"""
