"""The configuration tree: the documented defaults, YAML overrides, unknown keys rejected."""

from __future__ import annotations

import dataclasses
import math
import typing
from pathlib import Path
from typing import Any

import pytest
import yaml

from vlm_case.config import VlmCaseConfig, dump_config, load_config
from vlm_case.envelope import EnvelopeConfig
from vlm_case.validation import ConfigError
from vlm_case.vehicle.config import VehicleConfig


def test_defaults_are_the_spec_values() -> None:
    envelope = VlmCaseConfig().envelope
    assert (envelope.response_time_lon_s, envelope.response_accel_mps2) == (0.5, 1.5)
    assert (envelope.lead_max_brake_mps2, envelope.max_brake_mps2) == (6.0, 8.0)
    assert (envelope.margin_base_m, envelope.margin_headway_s, envelope.margin_exponent) == (
        5.0,
        1.5,
        0.5,
    )
    assert (envelope.standstill_gap_m, envelope.friction_margin) == (3.0, 0.85)
    assert envelope.response_time_lat_s == 0.3
    assert (envelope.wheelbase_m, envelope.vehicle_length_m, envelope.vehicle_width_m) == (
        2.875,
        4.7,
        1.9,
    )


def test_yaml_overrides_a_subset_and_keeps_the_rest(tmp_path: Path) -> None:
    path = tmp_path / "run.yaml"
    path.write_text("envelope:\n  friction_margin: 1.0\n  smoothing:\n    speed_mps: 0.5\n")
    config = load_config(path)
    assert config.envelope.friction_margin == 1.0
    assert config.envelope.smoothing.speed_mps == 0.5
    assert config.envelope.standstill_gap_m == 3.0
    assert config.mapping.friction.snow == 0.2


def test_dumped_configuration_loads_back_identically(tmp_path: Path) -> None:
    path = tmp_path / "resolved.yaml"
    path.write_text(dump_config(VlmCaseConfig()))
    assert load_config(path) == VlmCaseConfig()


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("envelope:\n  frition_margin: 0.9\n", r"envelope: unknown key\(s\) frition_margin"),
        ("envelop: {}\n", r"unknown key\(s\) envelop"),
        ("envelope:\n  friction_margin: 0.0\n", r"envelope\.friction_margin: must be in"),
        ("envelope:\n  standstill_gap_m: -1\n", r"envelope\.standstill_gap_m: must be >= 0"),
        ("envelope:\n  wheelbase_m: .nan\n", r"envelope\.wheelbase_m: must be finite"),
        ("envelope:\n  limit_braking_to_lead: 1\n", r"limit_braking_to_lead: expected true"),
        ("envelope:\n  smoothing:\n    trig: -0.1\n", r"envelope\.smoothing\.trig"),
        ("envelope: 3\n", r"envelope: expected a mapping"),
        ("- a\n- b\n", r"top level must be a mapping"),
        ("envelope: [\n", r"not valid YAML"),
    ],
)
def test_bad_files_are_rejected_naming_the_key(tmp_path: Path, text: str, message: str) -> None:
    path = tmp_path / "bad.yaml"
    path.write_text(text)
    with pytest.raises(ConfigError, match=message):
        load_config(path)


def test_missing_file_is_a_config_error(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="cannot read"):
        load_config(tmp_path / "absent.yaml")


def test_empty_file_means_defaults(tmp_path: Path) -> None:
    path = tmp_path / "empty.yaml"
    path.write_text("")
    assert load_config(path) == VlmCaseConfig()


def test_parameters_are_frozen() -> None:
    config = EnvelopeConfig()
    with pytest.raises(AttributeError):
        config.friction_margin = 1.0  # type: ignore[misc]
    assert yaml.safe_load(dump_config(VlmCaseConfig()))["envelope"]["friction_margin"] == 0.85


def test_the_vehicle_is_defined_once_and_derived_everywhere(tmp_path: Path) -> None:
    path = tmp_path / "van.yaml"
    path.write_text(
        "vehicle:\n  length_m: 5.2\n  width_m: 2.0\n  cg_to_front_axle_m: 1.5\n"
        "  accel_time_constant_s: 0.3\n"
    )
    config = load_config(path)
    wheelbase = 1.5 + 1.575
    assert config.envelope.vehicle_length_m == 5.2
    assert config.envelope.vehicle_width_m == 2.0
    assert config.envelope.wheelbase_m == pytest.approx(wheelbase)
    assert config.controller.pure_pursuit.wheelbase_m == pytest.approx(wheelbase)
    assert config.controller.vlm_mpc.steering.wheelbase_m == pytest.approx(wheelbase)
    assert config.controller.mpc.accel_lag_s == 0.3
    assert config.controller.vlm_mpc.accel_lag_s == 0.3
    # What is saved loads back to the same tree (the derived values agree with the vehicle).
    saved = tmp_path / "saved.yaml"
    saved.write_text(dump_config(config))
    assert load_config(saved) == config


