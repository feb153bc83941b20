"""The settings of the context backends that have any: the surrogate, the OpenAI-compatible
server and the in-process transformers model (``context.surrogate``, ``context.openai`` and
``context.transformers`` in the configuration tree)."""

from __future__ import annotations

import enum

from vlm_case.context.backends.http_json import Endpoint
from vlm_case.validation import ConfigError, count, flag, non_negative, positive, settings, within


class SurrogateErrorMode(enum.StrEnum):
    """Which label a surrogate's wrong reading takes."""

    UNIFORM = "uniform"  # one of the field's other labels, at random
    SNOW_AS_DRY = "snow_as_dry"  # a wrong surface is dry (snow or wet read as dry)
    FOG_AS_CLEAR = "fog_as_clear"  # a wrong weather is clear (fog or rain read as clear)


@settings
class SurrogateConfig:
    """A stand-in for a VLM: each field right with its measured accuracy, late as measured.

    The defaults are the paper's LoRA-tuned Qwen3-VL-8B on its test set (Table 1: 99.43,
    99.81, 100.00 and 99.05 % per field) and its closed-loop latency (Table C: 1.24-1.30 s
    mean; the test-set mean is 1.18 s). A wrong answer picks one of the field's other labels
    at random (the paper publishes accuracies, not confusion matrices), unless
    ``error_mode`` directs it at the error that matters for safety.

    Attributes:
        road_surface_accuracy, weather_accuracy, time_of_day_accuracy,
            illumination_accuracy: probability that each field is right.
        latency_mean_s, latency_std_s: the latency charged on the simulator clock (normal,
            floored at ``latency_min_s``).
        latency_min_s: the floor of the latency.
        confidence: the confidence each answer reports for each field.
        error_mode: ``uniform`` (the default), ``snow_as_dry`` (a wrong surface reading is
            ``dry`` where the truth is not; a dry road's errors stay uniform) or
            ``fog_as_clear`` (a wrong weather reading is ``clear`` where the truth is not).
    """

    road_surface_accuracy: float = within(0.9943, 0.0, 1.0)
    weather_accuracy: float = within(0.9981, 0.0, 1.0)
    time_of_day_accuracy: float = within(1.0, 0.0, 1.0)
    illumination_accuracy: float = within(0.9905, 0.0, 1.0)
    latency_mean_s: float = non_negative(1.24)
    latency_std_s: float = non_negative(0.1)
    latency_min_s: float = non_negative(0.2)
    confidence: float = within(0.9, 0.0, 1.0)
    error_mode: SurrogateErrorMode = SurrogateErrorMode.UNIFORM

    def __post_init__(self) -> None:
        mode: object = self.error_mode  # annotations are promises; check the value
        if not isinstance(mode, SurrogateErrorMode):
            known = ", ".join(member.value for member in SurrogateErrorMode)
            raise ConfigError(f"error_mode: {mode!r} is not one of {known}")


SURROGATE_ACCURACY_FIELDS: dict[str, str] = {
    "road_surface": "road_surface_accuracy",
    "weather": "weather_accuracy",
    "time_of_day": "time_of_day_accuracy",
    "illumination_assistance": "illumination_accuracy",
}
"""Each context field and the :class:`SurrogateConfig` attribute holding its accuracy."""


class StructuredOutput(enum.StrEnum):
    """How a server is asked to keep to the answer's JSON schema."""

    JSON_SCHEMA = "json_schema"  # response_format with the schema (vLLM, OpenAI)
    OLLAMA_FORMAT = "ollama_format"  # Ollama's format field
    NONE = "none"  # free text, checked by the parser alone


