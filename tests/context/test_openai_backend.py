"""The ``openai`` backend against a local chat-completions server started by the test."""

from __future__ import annotations

import json
import threading
import time
from collections.abc import Callable, Iterator
from dataclasses import replace
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path
from typing import Any

import numpy as np
import pytest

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
Writer = Callable[[BaseHTTPRequestHandler], None]
"""A reply that writes the whole response itself (a hostile server's)."""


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
                if callable(answer):
                    answer(self)
                    return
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
    assert "HTTP 404 (Not Found): no such model" in answer.error
    assert len(server.requests) == 1


def test_a_slow_server_times_out(server: _Server) -> None:
    def slow(_: dict[str, Any]) -> tuple[int, Any]:
        time.sleep(1.0)
        return 200, GOOD

    server.reply = slow
    start = time.perf_counter()
    answer = _backend(server, timeout_s=0.2, max_retries=1).infer(_request())
    assert answer.context is None
    assert "longer than 0.2 s" in answer.error or "within 0.2 s" in answer.error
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
        ({"base_url": "http://user:KEY@host/v1"}, "base_url: holds credentials"),
        ({"base_url": "http://host/v1?api_key=KEY"}, "base_url: must not carry a query"),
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


# A hostile server: it echoes the key, sends too much, drips, or points elsewhere.

KEY = "sk-hostile-0123456789abcdef"


def _error_body(message: str) -> dict[str, Any]:
    return {"error": {"message": message}}


@pytest.mark.parametrize(
    "reply",
    [
        (200, f"the key you sent is {KEY}"),  # a rejected answer, quoted in the log
        (401, _error_body(f"invalid api key {KEY}")),  # an API error, quoted in the log
        (500, _error_body(f"{KEY} is over its quota")),  # retried, then reported
    ],
    ids=["answer", "401", "500"],
)
def test_a_server_that_echoes_the_key_never_gets_it_kept(
    server: _Server, monkeypatch: pytest.MonkeyPatch, reply: tuple[int, Any]
) -> None:
    monkeypatch.setenv("OPENAI_API_KEY", KEY)
    server.reply = lambda _: reply
    answer = _backend(server, max_retries=1).infer(_request())
    assert answer.context is None
    kept = answer.raw + answer.error
    assert KEY not in kept
    assert "[redacted]" in kept
    assert server.requests[0][0]["authorization"] == f"Bearer {KEY}"  # it was sent, all the same


def test_no_file_of_a_run_holds_the_key_a_server_echoes(
    server: _Server,
    monkeypatch: pytest.MonkeyPatch,
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    renderer: object,
) -> None:
    from vlm_case.cli.main import main

    del renderer  # the openai backend reads camera frames
    monkeypatch.setenv("OPENAI_API_KEY", KEY)
    replies = iter([(200, f"my key: {KEY}"), (401, _error_body(f"bad key {KEY}"))] * 100)
    server.reply = lambda _: next(replies)
    settings = tmp_path / "cfg.yaml"
    settings.write_text(
        "context:\n  openai:\n"
        f"    base_url: {server.url}\n    image_size: [320, 180]\n    max_retries: 0\n"
    )
    out = tmp_path / "run"
    argv = ["--config", str(settings), "run", "--town", "town03", "--scenario", "N1"]
    argv += ["--speed-kph", "40", "--context", "openai", "--out", str(out)]
    code = main(argv)
    printed = capsys.readouterr()
    assert code == 0, printed.err
    assert len(server.requests) >= 5
    files = [path for path in out.rglob("*") if path.is_file()]
    assert {path.name for path in files} >= {"log.parquet", "summary.json", "config.yaml"}
    for path in files:
        assert KEY.encode() not in path.read_bytes(), path.name
    assert KEY not in printed.out + printed.err
    import pyarrow.parquet as pq

    events = " ".join(str(e) for e in pq.read_table(out / "log.parquet")["context_event"])
    assert "[redacted]" in events  # the rejections are still reported, without the key


