"""theta = [mu, o_f], the envelope's two parameters, and the nominal values (paper Eq. 3).

The envelope is parametrised by theta alone; where theta comes from (the context's mapping
Phi, a frozen nominal value, the friction estimate) is for the layers above to decide.
"""

from __future__ import annotations

from dataclasses import dataclass

from vlm_case.validation import require_in_range


@dataclass(frozen=True, slots=True)
class EnvelopeParameters:
    """theta = [mu, o_f]: what the vehicle can do and what it can know (paper Eq. 3).

    Attributes:
        friction_coeff: tyre-road friction coefficient mu, in (0, 1].
        observability: forward observability o_f, in [0, 1] (1 = ideal perception).
    """

    friction_coeff: float
    observability: float

    def __post_init__(self) -> None:
        require_in_range("friction_coeff", self.friction_coeff, 0.0, 1.0, low_inclusive=False)
        require_in_range("observability", self.observability, 0.0, 1.0)


NOMINAL_PARAMETERS = EnvelopeParameters(friction_coeff=0.8, observability=1.0)
"""Good conditions (dry, clear day): the values the Fixed-Envelope baseline freezes."""
