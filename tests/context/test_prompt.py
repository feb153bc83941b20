"""The instruction prompt P: its five parts and the schema it asks for."""

from __future__ import annotations

from vlm_case.context import CONTEXT_PROMPT, DEFAULT_PROMPT, FIELD_TYPES, parse_context


def test_prompt_has_the_five_parts_in_order() -> None:
    parts = [
        DEFAULT_PROMPT.role,
        DEFAULT_PROMPT.label_definitions,
        DEFAULT_PROMPT.decision_order,
        DEFAULT_PROMPT.tie_breaks,
        DEFAULT_PROMPT.output_schema,
    ]
    positions = [CONTEXT_PROMPT.index(part) for part in parts]
    assert positions == sorted(positions)
    assert all(part.strip() for part in parts)


def test_prompt_names_every_field_and_label() -> None:
    for name, kind in FIELD_TYPES.items():
        assert name in DEFAULT_PROMPT.output_schema
        assert name in DEFAULT_PROMPT.label_definitions
        for member in kind:
            assert f'"{member.value}"' in DEFAULT_PROMPT.output_schema
            assert f"{member.value}:" in DEFAULT_PROMPT.label_definitions


def test_prompt_tie_breaks_include_the_papers_rules() -> None:
    text = DEFAULT_PROMPT.tie_breaks
    assert "wet road without visible falling rain is weather clear" in text
    assert "In daylight, illumination_assistance is none" in text


def test_prompt_example_answer_parses() -> None:
    example = DEFAULT_PROMPT.output_schema.split("Example: ", 1)[1].strip()
    assert parse_context(example).to_json_dict()["weather"] == "heavy_rain"
