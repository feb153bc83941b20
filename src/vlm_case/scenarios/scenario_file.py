"""User-defined scenarios in YAML, validated on load.

A file holds a list under ``scenarios``; each entry describes one scenario::

    scenarios:
      - id: town04-dry-then-snow           # unique; letters, digits, - _ .
        route: town04                      # a shipped town, or {csv: FILE}, or
                                           # {xodr: FILE, lanes: "76:3,723:3", length_m: 800}
        condition: N1                      # a paper condition: the truth and the camera's look
        conditions: {preset: C3, fog_density: 30}   # or/and the camera's weather and lights;
                                           # the truth is then what they show
        target_speed_kph: 90
        lead: {profile: brake_to_stop, speed_kph: 70, brake_model: ideal}  # optional
        surfaces: [{from_m: 400, surface: snow}]   # optional: dry until 400 m, then snow
                                           # ({.., friction: 0.15}: that stretch's true
                                           # friction, e.g. black ice that looks dry)

Paths are relative to the YAML file. ``lead`` takes every field of
:class:`~vlm_case.sim.lead.LeadSpec` (``speed_kph`` in place of ``speed_mps``). Any
unknown key, missing field or bad value is a :class:`ConfigError` naming the file and the
field (``FILE: scenarios[2].lead.speed_kph: must be > 0``).
"""

from __future__ import annotations

import re
from dataclasses import replace
from pathlib import Path
from typing import Any

from vlm_case.constants import KPH
from vlm_case.context.labels import RoadSurface
from vlm_case.scenarios.catalogue import RouteSpec, ScenarioSpec, SurfaceChange
from vlm_case.scenarios.paper import CONDITIONS, get_condition
from vlm_case.sim.camera.weather import CLEAR_NOON, PRESETS, CarlaConditions, labels_for
from vlm_case.sim.lead import LeadProfile, LeadSpec
from vlm_case.sim.route import TOWNS, RouteError, route_csv_text
from vlm_case.sim.scenario import ScenarioGroup
from vlm_case.user_files import load_yaml_mapping, read_text_file
from vlm_case.validation import ConfigError, brief, from_mapping, require_finite

ID_PATTERN = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.-]{0,79}$")
ENTRY_KEYS = frozenset(
    {"id", "route", "condition", "conditions", "target_speed_kph", "lead", "surfaces"}
)


def load_scenarios(path: Path) -> list[ScenarioSpec]:
    """The scenarios of a YAML file (see module docstring).

    Raises:
        ConfigError: the file is unreadable or not YAML, or an entry is invalid (the message
            names the file and the field).
    """
    data = load_yaml_mapping(path)
    unknown = sorted(str(key) for key in data if key != "scenarios")
    if unknown:
        raise ConfigError(f"{path}: unknown key(s) {', '.join(unknown)}; allowed: scenarios")
    entries = data.get("scenarios")
    if not isinstance(entries, list) or not entries:
        raise ConfigError(f"{path}: scenarios: expected a non-empty list of scenarios")
    specs: list[ScenarioSpec] = []
    seen: set[str] = set()
    for index, entry in enumerate(entries):
        where = f"scenarios[{index}]"
        try:
            spec = _entry(entry, path.parent, where)
        except ConfigError as error:
            raise ConfigError(f"{path}: {error}") from None
        if spec.scenario_id in seen:
            raise ConfigError(f"{path}: {where}.id: {spec.scenario_id!r} is used twice")
        seen.add(spec.scenario_id)
        specs.append(spec)
    return specs


