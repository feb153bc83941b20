"""The closed loop: simulator, context, envelope and controller composed into runs.

:func:`vlm_case.loop.compose.compose_run` builds a run from a resolved configuration; the
Gymnasium environment lives in :mod:`vlm_case.loop.gym_env` (importing it registers
``vlm_case/LaneFollow-v0``; it needs the ``gym`` extra).
"""
