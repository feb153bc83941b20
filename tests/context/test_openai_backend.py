"""The ``openai`` backend against a local chat-completions server started by the test."""

from __future__ import annotations

import json
import threading
import time
from collections.abc import Callable, Iterator
from dataclasses import replace
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from typing import Any

import numpy as np
import pytest

pytest.importorskip("openai")

from vlm_case.config import VlmCaseConfig, dump_config
from vlm_case.context.backends import ContextRequest, validate_answer
from vlm_case.context.backends.config import OpenAIServerConfig, StructuredOutput
from vlm_case.context.backends.openai_server import OpenAIServerBackend, context_json_schema
from vlm_case.context.backends.registry import make_backend
from vlm_case.context.config import ContextConfig
from vlm_case.context.labels import SceneContext
from vlm_case.context.prompt import CONTEXT_PROMPT
from vlm_case.validation import ConfigError

GOOD = (
    '{"road_surface": "snow", "weather": "clear", "time_of_day": "night", '
    '"illumination_assistance": "strong"}'
)
TRUTH = SceneContext.from_labels("dry", "clear", "day", "none")

Reply = Callable[[dict[str, Any]], tuple[int, Any]]


class _Server:
    """A chat-completions endpoint answering with ``reply`` (status, message text or body)."""

    def __init__(self) -> None:
        self.requests: list[tuple[dict[str, str], dict[str, Any]]] = []
        self.reply: Reply = lambda _: (200, GOOD)
        owner = self

        class Handler(BaseHTTPRequestHandler):
            def do_POST(self) -> None:
                length = int(self.headers.get("Content-Length", "0"))
                body = json.loads(self.rfile.read(length))
                owner.requests.append(({k.lower(): v for k, v in self.headers.items()}, body))
                status, answer = owner.reply(body)
                if isinstance(answer, str):
                    answer = {
                        "id": "x",
                        "object": "chat.completion",
                        "created": 0,
                        "model": body["model"],
                        "choices": [
                            {
                                "index": 0,
                                "finish_reason": "stop",
                                "message": {"role": "assistant", "content": answer},
                            }
                        ],
                    }
                data = json.dumps(answer).encode()
                self.send_response(status)
                self.send_header("Content-Type", "application/json")
                self.send_header("Content-Length", str(len(data)))
                self.end_headers()
                self.wfile.write(data)

            def log_message(self, *args: object) -> None:
                del args

        self.http = ThreadingHTTPServer(("127.0.0.1", 0), Handler)
        self.url = f"http://127.0.0.1:{self.http.server_address[1]}/v1"
        threading.Thread(target=self.http.serve_forever, daemon=True).start()


@pytest.fixture
def server() -> Iterator[_Server]:
    started = _Server()
    yield started
    started.http.shutdown()
    started.http.server_close()


def _backend(server: _Server, **changes: Any) -> OpenAIServerBackend:
    settings = {
        "base_url": server.url,
        "model": "case-lora",
        "timeout_s": 2.0,
        "max_retries": 2,
        "retry_backoff_s": 0.01,
        "image_size": (64, 36),
        **changes,
    }
    return OpenAIServerBackend(OpenAIServerConfig(**settings))


def _request(frame_id: int = 1, image: object = None) -> ContextRequest:
    frame = np.full((36, 64, 3), 120, dtype=np.uint8) if image is None else image
    return ContextRequest(frame_id, 0.0, frame, TRUTH)  # type: ignore[arg-type]


