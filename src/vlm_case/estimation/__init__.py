"""Estimation beside control: what the car's own sensors say about the road.

:mod:`~vlm_case.estimation.friction` keeps a posterior over the friction coefficient from the
tyres' slips and forces (:mod:`~vlm_case.estimation.sensors`,
:mod:`~vlm_case.estimation.tyre_likelihood`) and fuses it with the context's mu; its settings
are :class:`~vlm_case.estimation.config.FrictionEstimateConfig`. It shares the plant's tyre,
slip and load formulas (:mod:`vlm_case.vehicle`) and knows nothing of the simulator.
"""
