"""The asynchronous context runner: frames go to the backend off the control step.

Every ``period_s`` the loop captures a frame and :meth:`ContextRunner.submit` hands it to a
worker thread; the control step never waits on the backend. :meth:`ContextRunner.update`
returns the context in force with its age and status:

1. An answer takes effect at capture time + the backend's latency. On the simulator clock
   (the default) that latency is the backend's model of it, drawn when the frame is
   submitted, so a run is the same for its seed on any machine: the step at which an answer
   is due waits for it (at most ``answer_timeout_s`` of wall time; an answer that takes
   longer counts as never given). On the wall clock (``realtime``) an answer takes effect
   once it has arrived and its modelled latency has passed (a stand-in such as the
   surrogate is as late as the VLM it stands for; a real model as late as it is), and
   nothing waits; one not back ``answer_timeout_s`` after its capture counts as never
   given.
2. At most one frame is in flight: a capture while the backend is busy is skipped.
3. Every answer is validated (:func:`~vlm_case.context.backends.validate_answer`); a
   rejected or failed one never reaches the safeguard, and is reported.
4. The safeguard (:mod:`vlm_case.context.safeguard`) turns validated answers into the
   context in force; before the first, the most conservative context applies.
5. When no answer has been accepted for ``staleness_limit_s`` (since the capture of the last
   one), the most conservative context takes over, and must be relaxed from afresh.
"""

from __future__ import annotations

import concurrent.futures
import math
import time
from dataclasses import dataclass

import numpy as np

from vlm_case.context.backends.base import (
    BackendAnswer,
    ContextBackend,
    ContextRequest,
    validate_answer,
)
from vlm_case.context.config import ContextConfig, MappingConfig
from vlm_case.context.in_force import ContextInForce, ContextStatus
from vlm_case.context.labels import SceneContext
from vlm_case.context.safeguard import Safeguard


@dataclass(frozen=True, slots=True)
class ContextEvent:
    """What happened to one frame (for the log): an answer taken, rejected, or a skip."""

    frame_id: int
    kind: str  # "accepted", "rejected", "skipped"
    detail: str


@dataclass
class _Pending:
    request: ContextRequest
    due_s: float
    future: concurrent.futures.Future[BackendAnswer]


RAW_LOG_CHARS = 200
"""How much of a backend's raw output an event quotes."""


def _raw_note(answer: object) -> str:
    """`` (raw: '...')`` for the log, if the answer carries raw output (a model's text)."""
    raw = getattr(answer, "raw", "")
    if not isinstance(raw, str) or not raw:
        return ""
    quoted = raw if len(raw) <= RAW_LOG_CHARS else raw[:RAW_LOG_CHARS] + "..."
    return f" (raw: {quoted!r})"


