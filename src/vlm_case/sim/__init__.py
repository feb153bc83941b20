"""The simulated world: routes (CARLA's maps as lane-centre samples, any OpenDRIVE map with the
``opendrive`` extra), the plant that integrates the vehicle model (:mod:`vlm_case.vehicle`),
the lead vehicle, the road's surfaces and true friction (``config``: the ``road`` section), the
simulator's scenario, and the front camera (:mod:`vlm_case.sim.camera`).
"""
