"""Strict parser of a model's raw answer into a validated :class:`SceneContext`.

What is accepted: one JSON object with exactly the four context keys, each holding an allowed
label, optionally wrapped in a Markdown code fence (```` ```json ... ``` ```` or
```` ``` ... ``` ````) and surrounded by whitespace, which is what real VLMs emit around a
correct answer. Everything else (prose around the object, a second object, a missing, extra
or duplicated key, a label in another case or spelling, a non-string value) is rejected with a
:class:`ContextParseError` whose ``kind`` says what was wrong. The parser never raises any
other exception, whatever text it is given.
"""

from __future__ import annotations

import enum
import json
import re
from typing import Any

from vlm_case.context.labels import FIELD_TYPES, SceneContext

MAX_ANSWER_CHARS = 4096
"""Answers longer than this are rejected before any parsing (a correct answer is ~120)."""

_FENCE = re.compile(r"\A```(?:json|JSON)?[ \t]*\n?(?P<body>.*?)\n?[ \t]*```\Z", re.DOTALL)


class ParseErrorKind(enum.StrEnum):
    """Why an answer was rejected."""

    NOT_TEXT = "not_text"
    TOO_LONG = "too_long"
    EMPTY = "empty"
    NOT_JSON = "not_json"
    EXTRA_TEXT = "extra_text"
    NOT_OBJECT = "not_object"
    DUPLICATE_KEY = "duplicate_key"
    MISSING_KEY = "missing_key"
    UNKNOWN_KEY = "unknown_key"
    NOT_A_STRING = "not_a_string"
    UNKNOWN_LABEL = "unknown_label"


class ContextParseError(ValueError):
    """A model answer is not a valid scene context; ``kind`` classifies the problem."""

    def __init__(self, kind: ParseErrorKind, message: str) -> None:
        super().__init__(message)
        self.kind = kind


class _DuplicateKeyError(Exception):
    def __init__(self, key: str) -> None:
        super().__init__(key)
        self.key = key


def _reject_duplicates(pairs: list[tuple[str, Any]]) -> dict[str, Any]:
    result: dict[str, Any] = {}
    for key, value in pairs:
        if key in result:
            raise _DuplicateKeyError(key)
        result[key] = value
    return result


def _reject_constant(name: str) -> Any:
    raise ValueError(f"non-standard JSON constant {name}")


def parse_context(answer: object) -> SceneContext:
    """Parse a model's raw answer into a :class:`SceneContext`.

    Args:
        answer: the model's raw text output.

    Returns:
        The validated context.

    Raises:
        ContextParseError: the answer is not exactly one valid context object.
    """
    try:
        return _parse(answer)
    except ContextParseError:
        raise
    except Exception as error:  # the contract: no other exception type ever escapes
        raise ContextParseError(
            ParseErrorKind.NOT_JSON, f"answer could not be parsed ({type(error).__name__})"
        ) from None


def _parse(answer: object) -> SceneContext:
    # 1. Only text is parsed, and only text of plausible length.
    if not isinstance(answer, str):
        raise ContextParseError(
            ParseErrorKind.NOT_TEXT, f"expected the model's text, got {type(answer).__name__}"
        )
    if len(answer) > MAX_ANSWER_CHARS:
        raise ContextParseError(
            ParseErrorKind.TOO_LONG,
            f"answer is {len(answer)} characters, more than the {MAX_ANSWER_CHARS} allowed",
        )
    # 2. Strip surrounding whitespace and at most one Markdown code fence.
    body = answer.strip()
    fenced = _FENCE.match(body)
    if fenced is not None:
        body = fenced.group("body").strip()
    if not body:
        raise ContextParseError(ParseErrorKind.EMPTY, "answer is empty")
    # 3. The remaining text must be exactly one JSON value ...
    data = _decode_single_json_value(body)
    # 4. ... which is an object with exactly the four keys, each an allowed label.
    if not isinstance(data, dict):
        raise ContextParseError(
            ParseErrorKind.NOT_OBJECT, f"expected a JSON object, got a JSON {_json_kind(data)}"
        )
    return _context_from_object(data)


def _decode_single_json_value(body: str) -> Any:
    decoder = json.JSONDecoder(
        object_pairs_hook=_reject_duplicates, parse_constant=_reject_constant
    )
    try:
        data, end = decoder.raw_decode(body)
    except _DuplicateKeyError as error:
        raise ContextParseError(
            ParseErrorKind.DUPLICATE_KEY, f"key {error.key!r} appears more than once"
        ) from None
    except json.JSONDecodeError as error:
        if error.pos == 0 and "{" in body:
            raise ContextParseError(
                ParseErrorKind.EXTRA_TEXT, "text before the JSON object is not allowed"
            ) from None
        raise ContextParseError(
            ParseErrorKind.NOT_JSON,
            f"answer is not valid JSON: {error.msg} at position {error.pos}",
        ) from None
    except ValueError as error:
        raise ContextParseError(
            ParseErrorKind.NOT_JSON, f"answer is not valid JSON: {error}"
        ) from None
    except RecursionError:
        raise ContextParseError(ParseErrorKind.NOT_JSON, "answer nests too deeply") from None
    if body[end:].strip():
        raise ContextParseError(
            ParseErrorKind.EXTRA_TEXT, "text after the JSON object is not allowed"
        )
    return data


def _context_from_object(data: dict[str, Any]) -> SceneContext:
    missing = [name for name in FIELD_TYPES if name not in data]
    if missing:
        raise ContextParseError(ParseErrorKind.MISSING_KEY, f"missing key(s): {', '.join(missing)}")
    unknown = sorted(key for key in data if key not in FIELD_TYPES)
    if unknown:
        shown = ", ".join(repr(key[:40]) for key in unknown[:5])
        raise ContextParseError(ParseErrorKind.UNKNOWN_KEY, f"unexpected key(s): {shown}")
    labels: dict[str, str] = {}
    for name, kind in FIELD_TYPES.items():
        value = data[name]
        if not isinstance(value, str):
            raise ContextParseError(
                ParseErrorKind.NOT_A_STRING,
                f"{name}: expected a label string, got a JSON {_json_kind(value)}",
            )
        allowed = [member.value for member in kind]
        if value not in allowed:
            raise ContextParseError(
                ParseErrorKind.UNKNOWN_LABEL,
                f"{name}: {value[:40]!r} is not one of {', '.join(allowed)}",
            )
        labels[name] = value
    return SceneContext.from_labels(**labels)


def _json_kind(value: object) -> str:
    if isinstance(value, bool):
        return "boolean"
    if value is None:
        return "null"
    if isinstance(value, int | float):
        return "number"
    if isinstance(value, str):
        return "string"
    if isinstance(value, list):
        return "array"
    return "object"
