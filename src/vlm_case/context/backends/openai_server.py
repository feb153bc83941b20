"""The ``openai`` backend: a VLM behind any OpenAI-compatible chat-completions server.

vLLM (``vllm serve Qwen/Qwen3-VL-8B-Instruct --enable-lora --lora-modules case=ADAPTER``),
Ollama (``qwen3-vl:8b``) or any other server speaking the protocol: the frame goes as a JPEG
data URL beside the prompt P, the answer is asked to follow the context's JSON schema where the
server supports structured output (``response_format`` with a JSON schema, as vLLM and OpenAI
do; Ollama's ``format``), and whatever comes back is still parsed by our strict parser, so an
answer that is prose, partial JSON or an unknown label is rejected, never used.

The API key comes from the environment variable ``config.api_key_env`` only: it is never in
the configuration, so never in a run's ``config.yaml``, and a ``base_url`` holding
credentials, a query or a fragment is refused. Whatever the server sends back is redacted of
the key before it is kept (a hostile or careless server may echo it in an answer or an
error), so the key is in no log either. Each try is bounded by :mod:`.http_json` (the whole
call within ``timeout_s``, at most 1 MiB read, redirects not followed) and retried
``max_retries`` times with exponential backoff on timeouts, lost connections, 429 and 5xx; an
answer that fails to parse is not retried (the next frame comes in 2 s) but reported with the
raw text.
"""

from __future__ import annotations

import base64
import io
import os
import threading
from typing import Any

import numpy as np

from vlm_case.context.backends.base import (
    BackendAnswer,
    BackendError,
    ContextRequest,
    FrameReading,
    Image,
    answer_frame,
    reading_of_text,
)
from vlm_case.context.backends.config import OpenAIServerConfig, StructuredOutput
from vlm_case.context.backends.http_json import Endpoint, HttpError, post_json
from vlm_case.context.labels import FIELD_TYPES
from vlm_case.context.prompt import CONTEXT_PROMPT


def context_json_schema() -> dict[str, Any]:
    """The JSON schema of an answer: the four fields, each one of its labels, nothing else."""
    return {
        "type": "object",
        "properties": {
            name: {"type": "string", "enum": [member.value for member in kind]}
            for name, kind in FIELD_TYPES.items()
        },
        "required": list(FIELD_TYPES),
        "additionalProperties": False,
    }


def jpeg_data_url(image: np.ndarray, quality: int = 90) -> str:
    """A frame as a ``data:image/jpeg;base64,...`` URL."""
    from PIL import Image

    buffer = io.BytesIO()
    Image.fromarray(image, mode="RGB").save(buffer, format="JPEG", quality=quality)
    return "data:image/jpeg;base64," + base64.b64encode(buffer.getvalue()).decode("ascii")


REDACTED = "[redacted]"
"""What stands in a kept text where the API key was."""


def redact(text: str, secrets: tuple[str, ...]) -> str:
    """``text`` with every occurrence of each non-empty secret replaced by :data:`REDACTED`."""
    for secret in secrets:
        if secret:
            text = text.replace(secret, REDACTED)
    return text


class OpenAIServerBackend:
    """Reads the context with a VLM served over the OpenAI chat-completions protocol.

    Args:
        config: server, model, timeouts, retries, structured output and image size.
    """

    name = "openai"

    def __init__(self, config: OpenAIServerConfig) -> None:
        self.config = config
        self._endpoint = Endpoint.of(config.base_url)
        self._key = os.environ.get(config.api_key_env, "")
        if not all(" " < character <= "~" for character in self._key):
            raise BackendError(
                f"the API key in ${config.api_key_env} holds characters an HTTP header cannot "
                "carry (spaces, line breaks or non-ASCII)"
            )
        self._headers = {"Authorization": f"Bearer {self._key or 'EMPTY'}"}
        self._closed = threading.Event()

    def close(self) -> None:
        """End the call in flight, if any, and refuse further ones (the run is over)."""
        self._closed.set()

    @property
    def image_size(self) -> tuple[int, int]:
        """The frames it sends (width, height)."""
        return self.config.image_size

    def simulated_latency_s(self, rng: np.random.Generator) -> float:
        """The latency charged on the simulator clock: the configured one (a remote model's
        wall time is not deterministic; ``--realtime`` measures the real one)."""
        del rng
        return self.config.latency_s

    def request_body(self, image: np.ndarray) -> dict[str, Any]:
        """The chat-completions request for one frame (without the client's own fields)."""
        body: dict[str, Any] = {
            "model": self.config.model,
            "messages": [
                {
                    "role": "user",
                    "content": [
                        {"type": "image_url", "image_url": {"url": jpeg_data_url(image)}},
                        {"type": "text", "text": CONTEXT_PROMPT},
                    ],
                }
            ],
            "temperature": 0.0,
            "max_tokens": self.config.max_tokens,
        }
        schema = context_json_schema()
        if self.config.structured_output is StructuredOutput.JSON_SCHEMA:
            body["response_format"] = {
                "type": "json_schema",
                "json_schema": {"name": "scene_context", "schema": schema, "strict": True},
            }
        elif self.config.structured_output is StructuredOutput.OLLAMA_FORMAT:
            body["format"] = schema
        return body

    def infer(self, request: ContextRequest) -> BackendAnswer:
        """Ask the server about one frame; every failure is an answer with its error."""
        return answer_frame(request, self.image_size, self._reading)

    def _reading(self, image: Image) -> FrameReading:
        """The server's answer about a checked frame, parsed strictly (a server gives no
        per-field probabilities through this protocol), with the key redacted from all of it."""
        text, failure = self._ask(self.request_body(image))
        secrets = (self._key,)
        if text is None:
            return FrameReading(None, {}, error=redact(failure, secrets))
        reading = reading_of_text(text)
        return FrameReading(
            reading.context,
            reading.confidence,
            redact(reading.raw, secrets),
            redact(reading.error, secrets),
        )

    def _ask(self, body: dict[str, Any]) -> tuple[str | None, str]:
        """The answer's text, or None and why, after the retries."""
        error = ""
        for attempt in range(self.config.max_retries + 1):
            if attempt and self._closed.wait(self.config.retry_backoff_s * 2 ** (attempt - 1)):
                break
            if self._closed.is_set():
                break
            try:
                response = post_json(
                    self._endpoint,
                    "/chat/completions",
                    body,
                    self._headers,
                    self.config.timeout_s,
                    abort=self._closed,
                )
            except HttpError as failure:
                error = str(failure)
                if failure.retryable:
                    continue
                return None, error  # a 4xx, a redirect, a bad body: asking again won't help
            return _message_text(response)
        if self._closed.is_set():
            return None, "the backend was closed (the run ended)"
        return None, f"no answer after {self.config.max_retries + 1} tries ({error})"


def _message_text(response: Any) -> tuple[str | None, str]:
    """The first choice's message text of a chat completion, or None and why."""
    try:
        content = response["choices"][0]["message"]["content"]
    except (KeyError, IndexError, TypeError):
        return None, "the server's response holds no message"
    if not isinstance(content, str):
        return None, "the server's message has no text"
    return content, ""
