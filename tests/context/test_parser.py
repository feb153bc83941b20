"""The strict answer parser: what real VLMs emit around a correct answer, and nothing else."""

from __future__ import annotations

import itertools
import json

import pytest
from hypothesis import given
from hypothesis import strategies as st

from vlm_case.context import (
    FIELD_TYPES,
    ContextParseError,
    IlluminationAssistance,
    ParseErrorKind,
    RoadSurface,
    SceneContext,
    TimeOfDay,
    Weather,
    parse_context,
)

GOOD = {
    "road_surface": "wet",
    "weather": "heavy_rain",
    "time_of_day": "night",
    "illumination_assistance": "partial",
}
EXPECTED = SceneContext(
    RoadSurface.WET, Weather.HEAVY_RAIN, TimeOfDay.NIGHT, IlluminationAssistance.PARTIAL
)
TEXT = json.dumps(GOOD)


@pytest.mark.parametrize(
    "answer",
    [
        TEXT,
        f"  \n{TEXT}\n\n",
        f"```json\n{TEXT}\n```",
        f"```JSON\n{TEXT}\n```",
        f"```\n{TEXT}\n```",
        f"\n```json\n{TEXT}\n```\n",
        f"```json {TEXT}```",
        json.dumps(GOOD, indent=2),
        json.dumps(dict(reversed(list(GOOD.items())))),
    ],
    ids=[
        "plain",
        "whitespace",
        "json-fence",
        "JSON-fence",
        "bare-fence",
        "fence-with-newlines",
        "inline-fence",
        "pretty",
        "reordered",
    ],
)
def test_accepts_a_correct_answer_in_the_wrappers_vlms_use(answer: str) -> None:
    assert parse_context(answer) == EXPECTED


def test_round_trips_every_context() -> None:
    for labels in itertools.product(*(list(kind) for kind in FIELD_TYPES.values())):
        context = SceneContext(*labels)  # type: ignore[arg-type]
        assert parse_context(json.dumps(context.to_json_dict())) == context


def _with(**changes: object) -> str:
    data: dict[str, object] = dict(GOOD)
    for key, value in changes.items():
        if value is None:
            data.pop(key)
        else:
            data[key] = value
    return json.dumps(data)


@pytest.mark.parametrize(
    ("answer", "kind", "fragment"),
    [
        ("", ParseErrorKind.EMPTY, "empty"),
        ("   \n", ParseErrorKind.EMPTY, "empty"),
        ("```json\n```", ParseErrorKind.EMPTY, "empty"),
        ("The road is wet.", ParseErrorKind.NOT_JSON, "not valid JSON"),
        (f"Sure! Here is the answer: {TEXT}", ParseErrorKind.EXTRA_TEXT, "before"),
        (f"{TEXT} I hope this helps.", ParseErrorKind.EXTRA_TEXT, "after"),
        (f"{TEXT}\n{TEXT}", ParseErrorKind.EXTRA_TEXT, "after"),
        (f"```json\n{TEXT}\n``` Done.", ParseErrorKind.EXTRA_TEXT, "not allowed"),
        (TEXT[:-1], ParseErrorKind.NOT_JSON, "not valid JSON"),
        ("[1, 2]", ParseErrorKind.NOT_OBJECT, "array"),
        ('"wet"', ParseErrorKind.NOT_OBJECT, "string"),
        ("null", ParseErrorKind.NOT_OBJECT, "null"),
        (_with(weather=None), ParseErrorKind.MISSING_KEY, "weather"),
        (_with(confidence="high"), ParseErrorKind.UNKNOWN_KEY, "confidence"),
        (TEXT[:-1] + ', "weather": "clear"}', ParseErrorKind.DUPLICATE_KEY, "weather"),
        (_with(road_surface="Dry"), ParseErrorKind.UNKNOWN_LABEL, "road_surface"),
        (_with(road_surface="icy"), ParseErrorKind.UNKNOWN_LABEL, "dry, wet, snow"),
        (_with(weather="heavy rain"), ParseErrorKind.UNKNOWN_LABEL, "weather"),
        (_with(illumination_assistance=" strong"), ParseErrorKind.UNKNOWN_LABEL, "illumination"),
        (_with(time_of_day=1), ParseErrorKind.NOT_A_STRING, "number"),
        (_with(time_of_day=["night"]), ParseErrorKind.NOT_A_STRING, "array"),
        (_with(time_of_day=None)[:-1] + ', "time_of_day": NaN}', ParseErrorKind.NOT_JSON, "NaN"),
        ("{" * 5000, ParseErrorKind.TOO_LONG, "more than"),
        ("[" * 3000, ParseErrorKind.NOT_JSON, "nests too deeply"),
    ],
)
def test_rejects_everything_else_saying_why(
    answer: str, kind: ParseErrorKind, fragment: str
) -> None:
    with pytest.raises(ContextParseError, match=fragment) as caught:
        parse_context(answer)
    assert caught.value.kind is kind


@pytest.mark.parametrize("answer", [None, b'{"road_surface": "dry"}', 42, GOOD])
def test_rejects_non_text(answer: object) -> None:
    with pytest.raises(ContextParseError) as caught:
        parse_context(answer)
    assert caught.value.kind is ParseErrorKind.NOT_TEXT


def test_parse_error_is_a_value_error() -> None:
    assert issubclass(ContextParseError, ValueError)


def _parse_or_error(answer: object) -> SceneContext | ContextParseError:
    """The parser's answer, or the error it raised (any other exception propagates)."""
    try:
        return parse_context(answer)
    except ContextParseError as error:
        return error


@given(st.one_of(st.text(max_size=300), st.text(alphabet='{}[]":, \n`json', max_size=200)))
def test_fuzz_arbitrary_text_never_crashes(text: str) -> None:
    result = _parse_or_error(text)
    if isinstance(result, ContextParseError):
        assert isinstance(result.kind, ParseErrorKind)
        assert str(result)
    else:
        assert isinstance(result, SceneContext)


json_values = st.recursive(
    st.none() | st.booleans() | st.floats(allow_nan=False) | st.integers() | st.text(max_size=20),
    lambda children: (
        st.lists(children, max_size=4) | st.dictionaries(st.text(max_size=25), children, max_size=5)
    ),
    max_leaves=12,
)
near_miss_objects = st.fixed_dictionaries(
    {
        name: st.one_of(
            st.sampled_from([m.value for m in kind]), st.sampled_from(["", "DRY", "fog", "1"])
        )
        for name, kind in FIELD_TYPES.items()
    },
    optional={"extra": json_values},
)


@given(st.one_of(json_values, near_miss_objects), st.sampled_from(["", " ", "```json\n", "x"]))
def test_fuzz_json_like_answers_are_either_valid_or_rejected(value: object, prefix: str) -> None:
    context = _parse_or_error(prefix + json.dumps(value))
    if isinstance(context, ContextParseError):
        return
    # Anything accepted must be exactly a valid context object, possibly fenced.
    assert prefix in ("", " ")
    assert isinstance(value, dict)
    assert set(value) == set(FIELD_TYPES)
    assert context.to_json_dict() == value
