"""Physical constants and unit conversions, each defined once for every layer."""

GRAVITY_MPS2 = 9.81
"""g: the plant, the lead, the friction estimate and the envelope all use this value."""

KPH = 1.0 / 3.6
"""One km/h in m/s (``speed_kph * KPH`` is in m/s)."""