@settings
class OpenAIServerConfig:
    """The ``openai`` backend: a VLM behind an OpenAI-compatible chat-completions server.

    Attributes:
        base_url: the server's API root (vLLM's default ``http://127.0.0.1:8000/v1``),
            without credentials, query or fragment.
        model: the served model's name (a vLLM LoRA module's name selects the adapter).
        api_key_env: the environment variable holding the API key (the key itself is never
            in the configuration; without it "EMPTY" is sent, which vLLM accepts).
        timeout_s: one request's time limit.
        max_retries: retries after a timeout, connection error, rate limit or 5xx.
        retry_backoff_s: the first retry's wait, doubled for each later one.
        structured_output: how the schema is asked for.
        image_size: (width, height) of the frames sent; image tokens dominate a VLM's time.
        max_tokens: the answer's token cap.
        latency_s: the latency charged on the simulator clock (the paper's VLM: 1.24 s).
    """

    base_url: str = "http://127.0.0.1:8000/v1"
    model: str = "qwen3-vl-8b"
    api_key_env: str = "OPENAI_API_KEY"
    timeout_s: float = positive(10.0)
    max_retries: int = count(2, 0, 10)
    retry_backoff_s: float = non_negative(0.5)
    structured_output: StructuredOutput = StructuredOutput.JSON_SCHEMA
    image_size: tuple[int, int] = (1280, 720)
    max_tokens: int = count(96, 1, 4096)
    latency_s: float = non_negative(1.24)

    def __post_init__(self) -> None:
        if not isinstance(self.base_url, str):
            raise ConfigError("base_url: expected a URL string")
        try:
            Endpoint.of(self.base_url)
        except ValueError as bad:  # the message never repeats the URL: it may hold a key
            raise ConfigError(f"base_url: {bad}") from None
        if not self.model:
            raise ConfigError("model: must not be empty")
        if not self.api_key_env.replace("_", "").isalnum():
            raise ConfigError(f"api_key_env: {self.api_key_env!r} is not a variable name")
        width, height = self.image_size
        if not (16 <= width <= 4096 and 16 <= height <= 4096):
            raise ConfigError(f"image_size: expected 16..4096 pixels a side, got {self.image_size}")
        if not isinstance(self.structured_output, StructuredOutput):
            raise ConfigError(f"structured_output: {self.structured_output!r} is not known")


class Decoding(enum.StrEnum):
    """How the ``transformers`` backend gets an answer out of the model."""

    CONSTRAINED = (
        "constrained"  # the JSON around the values fixed, each value scored over its labels
    )
    FREE = "free"  # plain greedy generation, the text checked by the parser


_DTYPES = ("auto", "bfloat16", "float16", "float32")


@settings
class TransformersConfig:
    """The ``transformers`` backend: a Qwen3-VL checkpoint run in this process.

    Attributes:
        model: a local checkpoint folder or a hub id (the paper's base model by default).
        adapter: a LoRA adapter folder (PEFT) applied on top, or None for the base model.
        decoding: ``constrained`` (the default; always a valid answer, with per-field
            confidences from the label probabilities) or ``free`` (greedy generation).
        device: ``auto`` (the first CUDA GPU if there is one, else the CPU), ``cpu``,
            ``cuda`` or ``cuda:N``.
        dtype: the weights' type; ``auto`` is bfloat16 on a GPU that has it, float32 on the
            CPU.
        max_pixels: frames are scaled down (aspect kept, sides a multiple of the vision
            tower's patch times merge size) to at most this many pixels; image tokens
            dominate a VLM's latency (1280 x 720 is about 900 of them for Qwen3-VL).
        image_size: (width, height) of the frames the loop renders for the backend.
        max_new_tokens: the cap on a free answer's length.
        local_files_only: never reach a model hub (a hub id must then be in the local cache).
        latency_s: the latency charged on the simulator clock (the paper's tuned 8B: 1.18 s
            per frame); ``--realtime`` measures the real one.
    """

    model: str = "Qwen/Qwen3-VL-8B-Instruct"
    adapter: str | None = None
    decoding: Decoding = Decoding.CONSTRAINED
    device: str = "auto"
    dtype: str = "auto"
    max_pixels: int = count(1280 * 720, 32 * 32, 4096 * 4096)
    image_size: tuple[int, int] = (1280, 720)
    max_new_tokens: int = count(96, 8, 4096)
    local_files_only: bool = flag(False)
    latency_s: float = non_negative(1.18)

    def __post_init__(self) -> None:
        if not isinstance(self.model, str) or not self.model.strip():
            raise ConfigError("model: must be a checkpoint folder or a hub id")
        if self.adapter is not None and (not isinstance(self.adapter, str) or not self.adapter):
            raise ConfigError(f"adapter: expected a folder or null, got {self.adapter!r}")
        if not isinstance(self.decoding, Decoding):
            raise ConfigError(f"decoding: {self.decoding!r} is not one of constrained, free")
        device = self.device
        if not (
            device in ("auto", "cpu", "cuda")
            or (device.startswith("cuda:") and device[5:].isdigit())
        ):
            raise ConfigError(f"device: expected auto, cpu, cuda or cuda:N, got {device!r}")
        if self.dtype not in _DTYPES:
            raise ConfigError(f"dtype: expected one of {', '.join(_DTYPES)}, got {self.dtype!r}")
        width, height = self.image_size
        if not (16 <= width <= 4096 and 16 <= height <= 4096):
            raise ConfigError(f"image_size: expected 16..4096 pixels a side, got {self.image_size}")