def _entry(entry: Any, base: Path, where: str) -> ScenarioSpec:
    if not isinstance(entry, dict):
        raise ConfigError(f"{where}: expected a mapping, got {type(entry).__name__}")
    unknown = sorted(str(key) for key in entry if key not in ENTRY_KEYS)
    if unknown:
        raise ConfigError(
            f"{where}: unknown key(s) {', '.join(unknown)}; "
            f"allowed: {', '.join(sorted(ENTRY_KEYS))}"
        )
    for key in ("id", "route", "target_speed_kph"):
        if key not in entry:
            raise ConfigError(f"{where}.{key}: missing")
    scenario_id = entry["id"]
    if not isinstance(scenario_id, str) or not ID_PATTERN.match(scenario_id):
        raise ConfigError(
            f"{where}.id: {brief(scenario_id)} must be 1-80 letters, digits, '-', '_' or '.'"
        )
    target_kph = _positive(entry["target_speed_kph"], f"{where}.target_speed_kph")
    condition_id, context, conditions = _look(entry, where)
    lead = None if entry.get("lead") is None else _lead(entry["lead"], f"{where}.lead")
    if lead is None:
        group = ScenarioGroup.NO_LEAD
    elif lead.profile is LeadProfile.BRAKE_TO_STOP:
        group = ScenarioGroup.LEAD_BRAKING
    else:
        group = ScenarioGroup.CONSTANT_LEAD
    return ScenarioSpec(
        scenario_id=scenario_id,
        group=group,
        condition_id=condition_id,
        route=_route(entry["route"], base, f"{where}.route"),
        context=context,
        conditions=conditions,
        target_speed_mps=target_kph * KPH,
        lead=lead,
        surfaces=_surfaces(entry.get("surfaces"), f"{where}.surfaces"),
        swept_speed_kph=target_kph if lead is None else lead.speed_mps / KPH,
    )


def _positive(value: Any, where: str) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ConfigError(f"{where}: expected a number, got {brief(value)}")
    speed = require_finite(where, value)
    if not speed > 0.0:
        raise ConfigError(f"{where}: must be > 0, got {brief(value)}")
    return speed


def _look(entry: dict[str, Any], where: str) -> tuple[str, Any, Any]:
    """(condition id, true context, camera conditions) from ``condition``/``conditions``."""
    condition_id = entry.get("condition")
    raw_conditions = entry.get("conditions")
    if condition_id is None and raw_conditions is None:
        raise ConfigError(f"{where}: give a condition ({', '.join(CONDITIONS)}) or conditions")
    if condition_id is not None:
        if not isinstance(condition_id, str) or condition_id.upper() not in CONDITIONS:
            raise ConfigError(
                f"{where}.condition: {brief(condition_id)} is not one of {', '.join(CONDITIONS)}"
            )
        condition = get_condition(condition_id)
        if raw_conditions is None:
            return condition.condition_id, condition.context, condition.look
    if not isinstance(raw_conditions, dict):
        raise ConfigError(f"{where}.conditions: expected a mapping")
    values = dict(raw_conditions)
    if condition_id is not None:
        values.setdefault("preset", condition_id.upper())
    try:
        conditions = conditions_from_mapping(values)
    except ConfigError as error:
        raise ConfigError(f"{where}.conditions.{error}") from None
    return "custom", labels_for(conditions), conditions


def _lead(value: Any, where: str) -> LeadSpec:
    if not isinstance(value, dict):
        raise ConfigError(f"{where}: expected a mapping")
    values = dict(value)
    if "speed_mps" in values:
        raise ConfigError(f"{where}.speed_mps: give speed_kph")
    if "speed_kph" not in values:
        raise ConfigError(f"{where}.speed_kph: missing")
    values["speed_mps"] = _positive(values.pop("speed_kph"), f"{where}.speed_kph") * KPH
    try:
        return from_mapping(LeadSpec, values, path=where)
    except ValueError as error:
        text = str(error)
        raise ConfigError(text if text.startswith(where) else f"{where}.{text}") from None