@pytest.mark.parametrize(
    ("text", "message"),
    [
        (
            "envelope:\n  vehicle_width_m: 2.2\n",
            r"envelope\.vehicle_width_m: 2\.2 disagrees with the vehicle's width_m \(1\.9\)",
        ),
        (
            "controller:\n  mpc:\n    accel_lag_s: 0.1\n",
            r"controller\.mpc\.accel_lag_s: 0\.1 disagrees with the vehicle's",
        ),
        (
            "controller:\n  mpc:\n    accel_max_mps2: 5.0\n",
            r"controller\.mpc\.accel_max_mps2: 5\.0 exceeds the vehicle's accel_max_mps2",
        ),
        (
            "vehicle:\n  steer_max_rad: 0.4\n",
            r"controller\.mpc\.steer_max_rad: 0\.5 exceeds the vehicle's steer_max_rad",
        ),
        (
            "controller:\n  pure_pursuit:\n    accel_min_mps2: -12.0\n",
            r"controller\.pure_pursuit\.accel_min_mps2: -12\.0 brakes harder than the vehicle",
        ),
        ("controller:\n  name: cruise-control\n", r"controller\.name: unknown controller"),
        ("controller:\n  mpc:\n    solver: qrqp\n", r"controller\.mpc\.solver: 'qrqp' is not"),
        ("episode: {}\n", r"unknown key\(s\) episode"),
    ],
)
def test_disagreeing_or_impossible_sections_are_rejected(
    tmp_path: Path, text: str, message: str
) -> None:
    path = tmp_path / "bad.yaml"
    path.write_text(text)
    with pytest.raises(ConfigError, match=message):
        load_config(path)


def test_a_tree_built_in_python_derives_the_same_way() -> None:
    config = VlmCaseConfig(vehicle=VehicleConfig(width_m=2.1))
    assert config.envelope.vehicle_width_m == 2.1
    with pytest.raises(ConfigError, match=r"envelope\.vehicle_width_m"):
        VlmCaseConfig(envelope=EnvelopeConfig(vehicle_width_m=2.0))


def test_lists_become_validated_tuples() -> None:
    from vlm_case.sim.friction import FrictionProfile
    from vlm_case.validation import from_mapping

    profile = from_mapping(FrictionProfile, {"starts_m": [0, 400.0], "values": [0.8, 0.2]})
    assert profile == FrictionProfile((0.0, 400.0), (0.8, 0.2))
    assert profile.at(450.0) == 0.2
    with pytest.raises(ConfigError, match=r"values\[1\]: expected a number"):
        from_mapping(FrictionProfile, {"starts_m": [0, 400], "values": [0.8, "ice"]})
    with pytest.raises(ConfigError, match="starts_m: expected a list"):
        from_mapping(FrictionProfile, {"starts_m": 0.0, "values": [0.8]})


def _leaf_fields() -> list[tuple[str, type, Any]]:
    """(path, section class, field) for every number or flag of the tree."""
    found: list[tuple[str, type, Any]] = []
    seen: set[type] = set()

    def walk(cls: type, path: str) -> None:
        if cls in seen:
            return
        seen.add(cls)
        hints = typing.get_type_hints(cls)
        for item in dataclasses.fields(cls):
            kind = hints[item.name]
            if dataclasses.is_dataclass(kind):
                walk(typing.cast(type, kind), f"{path}{item.name}.")
            elif kind in (float, int, bool):
                found.append((f"{path}{item.name}", cls, item))

    walk(VlmCaseConfig, "")
    return found


def test_every_number_and_flag_of_the_tree_declares_its_check() -> None:
    unchecked = [path for path, _, item in _leaf_fields() if "check" not in item.metadata]
    assert unchecked == []


@pytest.mark.parametrize(
    ("section", "item"),
    [(section, item) for _, section, item in _leaf_fields()],
    ids=[path for path, _, _ in _leaf_fields()],
)
def test_every_number_and_flag_rejects_an_absurd_value_naming_itself(
    section: type, item: Any
) -> None:
    bad: object = "yes" if item.type in (bool, "bool") else math.nan
    with pytest.raises(ConfigError, match=item.name):
        section(**{item.name: bad})
