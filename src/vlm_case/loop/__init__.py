"""One run stepped one control period at a time.

:class:`~vlm_case.loop.closed_loop.ClosedLoop` steps a :class:`~vlm_case.loop.world.World`
(plant, lead, course) and a :class:`~vlm_case.loop.perception.Perception` (camera, context
runner, Phi, friction estimate) that composition built (:mod:`vlm_case.episode.compose`),
records each step as a :class:`~vlm_case.loop.log_schema.LogRow`, and applies the termination
rules (:mod:`~vlm_case.loop.outcome`); :mod:`~vlm_case.loop.metrics` reads a run's metrics off
its log. Its settings are :class:`~vlm_case.loop.config.LoopConfig`.
"""
