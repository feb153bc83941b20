"""The typed configuration tree of vlm-case, loaded from YAML and validated on load.

One frozen dataclass per stage; a YAML file overrides any subset of the defaults and an
unknown key anywhere is an error. Later stages (control, sim, experiments) add their
sections here.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import yaml

from vlm_case.context.mapping import MappingConfig
from vlm_case.envelope.params import EnvelopeConfig
from vlm_case.loop.settings import EpisodeConfig
from vlm_case.sim.vehicle_params import VehicleParameters
from vlm_case.validation import from_mapping, load_yaml_mapping, to_plain


@dataclass(frozen=True, slots=True)
class VlmCaseConfig:
    """Every parameter of a vlm-case run.

    Attributes:
        mapping: the context-to-parameter tables of Phi (SPEC §2).
        envelope: the safety-envelope parameters (SPEC §3).
        vehicle: the ego plant (SPEC §5).
        episode: the closed-loop settings (SPEC §5).
    """

    mapping: MappingConfig = field(default_factory=MappingConfig)
    envelope: EnvelopeConfig = field(default_factory=EnvelopeConfig)
    vehicle: VehicleParameters = field(default_factory=VehicleParameters)
    episode: EpisodeConfig = field(default_factory=EpisodeConfig)


def load_config(path: Path | None = None) -> VlmCaseConfig:
    """Load a configuration file over the defaults (the defaults alone when ``path`` is None).

    Raises:
        ConfigError: the file cannot be read, is not YAML, or holds an unknown key or a bad
            value (the message names it).
    """
    if path is None:
        return VlmCaseConfig()
    return from_mapping(VlmCaseConfig, load_yaml_mapping(path))


def dump_config(config: VlmCaseConfig) -> str:
    """The resolved configuration as YAML (what a run saves beside its results)."""
    return yaml.safe_dump(to_plain(config), sort_keys=False)
