"""One run: composed from the configuration tree, driven, kept as a value and on disk.

:func:`~vlm_case.episode.compose.compose_run` builds a run from a resolved configuration (the
world, the perception side and the controller) and drives it to an
:class:`~vlm_case.episode.result.EpisodeResult`; :mod:`~vlm_case.episode.storage` writes and
reads run folders; :mod:`~vlm_case.episode.video` renders a run's video; the Gymnasium
environment lives in :mod:`vlm_case.episode.gym_env` (importing it registers
``vlm_case/LaneFollow-v0``; it needs the ``gym`` extra).
"""