def _route(value: Any, base: Path, where: str) -> RouteSpec:
    if isinstance(value, str):
        if value.lower() not in TOWNS:
            raise ConfigError(f"{where}: {brief(value)} is not a shipped town ({', '.join(TOWNS)})")
        return RouteSpec(value.lower())
    if not isinstance(value, dict):
        raise ConfigError(f"{where}: expected a town name or a mapping with csv or xodr")
    kinds = [key for key in ("csv", "xodr") if key in value]
    allowed = {"csv"} if kinds == ["csv"] else {"xodr", "lanes", "length_m"}
    unknown = sorted(str(key) for key in value if key not in allowed)
    if len(kinds) != 1 or unknown:
        raise ConfigError(
            f"{where}: give either csv: FILE, or xodr: FILE with lanes and length_m"
            + (f" (unknown: {', '.join(unknown)})" if unknown else "")
        )
    file = base / str(value[kinds[0]])
    name = file.stem
    try:
        if kinds == ["csv"]:
            return RouteSpec(name, read_text_file(file, "route file", RouteError))
        return RouteSpec(name, _xodr_csv(file, value, where))
    except RouteError as error:
        raise ConfigError(f"{where}: {error}") from None


def _xodr_csv(file: Path, value: dict[str, Any], where: str) -> str:
    from vlm_case.sim.opendrive import opendrive_samples, parse_lane_sequence

    lanes_text = value.get("lanes")
    if not isinstance(lanes_text, str):
        raise ConfigError(f"{where}.lanes: expected ROAD:LANE pairs, e.g. '76:3,723:3'")
    try:
        lanes = parse_lane_sequence(lanes_text)
    except ValueError as error:
        raise ConfigError(f"{where}.lanes: {error}") from None
    length = _positive(value.get("length_m"), f"{where}.length_m")
    text = read_text_file(file, "OpenDRIVE file", RouteError)
    return route_csv_text(opendrive_samples(text, file.stem, lanes, length))


def _surfaces(value: Any, where: str) -> tuple[SurfaceChange, ...]:
    if value is None:
        return ()
    if not isinstance(value, list):
        raise ConfigError(f"{where}: expected a list of {{from_m, surface[, friction]}}")
    changes: list[SurfaceChange] = []
    for index, item in enumerate(value):
        at = f"{where}[{index}]"
        if not isinstance(item, dict) or not {"from_m", "surface"} <= set(item) <= {
            "from_m",
            "surface",
            "friction",
        }:
            raise ConfigError(f"{at}: expected from_m, surface and optionally friction")
        try:
            surface = RoadSurface(item["surface"])
        except ValueError:
            raise ConfigError(
                f"{at}.surface: {brief(item['surface'])} is not one of dry, wet, snow"
            ) from None
        from_m = item["from_m"]
        if isinstance(from_m, bool) or not isinstance(from_m, int | float):
            raise ConfigError(f"{at}.from_m: expected a number, got {brief(from_m)}")
        friction = item.get("friction")
        if friction is not None and (
            isinstance(friction, bool) or not isinstance(friction, int | float)
        ):
            raise ConfigError(f"{at}.friction: expected a number, got {brief(friction)}")
        start_m = require_finite(f"{at}.from_m", from_m)
        value_mu = None if friction is None else require_finite(f"{at}.friction", friction)
        try:
            change = SurfaceChange(start_m, surface, value_mu)
        except ConfigError as error:
            raise ConfigError(f"{at}.{error}") from None
        changes.append(change)
    starts = [change.from_m for change in changes]
    if starts != sorted(starts) or len(set(starts)) != len(starts):
        raise ConfigError(f"{where}: from_m must strictly increase")
    return tuple(changes)


def conditions_from_mapping(data: dict[str, Any]) -> CarlaConditions:
    """Camera conditions from a mapping: an optional ``preset`` (a name of CARLA's
    :data:`~vlm_case.sim.camera.weather.PRESETS` or one of the paper's condition ids)
    overridden by any :class:`~vlm_case.sim.camera.weather.CarlaConditions` fields."""
    values = dict(data)
    base = CLEAR_NOON
    if "preset" in values:
        name = str(values.pop("preset"))
        known = {**PRESETS, **{c.condition_id: c.look for c in CONDITIONS.values()}}
        if name not in known:
            raise ConfigError(f"preset: {brief(name)} is not one of {', '.join(known)}")
        base = known[name]
    overrides = from_mapping(CarlaConditions, values)  # strict: names, types and ranges
    return replace(base, **{key: getattr(overrides, key) for key in values})
