"""The ego vehicle as a model: its parameters, state, tyres, axles and equations of motion.

One definition that every layer shares (as CommonRoad passes one parameter object to every
model): ``config`` (the ``vehicle`` section of the configuration tree), ``state`` (the state
vector), ``tyres`` and ``axles`` (the magic formula, slips, slip angles and load transfer,
written once over NumPy or CasADi), and ``dynamics`` (the plant's right-hand side, CasADi; the
only module here that loads it). :mod:`vlm_case.sim` integrates the model; the friction
estimate (:mod:`vlm_case.estimation`) inverts its tyre.
"""
