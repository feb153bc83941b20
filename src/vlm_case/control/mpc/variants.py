"""The MPC family as configurations of one problem: which envelope, which theta."""

from __future__ import annotations

from vlm_case.control.mpc.config import VARIANTS, MpcConfig
from vlm_case.control.mpc.controller import MpcController
from vlm_case.envelope.config import EnvelopeConfig
from vlm_case.validation import InvalidInputError

__all__ = ["VARIANTS", "make_mpc"]


def make_mpc(
    name: str, config: MpcConfig | None = None, envelope: EnvelopeConfig | None = None
) -> MpcController:
    """A variant of the MPC by name (see :data:`VARIANTS`) over the shared settings."""
    try:
        flags = VARIANTS[name]
    except KeyError:
        raise InvalidInputError(
            f"unknown MPC variant {name!r}; known: {', '.join(VARIANTS)}"
        ) from None
    return MpcController(name, config if config is not None else MpcConfig(), flags, envelope)
