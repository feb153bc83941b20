"""Controllers built by name from the sections of the configuration tree they need.

A factory takes the ``controller`` section (which names the controller and holds every
controller's settings), the ``envelope`` and ``vehicle`` sections, the control period and the
course, so the envelope, limits and solver a controller drives with are exactly those the run
saves. CasADi loads only when an MPC is built.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

from vlm_case.control.base import Controller
from vlm_case.control.config import CONTROLLER_NAMES, ControllerConfig
from vlm_case.control.filtered import SafetyFilteredController
from vlm_case.control.mpc.config import VARIANTS
from vlm_case.control.pure_pursuit.controller import PositionSource, PurePursuitController
from vlm_case.envelope.config import EnvelopeConfig
from vlm_case.vehicle.config import VehicleConfig


@dataclass(frozen=True, slots=True)
class ControllerSetting:
    """What a controller is built from: its sections of the tree, the period and the course.

    Attributes:
        controller: the ``controller`` section.
        envelope: the ``envelope`` section.
        vehicle: the ``vehicle`` section (the limits the safety filter enforces).
        period_s: the control period.
        route: lane-centre positions of the course (for the trackers).
    """

    controller: ControllerConfig
    envelope: EnvelopeConfig
    vehicle: VehicleConfig
    period_s: float
    route: PositionSource


ControllerFactory = Callable[[ControllerSetting], Controller]


def _mpc_factory(variant: str) -> ControllerFactory:
    def build(setting: ControllerSetting) -> Controller:
        from vlm_case.control.mpc.variants import make_mpc  # loads CasADi

        return make_mpc(variant, setting.controller.mpc, setting.envelope)

    return build


def _pure_pursuit(setting: ControllerSetting) -> Controller:
    return PurePursuitController(
        setting.route, setting.controller.pure_pursuit, period_s=setting.period_s
    )


def _filtered_pure_pursuit(setting: ControllerSetting) -> Controller:
    return SafetyFilteredController(
        _pure_pursuit(setting),
        setting.envelope,
        setting.vehicle.steer_max_rad,
        setting.vehicle.accel_time_constant_s,
    )


def _vlm_mpc(setting: ControllerSetting) -> Controller:
    from vlm_case.control.vlm_mpc.controller import VlmMpcController  # loads CasADi

    return VlmMpcController(setting.route, setting.controller.vlm_mpc)


CONTROLLERS: dict[str, ControllerFactory] = {
    "pure-pursuit": _pure_pursuit,
    "vlm-mpc": _vlm_mpc,
    "pure-pursuit+filter": _filtered_pure_pursuit,
    **{name: _mpc_factory(name) for name in VARIANTS},
}
"""Known controllers by name."""

if set(CONTROLLERS) != set(CONTROLLER_NAMES):
    raise RuntimeError(f"the controller registry {sorted(CONTROLLERS)} lacks a named controller")


def build_controller(
    controller: ControllerConfig,
    envelope: EnvelopeConfig,
    vehicle: VehicleConfig,
    period_s: float,
    route: PositionSource,
) -> Controller:
    """A fresh controller for one course, as ``controller`` names and configures it."""
    setting = ControllerSetting(controller, envelope, vehicle, period_s, route)
    return CONTROLLERS[controller.name](setting)
