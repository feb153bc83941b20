"""The ``openai`` backend: a VLM behind any OpenAI-compatible chat-completions server.

vLLM (``vllm serve Qwen/Qwen3-VL-8B-Instruct --enable-lora --lora-modules case=ADAPTER``),
Ollama (``qwen3-vl:8b``) or any other server speaking the protocol: the frame goes as a JPEG
data URL beside the prompt P, the answer is asked to follow the context's JSON schema where the
server supports structured output (``response_format`` with a JSON schema, as vLLM and OpenAI
do; Ollama's ``format``), and whatever comes back is still parsed by our strict parser, so an
answer that is prose, partial JSON or an unknown label is rejected, never used.

The API key comes from the environment variable ``config.api_key_env`` only: it is never in
the configuration, so never in a run's ``config.yaml`` or log. Requests time out after
``timeout_s`` and are retried ``max_retries`` times with exponential backoff on timeouts,
connection errors, rate limits and 5xx; an answer that fails to parse is not retried (the
next frame comes in 2 s) but reported with the raw text.
"""

from __future__ import annotations

import base64
import io
import os
import time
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


class OpenAIServerBackend:
    """Reads the context with a VLM served over the OpenAI chat-completions protocol.

    Args:
        config: server, model, timeouts, retries, structured output and image size.
        client: an ``openai.OpenAI`` client (built from ``config`` when None).
    """

    name = "openai"

    def __init__(self, config: OpenAIServerConfig, client: Any = None) -> None:
        self.config = config
        if client is None:
            try:
                import openai
            except ImportError:
                raise BackendError(
                    "the openai backend needs the OpenAI client: pip install 'vlm-case[openai]'"
                ) from None
            client = openai.OpenAI(
                base_url=config.base_url,
                api_key=os.environ.get(config.api_key_env) or "EMPTY",
                timeout=config.timeout_s,
                max_retries=0,  # retried here, with our backoff and our errors
            )
        self._client = client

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
            body["extra_body"] = {"format": schema}
        return body

    def infer(self, request: ContextRequest) -> BackendAnswer:
        """Ask the server about one frame; every failure is an answer with its error."""
        return answer_frame(request, self.image_size, self._reading)

    def _reading(self, image: Image) -> FrameReading:
        """The server's answer about a checked frame, parsed strictly (a server gives no
        per-field probabilities through this protocol)."""
        text, failure = self._ask(self.request_body(image))
        if text is None:
            return FrameReading(None, {}, error=failure)
        return reading_of_text(text)

    def _ask(self, body: dict[str, Any]) -> tuple[str | None, str]:
        """The answer's text, or None and why, after the retries."""
        import openai

        retryable = (
            openai.APITimeoutError,
            openai.APIConnectionError,
            openai.RateLimitError,
            openai.InternalServerError,
        )
        error = ""
        for attempt in range(self.config.max_retries + 1):
            if attempt:
                time.sleep(self.config.retry_backoff_s * 2 ** (attempt - 1))
            try:
                response = self._client.chat.completions.create(**body)
            except retryable as failure:
                error = f"{type(failure).__name__}: {failure}"
                continue
            except openai.APIError as failure:  # 4xx and the like: asking again won't help
                return None, f"{type(failure).__name__}: {failure}"
            try:
                content = response.choices[0].message.content
            except (AttributeError, IndexError, TypeError):
                return None, "the server's response holds no message"
            if not isinstance(content, str):
                return None, "the server's message has no text"
            return content, ""
        return None, f"no answer after {self.config.max_retries + 1} tries ({error})"
