"""The MPC family as configurations of one problem (SPEC §4): which envelope, which theta."""

from __future__ import annotations

from dataclasses import dataclass, replace

from vlm_case.control.mpc.config import MpcConfig
from vlm_case.control.mpc.controller import MpcController
from vlm_case.envelope.params import EnvelopeConfig
from vlm_case.validation import InvalidInputError


@dataclass(frozen=True, slots=True)
class VariantFlags:
    """What makes a variant: whether it has the envelope, and which parameters it adapts."""

    use_envelope: bool
    adapt_friction: bool
    adapt_visibility: bool


VARIANTS: dict[str, VariantFlags] = {
    # The proposed controller: the envelope with the context's mu and o_f.
    "case-mpc": VariantFlags(use_envelope=True, adapt_friction=True, adapt_visibility=True),
    # No envelope; cornering penalty and spacing at nominal mu = 0.8, o_f = 1.
    "base-mpc": VariantFlags(use_envelope=False, adapt_friction=False, adapt_visibility=False),
    # The full envelope frozen at mu = 0.8, o_f = 1.
    "fixed-envelope-mpc": VariantFlags(
        use_envelope=True, adapt_friction=False, adapt_visibility=False
    ),
    # Ablations: adapt one parameter, freeze the other at nominal.
    "friction-only-mpc": VariantFlags(
        use_envelope=True, adapt_friction=True, adapt_visibility=False
    ),
    "visibility-only-mpc": VariantFlags(
        use_envelope=True, adapt_friction=False, adapt_visibility=True
    ),
}
"""Variant name -> the flags that make it."""


def make_mpc(
    name: str, config: MpcConfig | None = None, envelope: EnvelopeConfig | None = None
) -> MpcController:
    """A variant of the MPC by name, over a base configuration (its flags are overridden)."""
    try:
        flags = VARIANTS[name]
    except KeyError:
        raise InvalidInputError(
            f"unknown MPC variant {name!r}; known: {', '.join(VARIANTS)}"
        ) from None
    configured = replace(
        (config if config is not None else MpcConfig()),
        use_envelope=flags.use_envelope,
        adapt_friction=flags.adapt_friction,
        adapt_visibility=flags.adapt_visibility,
    )
    return MpcController(name, configured, envelope)
