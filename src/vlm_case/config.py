"""The configuration tree of a vlm-case run, loaded from YAML and validated on load.

One frozen dataclass per part of a run: the mapping Phi, the envelope, the vehicle, the road,
the closed loop, the context pipeline and the controller. A YAML file overrides any subset
of the defaults; an unknown key, a duplicate key or a bad value anywhere is an error naming
it. The tree is what a run is composed from (:func:`vlm_case.episode.compose.compose_run`) and
what it saves as its ``config.yaml``, so reloading that file reproduces the run.

The vehicle is defined once: the envelope's wheelbase, length and width, the MPC's and
VLM-MPC's actuator lag and the trackers' wheelbase are derived from the ``vehicle`` section
(:data:`DERIVED`). A derived field left at its default takes the vehicle's value; one set to
anything else is an error, as is a controller limit beyond what the vehicle can do.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from dataclasses import field, replace
from pathlib import Path
from typing import Any

import yaml

from vlm_case.constants import GRAVITY_MPS2
from vlm_case.context.config import ContextConfig, MappingConfig
from vlm_case.control.config import ControllerConfig
from vlm_case.control.mpc.config import MpcConfig
from vlm_case.control.pure_pursuit.config import PurePursuitConfig
from vlm_case.control.vlm_mpc.config import VlmMpcConfig
from vlm_case.envelope.config import EnvelopeConfig
from vlm_case.loop.config import LoopConfig
from vlm_case.sim.config import RoadConfig
from vlm_case.user_files import load_yaml_mapping, shown_path
from vlm_case.validation import ConfigError, from_mapping, settings, to_plain
from vlm_case.vehicle.config import VehicleConfig

VehicleValue = Callable[[VehicleConfig], float]

_FROM_VEHICLE = "it is derived from the vehicle section, set that instead"

DERIVED: tuple[tuple[str, str, str, VehicleValue, str], ...] = (
    (
        "envelope",
        "wheelbase_m",
        "the vehicle's cg_to_front_axle_m + cg_to_rear_axle_m",
        lambda v: v.wheelbase_m,
        _FROM_VEHICLE,
    ),
    ("envelope", "vehicle_length_m", "the vehicle's length_m", lambda v: v.length_m, _FROM_VEHICLE),
    ("envelope", "vehicle_width_m", "the vehicle's width_m", lambda v: v.width_m, _FROM_VEHICLE),
    (
        "envelope",
        "gravity_mps2",
        "the plant's g",
        lambda _: GRAVITY_MPS2,
        "g is a constant of the physics, not a setting",
    ),
    (
        "controller.mpc",
        "accel_lag_s",
        "the vehicle's accel_time_constant_s",
        lambda v: v.accel_time_constant_s,
        _FROM_VEHICLE,
    ),
    (
        "controller.vlm_mpc",
        "accel_lag_s",
        "the vehicle's accel_time_constant_s",
        lambda v: v.accel_time_constant_s,
        _FROM_VEHICLE,
    ),
    (
        "controller.pure_pursuit",
        "wheelbase_m",
        "the vehicle's wheelbase_m",
        lambda v: v.wheelbase_m,
        _FROM_VEHICLE,
    ),
    (
        "controller.vlm_mpc.steering",
        "wheelbase_m",
        "the vehicle's wheelbase_m",
        lambda v: v.wheelbase_m,
        _FROM_VEHICLE,
    ),
)
"""(section, field, source, its value, what to do instead): fields that copy another one."""


@settings
class VlmCaseConfig:
    """Every parameter of a vlm-case run.

    Attributes:
        mapping: the context-to-parameter tables of Phi: what the controller assumes.
        envelope: the safety-envelope parameters; its vehicle geometry is derived.
        vehicle: the ego plant, the one definition of the vehicle.
        road: the world's true friction per surface (the physics, apart from Phi).
        loop: the closed-loop settings.
        context: where the context comes from and how it reaches the controller.
        controller: which controller drives and every controller's settings.
    """

    mapping: MappingConfig = field(default_factory=MappingConfig)
    envelope: EnvelopeConfig = field(default_factory=EnvelopeConfig)
    vehicle: VehicleConfig = field(default_factory=VehicleConfig)
    road: RoadConfig = field(default_factory=RoadConfig)
    loop: LoopConfig = field(default_factory=LoopConfig)
    context: ContextConfig = field(default_factory=ContextConfig)
    controller: ControllerConfig = field(default_factory=ControllerConfig)

    def __post_init__(self) -> None:
        sections: dict[str, Any] = {"envelope": self.envelope, "controller": self.controller}
        for section, name, source, value, hint in DERIVED:
            head, *below = section.split(".")
            wanted = value(self.vehicle)
            where = (section, name, source, hint)
            sections[head] = _derive(sections[head], below, where, wanted)
        for head, part in sections.items():
            object.__setattr__(self, head, part)
        _check_limits(self)


def _derive(part: Any, below: list[str], where: tuple[str, str, str, str], wanted: float) -> Any:
    """``part`` with the field ``where`` names set to the vehicle's value.

    Args:
        part: a section of the tree.
        below: the path from ``part`` down to the section that holds the field.
        where: (section, field, source, what to do instead), for the message.
        wanted: the source's value.

    Raises:
        ConfigError: the field holds neither its default nor the vehicle's value.
    """
    section, name, source, hint = where
    if below:
        inner = getattr(part, below[0])
        return replace(part, **{below[0]: _derive(inner, below[1:], where, wanted)})
    current = getattr(part, name)
    if math.isclose(current, wanted, rel_tol=1e-12, abs_tol=1e-12):
        return replace(part, **{name: wanted})
    default = {f.name: f.default for f in dataclasses.fields(part)}[name]
    if current != default:
        raise ConfigError(
            f"{section}.{name}: {current!r} disagrees with {source} ({wanted!r}); {hint}"
        )
    return replace(part, **{name: wanted})


def _check_limits(config: VlmCaseConfig) -> None:
    """Controllers may ask less of the vehicle than it can do, never more."""
    vehicle = config.vehicle
    limits: dict[str, MpcConfig | PurePursuitConfig | VlmMpcConfig] = {
        "controller.mpc": config.controller.mpc,
        "controller.pure_pursuit": config.controller.pure_pursuit,
        "controller.vlm_mpc": config.controller.vlm_mpc,
    }
    for section, part in limits.items():
        if part.accel_max_mps2 > vehicle.accel_max_mps2:
            raise ConfigError(
                f"{section}.accel_max_mps2: {part.accel_max_mps2} exceeds the vehicle's "
                f"accel_max_mps2 ({vehicle.accel_max_mps2})"
            )
        if -part.accel_min_mps2 > vehicle.brake_max_mps2:
            raise ConfigError(
                f"{section}.accel_min_mps2: {part.accel_min_mps2} brakes harder than the "
                f"vehicle's brake_max_mps2 ({vehicle.brake_max_mps2})"
            )
    for section, steer_max in (
        ("controller.mpc", config.controller.mpc.steer_max_rad),
        ("controller.pure_pursuit", config.controller.pure_pursuit.steer_max_rad),
    ):
        if steer_max > vehicle.steer_max_rad:
            raise ConfigError(
                f"{section}.steer_max_rad: {steer_max} exceeds the vehicle's steer_max_rad "
                f"({vehicle.steer_max_rad})"
            )
    if config.envelope.max_brake_mps2 > vehicle.brake_max_mps2:
        raise ConfigError(
            f"envelope.max_brake_mps2: {config.envelope.max_brake_mps2} exceeds the vehicle's "
            f"brake_max_mps2 ({vehicle.brake_max_mps2})"
        )


def load_config(path: Path | None = None) -> VlmCaseConfig:
    """Load a configuration file over the defaults (the defaults alone when ``path`` is None).

    Raises:
        ConfigError: the file cannot be read, is not YAML, or holds an unknown or duplicate
            key or a bad value (the message names it).
    """
    if path is None:
        return VlmCaseConfig()
    data = load_yaml_mapping(path)
    try:
        return from_mapping(VlmCaseConfig, data)
    except ConfigError as error:
        raise ConfigError(f"{shown_path(path)}: {error}") from None


_DUMPER = getattr(yaml, "CSafeDumper", yaml.SafeDumper)
"""libyaml's emitter where PyYAML has it: 2 instead of 10 ms a configuration, the same text
(checked on the configurations of the paper's 846 runs)."""


def dump_config(config: VlmCaseConfig) -> str:
    """The resolved configuration as YAML (what a run saves beside its results)."""
    return yaml.dump(to_plain(config), Dumper=_DUMPER, sort_keys=False)
