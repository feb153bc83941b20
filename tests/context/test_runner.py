"""The asynchronous runner: never waits on the backend, never passes an unvalidated answer."""

from __future__ import annotations

import math
import threading
import time
from dataclasses import replace
from typing import Any

import numpy as np
import pytest

from vlm_case.context.backends import BackendAnswer, ContextRequest
from vlm_case.context.config import ContextConfig, MappingConfig
from vlm_case.context.in_force import ContextStatus
from vlm_case.context.labels import RoadSurface
from vlm_case.context.runner import ContextRunner
from vlm_case.context.safeguard import most_conservative_context
from vlm_case.scenarios.paper import get_condition

TRUTH = get_condition("N1").context  # dry, clear day
CONSERVATIVE = most_conservative_context(MappingConfig())


class _Scripted:
    """A backend whose answers a test scripts; ``sleep_s`` of wall time per answer."""

    name = "scripted"

    def __init__(self, answer: Any = None, sleep_s: float = 0.0, latency_s: float = 0.0):
        self._answer = answer
        self._sleep_s = sleep_s
        self._latency_s = latency_s
        self.calls = 0

    @property
    def image_size(self) -> tuple[int, int] | None:
        return None

    def simulated_latency_s(self, rng: np.random.Generator) -> float:
        del rng
        return self._latency_s

    def infer(self, request: ContextRequest) -> BackendAnswer:
        self.calls += 1
        if self._sleep_s:
            time.sleep(self._sleep_s)
        if callable(self._answer):
            result: BackendAnswer = self._answer(request)
            return result
        return BackendAnswer(request.frame_id, request.truth, {"road_surface": 1.0})


def _runner(backend: Any, **settings: Any) -> ContextRunner:
    return ContextRunner(backend, ContextConfig(**settings), MappingConfig(), seed=0)


def _step(runner: ContextRunner, time_s: float) -> Any:
    if runner.capture_due(time_s):
        runner.submit(time_s, None, TRUTH)
    return runner.update(time_s)


def test_on_the_simulator_clock_an_answer_takes_effect_after_its_latency() -> None:
    runner = _runner(_Scripted(latency_s=1.2))
    times = np.arange(0.0, 5.0, 0.05)
    states = [_step(runner, t) for t in times]
    first = next(i for i, s in enumerate(states) if s.status is ContextStatus.CURRENT)
    assert times[first] == pytest.approx(1.2)
    assert all(s.context == CONSERVATIVE for s in states[:first])
    assert states[first].context == TRUTH
    assert states[first].age_s == pytest.approx(1.2)
    # At 4.95 s the frame of 4 s is still on its way (due at 5.2 s): the one of 2 s is in force.
    assert states[-1].age_s == pytest.approx(times[-1] - 2.0)
    runner.close()


def test_a_slow_backend_never_makes_the_control_step_wait_on_the_wall_clock() -> None:
    backend = _Scripted(sleep_s=1.5)
    runner = _runner(backend, realtime=True, period_s=2.0)
    slowest = 0.0
    start = time.monotonic()
    while time.monotonic() - start < 1.0:  # the backend is busy all this time
        tick = time.perf_counter()
        state = _step(runner, 0.0)
        slowest = max(slowest, time.perf_counter() - tick)
        time.sleep(0.01)
    assert backend.calls == 1
    assert state.status is ContextStatus.WAITING
    assert slowest < 0.05  # no step waited on the 1.5 s answer
    while time.monotonic() - start < 2.5:
        state = _step(runner, 0.0)
        time.sleep(0.01)
    assert state.status is ContextStatus.CURRENT  # it arrived, and took effect
    runner.close()


def test_on_the_simulator_clock_only_the_due_step_waits() -> None:
    backend = _Scripted(sleep_s=0.3, latency_s=1.0)
    runner = _runner(backend)
    waits = []
    for t in np.arange(0.0, 1.5, 0.05):
        tick = time.perf_counter()
        _step(runner, float(t))
        waits.append((float(t), time.perf_counter() - tick))
    before_due = [w for t, w in waits if t < 1.0 - 1e-9]
    assert max(before_due) < 0.05  # submitting and polling never block


def _answer_with(**changes: Any) -> Any:
    def answer(request: ContextRequest) -> BackendAnswer:
        base = BackendAnswer(request.frame_id, request.truth, {"road_surface": 1.0})
        return replace(base, **changes)

    return answer


class _NotAContext:
    def to_json_dict(self) -> dict[str, str]:
        return {
            "road_surface": "ice",
            "weather": "clear",
            "time_of_day": "day",
            "illumination_assistance": "none",
        }


def _raise(request: ContextRequest) -> BackendAnswer:
    del request
    raise RuntimeError("the model crashed")


def _text(request: ContextRequest) -> Any:
    del request
    return "snow, clear, night"


def _forged(request: ContextRequest) -> BackendAnswer:
    # A context whose field was forged past the dataclass's checks.
    context = replace(request.truth)
    object.__setattr__(context, "road_surface", "ice")
    return BackendAnswer(request.frame_id, context)


