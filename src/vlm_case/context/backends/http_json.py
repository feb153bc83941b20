"""One bounded JSON POST over HTTP(S), for the ``openai`` backend.

A server is treated as hostile until its answer is validated, so one call here is bounded in
every way a server could stretch it:

- **time**: the whole call (connecting, sending, the status line, the headers and the body)
  ends ``timeout_s`` after it began; a server that drips its answer a byte at a time is cut
  off by a watchdog that shuts the socket down, not only by the per-read timeout it defeats;
- **memory**: at most ``max_bytes`` of body are read (a declared length above it is refused
  before reading);
- **where**: redirects are never followed (a 3xx is a failure naming where it pointed), so an
  answer can only come from the configured origin;
- **connections**: each call opens and closes its own, so nothing outlives the call.

Only the standard library is used: no client library sits between the cap and the socket.
"""

from __future__ import annotations

import contextlib
import http.client
import json
import socket
import ssl
import threading
import time
import urllib.parse
from dataclasses import dataclass
from typing import Any

MAX_ANSWER_BYTES = 1 << 20
"""The most body read from a server (a chat completion for this prompt is about 1 kB)."""


class HttpError(Exception):
    """A call that gave no usable reply.

    Attributes:
        kind: ``timeout``, ``connection``, ``status`` (the server answered an error or a
            redirect), ``too_large`` or ``not_json``.
        status: the HTTP status, where one came back (0 otherwise).
        retryable: whether asking again could help (timeouts, lost connections, 429, 5xx).
    """

    def __init__(self, kind: str, message: str, status: int = 0) -> None:
        super().__init__(message)
        self.kind = kind
        self.status = status

    @property
    def retryable(self) -> bool:
        return self.kind in ("timeout", "connection") or self.status == 429 or self.status >= 500


@dataclass(frozen=True, slots=True)
class Endpoint:
    """Where requests go: scheme, host, port and path of a URL without credentials."""

    scheme: str
    host: str
    port: int | None
    path: str

    @classmethod
    def of(cls, url: str) -> Endpoint:
        """The endpoint of an ``http(s)://`` URL.

        Raises:
            ValueError: not http(s), no host, or credentials, a query or a fragment in it
                (the message never repeats the URL, which could hold a secret).
        """
        try:
            parts = urllib.parse.urlsplit(url)
            port = parts.port
        except ValueError:
            raise ValueError("not a valid URL") from None
        if parts.scheme not in ("http", "https"):
            raise ValueError("expected an http:// or https:// URL")
        if parts.username is not None or parts.password is not None:
            raise ValueError(
                "holds credentials (user:password@host); give the key in the environment "
                "variable named by api_key_env instead"
            )
        if parts.query or parts.fragment:
            raise ValueError("must not carry a query string or fragment (they can hold keys)")
        if not parts.hostname:
            raise ValueError("names no host")
        return cls(parts.scheme, parts.hostname, port, parts.path.rstrip("/"))


def _connection(endpoint: Endpoint, timeout_s: float) -> http.client.HTTPConnection:
    if endpoint.scheme == "https":
        return http.client.HTTPSConnection(
            endpoint.host, endpoint.port, timeout=timeout_s, context=ssl.create_default_context()
        )
    return http.client.HTTPConnection(endpoint.host, endpoint.port, timeout=timeout_s)


class _Watchdog:
    """Shuts a connection's socket down once its time is up or the caller aborts (a shutdown
    wakes a read blocked on the socket, which a per-read timeout would not end)."""

    def __init__(
        self, connection: http.client.HTTPConnection, after_s: float, abort: threading.Event
    ) -> None:
        self.fired = False
        self._connection = connection
        self._deadline_s = time.monotonic() + after_s
        self._abort = abort
        self._done = threading.Event()
        self._thread = threading.Thread(target=self._watch, daemon=True, name="http-watchdog")

    def __enter__(self) -> _Watchdog:
        self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self._done.set()

    def _watch(self) -> None:
        while not self._done.wait(_WATCH_PERIOD_S):
            if self._abort.is_set() or time.monotonic() >= self._deadline_s:
                self.fired = True
                sock = self._connection.sock
                if sock is not None:
                    with contextlib.suppress(OSError):  # already closed
                        sock.shutdown(socket.SHUT_RDWR)
                return


_WATCH_PERIOD_S = 0.02


def _error_message(data: bytes) -> str:
    """The server's own error message, if its body is the usual ``{"error": {...}}``."""
    try:
        value = json.loads(data)
    except (ValueError, RecursionError):
        return ""
    error = value.get("error") if isinstance(value, dict) else None
    message = error.get("message") if isinstance(error, dict) else error
    return message[:200] if isinstance(message, str) else ""


def post_json(
    endpoint: Endpoint,
    route: str,
    body: dict[str, Any],
    headers: dict[str, str],
    timeout_s: float,
    max_bytes: int = MAX_ANSWER_BYTES,
    abort: threading.Event | None = None,
) -> Any:
    """POST ``body`` as JSON to ``endpoint.path + route``; the decoded JSON reply of a 2xx.

    ``abort``, once set (from any thread), ends the call as if its time were up.

    Raises:
        HttpError: no reply within ``timeout_s``, a lost connection, an error status or a
            redirect, a body over ``max_bytes``, or a body that is not JSON.
    """
    payload = json.dumps(body).encode()
    connection = _connection(endpoint, timeout_s)
    watchdog = _Watchdog(connection, timeout_s, abort or threading.Event())
    try:
        with watchdog:
            connection.request(
                "POST",
                endpoint.path + route,
                payload,
                {"Content-Type": "application/json", "Accept": "application/json", **headers},
            )
            response = connection.getresponse()
            declared = response.getheader("Content-Length", "")
            if declared.isdigit() and int(declared) > max_bytes:
                raise HttpError(
                    "too_large", f"the server sent {int(declared)} bytes, over {max_bytes}"
                )
            data = response.read(max_bytes + 1)
            status = response.status
            location = response.getheader("Location", "")
    except HttpError:
        raise
    except TimeoutError:
        raise HttpError("timeout", f"no answer within {timeout_s:g} s") from None
    except (OSError, http.client.HTTPException, ValueError) as error:  # ValueError: a bad host
        if watchdog.fired:
            raise HttpError("timeout", f"the answer took longer than {timeout_s:g} s") from None
        raise HttpError("connection", f"{type(error).__name__}: {error}") from None
    finally:
        connection.close()
    if watchdog.fired:
        raise HttpError("timeout", f"the answer took longer than {timeout_s:g} s")
    if len(data) > max_bytes:
        raise HttpError("too_large", f"the server sent more than {max_bytes} bytes")
    if 300 <= status < 400:
        where = urllib.parse.urlsplit(location)
        target = f"{where.scheme}://{where.hostname}" if where.hostname else "a path"
        raise HttpError("status", f"HTTP {status}: redirected to {target}; not followed", status)
    if not 200 <= status < 300:
        reason = http.client.responses.get(status, "error")
        message = _error_message(data)
        detail = f": {message}" if message else ""
        raise HttpError("status", f"HTTP {status} ({reason}){detail}", status)
    try:
        return json.loads(data)
    except (UnicodeDecodeError, ValueError, RecursionError):
        raise HttpError("not_json", "the server's reply is not JSON") from None
