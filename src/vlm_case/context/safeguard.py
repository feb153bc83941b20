"""The safeguard between a perception model's answers and the envelope.

The paper's raw live VLM output failed 8 of 18 snow lead-braking runs; its reported
controller carried a safeguard it did not publish. This one is explicit, and every decision
it takes is reported:

1. Before the first answer, the most conservative context is in force; the first validated
   answer replaces it (unless ``confirm_first_answer``: then it is relaxed from like any
   other reading).
2. The context is read in two groups, each relaxing on its own: the surface (which sets mu)
   and the visibility fields, weather, time of day and illumination (which set o_f).
3. Tighten at once: a group reading that gives a smaller (or equal) parameter than the one
   in force applies with the answer that brings it.
4. Relax only after confirmation: a reading that gives a larger parameter applies once
   ``relax_confirmations`` answers in a row agree on it (each with at least
   ``relax_min_confidence`` in that group's fields); any other answer resets the count.

Disabled, every answer applies as it is (the raw behaviour, for comparison). Staleness (a
context too old gives way to the conservative one) is the runner's rule, in force either way.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass, replace

from vlm_case.context.config import MappingConfig, SafeguardConfig
from vlm_case.context.labels import ALL_CONTEXTS, SceneContext
from vlm_case.context.mapping import friction_coeff, observability


class Group(enum.StrEnum):
    """The field groups that relax independently."""

    SURFACE = "surface"
    VISIBILITY = "visibility"


GROUP_FIELDS: dict[Group, tuple[str, ...]] = {
    Group.SURFACE: ("road_surface",),
    Group.VISIBILITY: ("weather", "time_of_day", "illumination_assistance"),
}


def most_conservative_context(mapping: MappingConfig) -> SceneContext:
    """The context with the smallest mu and, among those, the smallest o_f."""
    return min(ALL_CONTEXTS, key=lambda c: (friction_coeff(c, mapping), observability(c, mapping)))


def _group_value(context: SceneContext, group: Group, mapping: MappingConfig) -> float:
    """The envelope parameter a group's reading sets (mu or o_f)."""
    if group is Group.SURFACE:
        return friction_coeff(context, mapping)
    return observability(context, mapping)


def _with_group(base: SceneContext, source: SceneContext, group: Group) -> SceneContext:
    return replace(base, **{name: getattr(source, name) for name in GROUP_FIELDS[group]})


@dataclass(frozen=True, slots=True)
class SafeguardDecision:
    """What the safeguard did with one answer.

    Attributes:
        context: the context in force after the answer.
        applied: the groups the answer changed (tightened or relaxed).
        held: the groups whose relaxation awaits confirmation, with the count so far.
    """

    context: SceneContext
    applied: tuple[Group, ...]
    held: tuple[tuple[Group, int], ...]

    def describe(self) -> str:
        """One line for the log."""
        parts = [f"{group} applied" for group in self.applied]
        parts += [f"{group} held ({count} of confirmation)" for group, count in self.held]
        return "; ".join(parts) or "no change"


class Safeguard:
    """Turns validated answers into the context in force (see module docstring).

    Args:
        config: the safeguard's settings.
        mapping: Phi, to order readings by the parameters they set.
    """

    def __init__(self, config: SafeguardConfig, mapping: MappingConfig) -> None:
        self.config = config
        self._mapping = mapping
        self.conservative = most_conservative_context(mapping)
        self.reset()
        self._started = False  # no answer yet: the conservative context is a placeholder

    def reset(self) -> None:
        """Back to the conservative context, no pending confirmations (a stale context).

        Relaxing from it takes confirmation, as from any reading.
        """
        self.context = self.conservative
        self._candidates: dict[Group, tuple[SceneContext, int]] = {}
        self._started = True

    def accept(self, answer: SceneContext, confidence: dict[str, float]) -> SafeguardDecision:
        """Take one validated answer; the context in force after it."""
        first = not self._started
        self._started = True
        if not self.config.enabled or (first and not self.config.confirm_first_answer):
            self.context = answer
            return SafeguardDecision(answer, tuple(Group), ())
        applied: list[Group] = []
        held: list[tuple[Group, int]] = []
        context = self.context
        for group in Group:
            proposed = _with_group(context, answer, group)
            if proposed == context:
                self._candidates.pop(group, None)
                continue
            now = _group_value(context, group, self._mapping)
            then = _group_value(proposed, group, self._mapping)
            if then <= now:  # tighten (or an equally strict reading): at once
                context = proposed
                applied.append(group)
                self._candidates.pop(group, None)
                continue
            sure = all(
                confidence.get(name, 1.0) >= self.config.relax_min_confidence
                for name in GROUP_FIELDS[group]
            )
            reading = _with_group(self.conservative, answer, group)
            previous, count = self._candidates.get(group, (reading, 0))
            count = count + 1 if sure and previous == reading else (1 if sure else 0)
            if count >= self.config.relax_confirmations:
                context = proposed
                applied.append(group)
                self._candidates.pop(group, None)
            else:
                self._candidates[group] = (reading, count)
                held.append((group, count))
        self.context = context
        return SafeguardDecision(context, tuple(applied), tuple(held))
