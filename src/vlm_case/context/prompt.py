"""The instruction prompt P that asks a vision-language model for the scene context.

The prompt has the five parts the paper's Section 3.2 describes, each written for this
project: a role, label definitions grounded in what a camera sees, a decision order, tie-break
rules for ambiguous scenes, and a strict output schema. The parts are kept separate so that a
study can vary one of them; :data:`CONTEXT_PROMPT` is their concatenation.
"""

from __future__ import annotations

from dataclasses import dataclass

from vlm_case.context.labels import FIELD_TYPES


@dataclass(frozen=True, slots=True)
class ContextPrompt:
    """The five parts of the context-classification prompt."""

    role: str
    label_definitions: str
    decision_order: str
    tie_breaks: str
    output_schema: str

    @property
    def text(self) -> str:
        """The full prompt, parts separated by blank lines."""
        return "\n\n".join(
            (
                self.role,
                self.label_definitions,
                self.decision_order,
                self.tie_breaks,
                self.output_schema,
            )
        )


_ROLE = (
    "You look at one image from the forward-facing camera of a car and classify the driving "
    "conditions it shows. You are a visual classifier, not a driver: report only what the "
    "image shows, one label for each of four fields."
)

_LABEL_DEFINITIONS = """Label definitions (judge from visible evidence only):
road_surface
  dry: pavement has its normal matte grey tone; lane markings are crisp; no sheen, no puddles.
  wet: pavement is darker than usual and glossy; lights, sky or vehicles are mirrored in it;
       spray or puddles may be visible; no white cover.
  snow: snow, slush or ice covers part or all of the pavement (white or grey-white patches,
       tyre ruts, markings partly hidden).
weather
  clear: the far field is sharp; no falling precipitation is visible.
  heavy_rain: rain streaks or drops on the lens, a dimmed and washed-out scene, spray.
  dense_fog: contrast fades with distance; distant objects turn into a uniform grey-white veil.
time_of_day
  day: the sky and scene are lit by daylight (including overcast daylight).
  night: the sky is dark; the scene is lit only by artificial light.
illumination_assistance
  none: no artificial light helps forward perception; only the car's low beams, if anything.
  partial: some artificial light helps (scattered or dim streetlights, lit stretches
       alternating with dark ones).
  strong: the road ahead is well lit (continuous streetlight pools or high beams reaching far)."""

_DECISION_ORDER = """Decide in this order:
1. road_surface, from the pavement itself in the lower half of the image.
2. weather, from the atmosphere and any precipitation between the camera and the horizon.
3. time_of_day, from the ambient light and the sky.
4. illumination_assistance, from the artificial light that reaches the road ahead."""

_TIE_BREAKS = """Tie-break rules:
- A wet road without visible falling rain is weather clear.
- If rain and fog both seem present, choose the one that limits the view more.
- Dusk with a still-bright sky is day; a dark sky is night.
- In daylight, illumination_assistance is none.
- If unsure between two surface labels, choose the one with less grip (snow over wet over dry)."""


def _output_schema() -> str:
    lines = ["Output: exactly one JSON object with these four keys and nothing else:"]
    for name, kind in FIELD_TYPES.items():
        labels = " | ".join(f'"{member.value}"' for member in kind)
        lines.append(f'  "{name}": {labels}')
    lines.append("No explanation, no markdown, no extra keys, no text before or after the object.")
    lines.append(
        'Example: {"road_surface": "wet", "weather": "heavy_rain", '
        '"time_of_day": "night", "illumination_assistance": "partial"}'
    )
    return "\n".join(lines)


DEFAULT_PROMPT = ContextPrompt(
    role=_ROLE,
    label_definitions=_LABEL_DEFINITIONS,
    decision_order=_DECISION_ORDER,
    tie_breaks=_TIE_BREAKS,
    output_schema=_output_schema(),
)
"""The project's context-classification prompt, part by part."""

CONTEXT_PROMPT: str = DEFAULT_PROMPT.text
"""The project's context-classification prompt P as one string."""
