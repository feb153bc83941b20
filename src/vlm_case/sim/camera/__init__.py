"""The ego's front camera: a headless OpenGL renderer of the route as driven.

* :mod:`.mount` — where the camera sits and how world points project to pixels (pure NumPy).
* :mod:`.weather` — CARLA-style weather and light settings, the paper's scenario presets,
  and their scene-context labels.
* :mod:`.appearance` — the shading parameters of one frame, from labels or CARLA settings,
  with per-seed nuisance factors.
* :mod:`.scene` — the geometry around the ego: road ribbon, verges, roadside objects, lead.
* :mod:`.renderer` — :class:`Renderer`, moderngl on an EGL context (Mesa llvmpipe on a CPU).
"""
