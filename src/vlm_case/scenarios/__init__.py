"""What is driven: the paper's facts and scenarios, and scenarios a user describes.

:mod:`~vlm_case.scenarios.paper` holds what the paper fixes (conditions with their context
and camera look, towns and speeds, the controllers of each group, its claims);
:mod:`~vlm_case.scenarios.catalogue` turns them into scenario descriptions
(:class:`~vlm_case.scenarios.catalogue.ScenarioSpec`, the one factory of the simulator's
scenarios: :func:`~vlm_case.scenarios.catalogue.paper_spec`); YAML scenarios come from
:mod:`~vlm_case.scenarios.scenario_file`.
"""