def test_a_valid_answer_passes(server: _Server, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("OPENAI_API_KEY", "secret-key-123")
    answer = _backend(server).infer(_request())
    assert validate_answer(answer, _request()) == ""
    assert answer.context == SceneContext.from_labels("snow", "clear", "night", "strong")
    assert answer.raw == GOOD
    (headers, body) = server.requests[0]
    assert headers["authorization"] == "Bearer secret-key-123"
    assert body["model"] == "case-lora"
    content = body["messages"][0]["content"]
    assert content[0]["image_url"]["url"].startswith("data:image/jpeg;base64,")
    assert content[1]["text"] == CONTEXT_PROMPT
    assert body["temperature"] == 0.0
    schema = body["response_format"]["json_schema"]["schema"]
    assert schema == context_json_schema()
    assert schema["properties"]["road_surface"]["enum"] == ["dry", "wet", "snow"]


def test_ollama_is_asked_with_its_format_field(server: _Server) -> None:
    backend = _backend(server, structured_output=StructuredOutput.OLLAMA_FORMAT)
    assert backend.infer(_request()).context is not None
    body = server.requests[0][1]
    assert body["format"] == context_json_schema()
    assert "response_format" not in body
    _backend(server, structured_output=StructuredOutput.NONE).infer(_request())
    assert "format" not in server.requests[1][1]


@pytest.mark.parametrize(
    ("text", "kind"),
    [
        ("The road looks snowy to me.", "not_json"),
        ('{"road_surface": "snow", "weather": "clear"', "not_json"),
        (GOOD.replace('"snow"', '"ice"'), "unknown_label"),
        (GOOD[:-1] + ', "extra": 1}', "unknown_key"),
    ],
)
def test_a_bad_answer_is_rejected_with_its_text(server: _Server, text: str, kind: str) -> None:
    server.reply = lambda _: (200, text)
    answer = _backend(server).infer(_request())
    assert answer.context is None
    assert kind in answer.error
    assert answer.raw == text
    assert validate_answer(answer, _request()) != ""
    assert len(server.requests) == 1  # a bad answer is not asked again


def test_server_errors_are_retried_then_reported(server: _Server) -> None:
    statuses = iter([500, 503, 200])
    server.reply = lambda _: (
        (code := next(statuses)),
        GOOD if code == 200 else {"error": {"message": "busy"}},
    )
    answer = _backend(server).infer(_request())
    assert answer.context is not None
    assert len(server.requests) == 3
    server.requests.clear()
    server.reply = lambda _: (500, {"error": {"message": "down"}})
    failed = _backend(server, max_retries=1).infer(_request())
    assert failed.context is None
    assert "no answer after 2 tries" in failed.error
    assert len(server.requests) == 2


def test_a_client_error_is_not_retried(server: _Server) -> None:
    server.reply = lambda _: (404, {"error": {"message": "no such model"}})
    answer = _backend(server).infer(_request())
    assert answer.context is None
    assert "NotFoundError" in answer.error
    assert len(server.requests) == 1


def test_a_slow_server_times_out(server: _Server) -> None:
    def slow(_: dict[str, Any]) -> tuple[int, Any]:
        time.sleep(1.0)
        return 200, GOOD

    server.reply = slow
    start = time.perf_counter()
    answer = _backend(server, timeout_s=0.2, max_retries=1).infer(_request())
    assert answer.context is None
    assert "Timeout" in answer.error
    assert time.perf_counter() - start < 1.5


def test_a_wrong_image_is_refused_before_asking(server: _Server) -> None:
    backend = _backend(server)
    for image in (np.zeros((36, 64), dtype=np.uint8), np.zeros((36, 64, 3), dtype=np.float32)):
        answer = backend.infer(_request(image=image))
        assert answer.context is None
        assert "image" in answer.error
    assert server.requests == []


def test_the_key_never_reaches_the_configuration(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("OPENAI_API_KEY", "secret-key-123")
    default = VlmCaseConfig()
    config = replace(default, context=replace(default.context, backend="openai"))
    assert "secret-key-123" not in dump_config(config)
    assert isinstance(make_backend(config.context), OpenAIServerBackend)


@pytest.mark.parametrize(
    ("changes", "named"),
    [
        ({"base_url": "ftp://x"}, "base_url"),
        ({"model": ""}, "model"),
        ({"api_key_env": "MY KEY"}, "api_key_env"),
        ({"timeout_s": 0.0}, "timeout_s"),
        ({"max_retries": 50}, "max_retries"),
        ({"image_size": (8, 8)}, "image_size"),
    ],
)
def test_bad_settings_are_named(changes: dict[str, Any], named: str) -> None:
    with pytest.raises(ConfigError, match=named):
        OpenAIServerConfig(**changes)


def test_the_backend_is_known_to_the_configuration() -> None:
    assert ContextConfig(backend="openai").openai.latency_s == pytest.approx(1.24)


def test_a_run_drives_on_the_servers_answers(server: _Server, renderer: object) -> None:
    """``--context openai`` in the loop: the camera's frames go to the server, its answers
    pass the runner and the safeguard, and the run drives on them."""
    from vlm_case.episode.compose import run_episode
    from vlm_case.scenarios.catalogue import paper_scenario

    del renderer  # only to skip where no OpenGL context can be made
    scenario = paper_scenario("town03", "N1", 40.0)
    truth = json.dumps(scenario.context.to_json_dict())
    server.reply = lambda _: (200, truth)
    default = VlmCaseConfig()
    settings = OpenAIServerConfig(base_url=server.url, image_size=(320, 180), latency_s=1.0)
    config = replace(default, context=replace(default.context, backend="openai", openai=settings))
    result = run_episode(scenario, config=config, seed=0)
    assert result.outcome.value == "success", result.summary()
    accepted = [event for event in result.log["context_event"] if " accepted: " in event]
    # Every answer was accepted, but the last frame's, which may still be in flight at the end.
    assert len(server.requests) - 1 <= len(accepted) <= len(server.requests)
    assert len(accepted) >= 10
    assert result.log["context_in_force"][-1] == "/".join(scenario.context.to_json_dict().values())
    image = server.requests[0][1]["messages"][0]["content"][0]["image_url"]["url"]
    assert len(image) > 1000  # a real 320x180 frame, not a placeholder