@pytest.mark.parametrize(
    ("answer", "reason"),
    [
        (_raise, "backend raised RuntimeError: the model crashed"),
        (_text, "not a BackendAnswer"),
        (_answer_with(frame_id=99), "answer for frame 99"),
        (_answer_with(context=None, error="unparsable"), "unparsable"),
        (
            _answer_with(context=None, error="not JSON", raw="It looks snowy to me."),
            "not JSON (raw: 'It looks snowy to me.')",
        ),
        (_answer_with(context=None, error="long", raw="x" * 500), "(raw: '" + "x" * 200 + "...')"),
        (_answer_with(context=_NotAContext()), "not a SceneContext"),
        (_forged, "invalid context"),
        (_answer_with(confidence={"road_surface": 1.7}), "outside [0, 1]"),
        (_answer_with(confidence={"mood": 0.5}), "unknown field 'mood'"),
        (_answer_with(latency_s=math.nan), "latency is nan"),
    ],
)
def test_a_bad_answer_is_rejected_and_never_changes_the_context(answer: Any, reason: str) -> None:
    runner = _runner(_Scripted(answer))
    for t in np.arange(0.0, 5.0, 0.05):
        state = _step(runner, float(t))
        assert state.context == CONSERVATIVE
        assert state.status is ContextStatus.WAITING
    events = runner.drain_events()
    assert events
    assert all(event.kind == "rejected" for event in events)
    assert reason in events[0].detail
    runner.close()


def test_a_hanging_backend_is_given_up_on_and_never_changes_the_context() -> None:
    release = threading.Event()

    def hang(request: ContextRequest) -> BackendAnswer:
        release.wait(timeout=30.0)
        return BackendAnswer(request.frame_id, request.truth.__class__(**vars_of(TRUTH)))

    runner = _runner(_Scripted(hang), answer_timeout_s=0.3)
    start = time.perf_counter()
    for t in np.arange(0.0, 4.5, 0.05):
        state = _step(runner, float(t))
        assert state.context == CONSERVATIVE
    assert time.perf_counter() - start < 10.0  # every due answer was waited on 0.3 s at most
    assert any("no answer within 0.3 s" in e.detail for e in runner.drain_events())
    release.set()
    runner.close()


def test_on_the_wall_clock_a_hanging_backend_is_given_up_on_and_replaced() -> None:
    release = threading.Event()
    calls: list[int] = []

    def hang_once(request: ContextRequest) -> BackendAnswer:
        calls.append(request.frame_id)
        if len(calls) == 1:
            release.wait(timeout=30.0)
        return BackendAnswer(request.frame_id, request.truth)

    runner = _runner(_Scripted(hang_once), realtime=True, period_s=0.2, answer_timeout_s=0.3)
    start = time.monotonic()
    state = _step(runner, 0.0)
    while time.monotonic() - start < 1.5 and state.status is not ContextStatus.CURRENT:
        state = _step(runner, 0.0)
        time.sleep(0.01)
    assert state.status is ContextStatus.CURRENT  # a fresh worker read a later frame
    assert any("no answer within 0.3 s" in e.detail for e in runner.drain_events())
    assert len(calls) >= 2
    release.set()
    runner.close()


def vars_of(context: Any) -> dict[str, Any]:
    return {name: getattr(context, name) for name in context.__dataclass_fields__}


def test_a_context_grows_stale_and_gives_way_to_the_conservative_one() -> None:
    answered: list[int] = []

    def once(request: ContextRequest) -> BackendAnswer:
        if answered:
            raise RuntimeError("the camera froze")
        answered.append(request.frame_id)
        return BackendAnswer(request.frame_id, request.truth)

    runner = _runner(_Scripted(once), staleness_limit_s=3.0)
    states = {round(float(t), 2): _step(runner, float(t)) for t in np.arange(0.0, 6.0, 0.05)}
    assert states[2.95].context == TRUTH
    assert states[2.95].status is ContextStatus.CURRENT
    assert states[3.05].status is ContextStatus.STALE
    assert states[3.05].context == CONSERVATIVE
    runner.close()


def test_a_snow_answer_on_dry_tightens_at_once_in_the_loop_of_answers() -> None:
    surfaces = iter([RoadSurface.DRY, RoadSurface.SNOW, RoadSurface.DRY, RoadSurface.DRY])

    def answer(request: ContextRequest) -> BackendAnswer:
        return BackendAnswer(request.frame_id, replace(request.truth, road_surface=next(surfaces)))

    runner = _runner(_Scripted(answer), period_s=1.0)
    seen = [_step(runner, float(t)).context.road_surface for t in (0.0, 1.0, 2.0, 3.0)]
    assert seen == [RoadSurface.DRY, RoadSurface.SNOW, RoadSurface.SNOW, RoadSurface.DRY]
    runner.close()


def test_a_capture_while_the_backend_is_busy_is_skipped() -> None:
    runner = _runner(_Scripted(latency_s=3.0), period_s=2.0)
    for t in np.arange(0.0, 3.5, 0.05):
        _step(runner, float(t))
    kinds = [event.kind for event in runner.drain_events()]
    assert kinds == ["skipped", "accepted"]  # frame 1 at 2 s found frame 0 in flight
    runner.close()
