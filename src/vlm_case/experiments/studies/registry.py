"""The studies the command line offers (``vlm-case study NAME``), by name.

Each is a :class:`~vlm_case.experiments.studies.protocol.StudySpec`: its name and help, and
the module that implements :class:`~vlm_case.experiments.studies.protocol.Study` (here
``NAME_study.py``, over the scenarios, plan and measures of ``NAME.py``). A new study adds its
module and one entry here.
"""

from __future__ import annotations

from vlm_case.experiments.studies import friction_study, perception_study, transitions_study
from vlm_case.experiments.studies.protocol import StudySpec

_SPECS = (
    StudySpec(
        "perception",
        perception_study,
        "CASE-MPC's success against a surrogate VLM's accuracy, error mode and latency",
        "six runs (Town03, snow, 40 km/h)",
        default_seeds=(0,),
    ),
    StudySpec(
        "transitions",
        transitions_study,
        "CASE-MPC where the road turns to snow (or dry) before a curve, by context source",
        "two runs per seed (Town03, snow 50 m before the curve)",
    ),
    StudySpec(
        "friction",
        friction_study,
        "CASE-MPC with and without the friction estimate where the camera is wrong",
        "three runs per seed (Town03)",
    ),
)

STUDIES: dict[str, StudySpec] = {spec.name: spec for spec in _SPECS}
"""Every study by its name, in the order the command line lists them."""