class ContextRunner:
    """Runs one backend for one run (see module docstring).

    Args:
        backend: the backend.
        config: the context settings (period, clocks, limits, safeguard).
        mapping: Phi, for the safeguard's ordering of readings.
        seed: seeds the latencies drawn on the simulator clock.
    """

    def __init__(
        self,
        backend: ContextBackend,
        config: ContextConfig,
        mapping: MappingConfig,
        seed: int = 0,
    ) -> None:
        self.backend = backend
        self.config = config
        self.safeguard = Safeguard(config.safeguard, mapping)
        self._rng = np.random.default_rng([seed, 0xC0DE])
        self._pool = concurrent.futures.ThreadPoolExecutor(
            max_workers=1, thread_name_prefix=f"context-{backend.name}"
        )
        self._pending: _Pending | None = None
        self._next_capture_s = 0.0
        self._next_frame = 0
        self._captured_s = -math.inf  # capture time of the answer in force
        self._status = ContextStatus.WAITING
        self._events: list[ContextEvent] = []
        self._clock_origin = time.monotonic()

    def now_s(self, sim_time_s: float) -> float:
        """The runner's clock: the simulator's, or the wall clock in real time."""
        if self.config.realtime:
            return time.monotonic() - self._clock_origin
        return sim_time_s

    def capture_due(self, sim_time_s: float) -> bool:
        """Whether a frame should be captured now."""
        return self.now_s(sim_time_s) >= self._next_capture_s - 1e-9

    def submit(self, sim_time_s: float, image: np.ndarray | None, truth: SceneContext) -> None:
        """Hand a frame captured now to the backend, or skip it if one is in flight."""
        now = self.now_s(sim_time_s)
        while self._next_capture_s <= now + 1e-9:
            self._next_capture_s += self.config.period_s
        frame_id = self._next_frame
        self._next_frame += 1
        if self._pending is not None:
            self._events.append(ContextEvent(frame_id, "skipped", "backend busy"))
            return
        request = ContextRequest(frame_id=frame_id, time_s=now, image=image, truth=truth)
        latency = self.backend.simulated_latency_s(self._rng)
        future = self._pool.submit(self._infer, request)
        self._pending = _Pending(request, now + latency, future)

    def _infer(self, request: ContextRequest) -> BackendAnswer:
        start = time.perf_counter()
        answer = self.backend.infer(request)
        if isinstance(answer, BackendAnswer) and answer.latency_s == 0.0:
            # The wall time the backend spent, if it did not say.
            answer = BackendAnswer(
                answer.frame_id,
                answer.context,
                answer.confidence,
                time.perf_counter() - start,
                answer.raw,
                answer.error,
            )
        return answer

    def update(self, sim_time_s: float) -> ContextInForce:
        """Take the answer that is due (or has arrived), apply staleness; the context in force."""
        now = self.now_s(sim_time_s)
        pending = self._pending
        if pending is not None:
            if not self.config.realtime:
                if now >= pending.due_s - 1e-9:
                    self._resolve(pending)
            elif pending.future.done() and now >= pending.due_s - 1e-9:
                self._resolve(pending)
            elif now - pending.request.time_s > self.config.answer_timeout_s:
                self._pending = None
                self._abandon(pending.request)
        age = now - self._captured_s
        if self._status is ContextStatus.CURRENT and age > self.config.staleness_limit_s:
            self.safeguard.reset()
            self._status = ContextStatus.STALE
        return ContextInForce(self.safeguard.context, age, self._status)

    def _resolve(self, pending: _Pending) -> None:
        """Take one answer: wait for it if it is due on the simulator clock, then judge it."""
        self._pending = None
        request = pending.request
        try:
            answer = pending.future.result(timeout=self.config.answer_timeout_s)
        except concurrent.futures.TimeoutError:
            self._abandon(request)
            return
        except Exception as error:  # a backend may raise anything; it must not stop the run
            self._reject(request, f"backend raised {type(error).__name__}: {error}")
            return
        problem = validate_answer(answer, request)
        if problem:
            self._reject(request, problem + _raw_note(answer))
            return
        assert answer.context is not None  # validated
        decision = self.safeguard.accept(answer.context, answer.confidence)
        self._captured_s = request.time_s
        self._status = ContextStatus.CURRENT
        labels = "/".join(answer.context.to_json_dict().values())
        note = "" if answer.raw in ("", labels) else _raw_note(answer)
        self._events.append(
            ContextEvent(request.frame_id, "accepted", f"{labels}: {decision.describe()}{note}")
        )

    def _abandon(self, request: ContextRequest) -> None:
        """Count a frame's answer as never given; a fresh worker takes the next frame."""
        self._reject(request, f"no answer within {self.config.answer_timeout_s:g} s")
        self._pool.shutdown(wait=False, cancel_futures=True)  # the old one may stay stuck
        self._pool = concurrent.futures.ThreadPoolExecutor(
            max_workers=1, thread_name_prefix=f"context-{self.backend.name}"
        )

    def _reject(self, request: ContextRequest, reason: str) -> None:
        self._events.append(ContextEvent(request.frame_id, "rejected", reason))

    def drain_events(self) -> list[ContextEvent]:
        """What happened since the last call (for the log)."""
        events, self._events = self._events, []
        return events

    def close(self) -> None:
        """Stop the worker (an answer still in flight is abandoned) and close the backend, if
        it holds something to close (a server backend ends its call in flight)."""
        self._pool.shutdown(wait=False, cancel_futures=True)
        close_backend = getattr(self.backend, "close", None)
        if callable(close_backend):
            close_backend()