def test_credentials_in_the_server_url_are_refused_and_never_printed(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from vlm_case.cli.main import main

    for url in (f"http://user:{KEY}@127.0.0.1:9/v1", f"http://127.0.0.1:9/v1?api_key={KEY}"):
        settings = tmp_path / "cfg.yaml"
        settings.write_text(f"context:\n  openai:\n    base_url: '{url}'\n")
        code = main(["--config", str(settings), "config"])
        printed = capsys.readouterr()
        assert code == 2
        assert "context.openai.base_url" in printed.err or "base_url" in printed.err
        assert KEY not in printed.out + printed.err
        assert len(printed.err.strip().splitlines()) == 1


def _headers_then_drip(handler: BaseHTTPRequestHandler) -> None:
    """Send the status line, then the rest one byte every 50 ms: each read is quick, so
    only a bound on the whole call ends it."""
    body = json.dumps({"choices": [{"message": {"content": GOOD}}]}).encode()
    rest = b"Content-Length: %d\r\n\r\n" % len(body) + body
    try:
        handler.wfile.write(b"HTTP/1.1 200 OK\r\n")
        handler.wfile.flush()
        for byte in rest:
            time.sleep(0.05)
            handler.wfile.write(bytes([byte]))
            handler.wfile.flush()
    except OSError:
        pass  # the client hung up, as it should


def _fifty_megabytes(declared: bool) -> Writer:
    def write(handler: BaseHTTPRequestHandler) -> None:
        handler.send_response(200)
        if declared:
            handler.send_header("Content-Length", str(50 << 20))
        handler.send_header("Connection", "close")
        handler.end_headers()
        chunk = b"x" * (1 << 16)
        try:
            for _ in range(50 << 4):
                handler.wfile.write(chunk)
        except OSError:
            pass

    return write


def test_a_server_that_drips_is_cut_off_at_the_timeout(server: _Server) -> None:
    server.reply = lambda _: (200, _headers_then_drip)
    start = time.perf_counter()
    answer = _backend(server, timeout_s=0.5, max_retries=1, retry_backoff_s=0.0).infer(_request())
    elapsed_s = time.perf_counter() - start
    assert answer.context is None
    assert "longer than 0.5 s" in answer.error
    assert elapsed_s < 2.0  # two tries of 0.5 s; the drip alone would take over 3 s each


@pytest.mark.parametrize("declared", [True, False], ids=["declared", "undeclared"])
def test_fifty_megabytes_of_answer_are_not_read(server: _Server, declared: bool) -> None:
    import tracemalloc

    server.reply = lambda _: (200, _fifty_megabytes(declared))
    tracemalloc.start()
    try:
        answer = _backend(server, max_retries=0).infer(_request())
        _, peak_bytes = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert answer.context is None
    assert "bytes" in answer.error
    assert "over" in answer.error or "more than" in answer.error
    assert peak_bytes < 16 << 20


def test_a_redirect_to_another_server_is_not_followed(server: _Server) -> None:
    elsewhere = _Server()
    try:
        elsewhere.reply = lambda _: (200, GOOD.replace('"snow"', '"dry"'))

        def redirect(handler: BaseHTTPRequestHandler) -> None:
            handler.send_response(307)
            handler.send_header("Location", f"{elsewhere.url}/chat/completions")
            handler.send_header("Content-Length", "0")
            handler.end_headers()

        server.reply = lambda _: (307, redirect)
        answer = _backend(server).infer(_request())
        assert answer.context is None
        assert "HTTP 307: redirected to http://127.0.0.1; not followed" in answer.error
        assert elsewhere.requests == []
        assert len(server.requests) == 1  # a redirect is not asked again
    finally:
        elsewhere.http.shutdown()
        elsewhere.http.server_close()


def test_closing_the_backend_ends_the_call_in_flight(server: _Server) -> None:
    def stall(_: dict[str, Any]) -> tuple[int, Any]:
        time.sleep(3.0)
        return 200, GOOD

    server.reply = stall
    backend = _backend(server, timeout_s=30.0, max_retries=2)
    threading.Timer(0.3, backend.close).start()
    start = time.perf_counter()
    answer = backend.infer(_request())
    assert answer.context is None
    assert time.perf_counter() - start < 1.5
    assert len(server.requests) == 1  # closed: no retry


def test_a_key_a_header_cannot_carry_is_refused_without_showing_it(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    from vlm_case.context.backends import BackendError

    monkeypatch.setenv("OPENAI_API_KEY", "sk-line\nbreak")
    with pytest.raises(BackendError, match=r"\$OPENAI_API_KEY holds characters") as refused:
        OpenAIServerBackend(OpenAIServerConfig())
    assert "sk-line" not in str(refused.value)
