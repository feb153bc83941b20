"""Where runs execute: in this process, in a local process pool, or on a Ray cluster.

Every executor takes the same :class:`~vlm_case.experiments.runs.RunSpec` values and yields
the same :func:`~vlm_case.experiments.runs.execute_run` results as runs finish, in whatever
order they finish; only the parent process writes the store. Workers live for the whole
sweep, so each builds a solver, loads a course or a context model once and reuses it for
every later run that needs it (the MPC's solvers are shared per configuration within a
process, :func:`vlm_case.control.mpc.problem.shared_problem`).

- ``local``: a pool of ``workers`` processes (spawned, so no solver or database state
  crosses a fork; each exits when the parent is gone); one worker runs in this process.
- ``ray``: one Ray task per run (``ray`` is the optional ``ray`` extra). ``address`` joins a
  running cluster (``ray start --head`` or ``auto``); without it a local Ray instance with
  ``workers`` CPUs is started and stopped around the sweep. The results store stays with the
  driver: tasks return their records and only the driver writes them. A task whose worker
  process or node dies is run again on another (Ray's system-failure retries, at most
  :data:`WORKER_DEATHS_ALLOWED` times), so a lost node loses no run and, since only a finished
  task returns a record, stores none twice.

Each outcome names where it ran (``local``, or the Ray node's address and id), so that a
sweep can report how its runs were spread.
"""

from __future__ import annotations

import collections
import contextlib
import enum
import logging
import multiprocessing
import os
from collections.abc import Generator, Iterator
from concurrent.futures import ALL_COMPLETED, FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from typing import Any, NamedTuple

from vlm_case.experiments.runs import RunFailure, RunRecord, RunSpec, execute_run
from vlm_case.validation import InvalidInputError, UnavailableError
from vlm_case.workers import exit_with_parent


class Outcome(NamedTuple):
    """One run's result and where it ran."""

    spec: RunSpec
    result: RunRecord | RunFailure
    where: str


LOCAL = "local"
"""Where the local executor's runs run."""


class ExecutorKind(enum.StrEnum):
    """The executors."""

    LOCAL = "local"
    RAY = "ray"


@contextlib.contextmanager
def _one_thread_children() -> Iterator[None]:
    """Spawn children with one BLAS thread each (a worker per core; more only contend).

    The variable must be in the environment a child starts with: NumPy reads it on import.
    """
    before = os.environ.get("OMP_NUM_THREADS")
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    try:
        yield
    finally:
        if before is None:
            os.environ.pop("OMP_NUM_THREADS", None)


WORKER_DEATHS_ALLOWED = 2
"""How often a run may be in flight in a worker that died (killed, out of memory) and be run
again in a fresh one; a third time it is reported as a failure, not run again."""

_log = logging.getLogger("vlm_case")


def run_local(runs: list[RunSpec], workers: int) -> Iterator[Outcome]:
    """Execute ``runs`` on ``workers`` local processes (in this one when ``workers`` is 1).

    A worker that dies (``kill -9``, the OOM killer) breaks its pool: the runs that were in
    flight are run again in a fresh pool, each at most :data:`WORKER_DEATHS_ALLOWED` times
    (with one run per worker in flight, they are the only ones the death can have touched),
    and the sweep goes on.
    """
    if workers == 1 or len(runs) <= 1:
        for spec in runs:
            yield Outcome(spec, execute_run(spec), LOCAL)
        return
    queue = collections.deque(runs)
    deaths: collections.Counter[str] = collections.Counter()
    while queue:
        lost = yield from _run_pool(queue, min(workers, len(queue)))
        if lost:
            _log.warning(
                "vlm-case: a worker died with %d run(s) in flight; they run again in a fresh "
                "worker",
                len(lost),
            )
        for spec in reversed(lost):
            deaths[spec.key] += 1
            if deaths[spec.key] > WORKER_DEATHS_ALLOWED:
                detail = f"its worker died {deaths[spec.key]} times while it ran"
                failure = RunFailure(spec.key, "worker died (killed, or out of memory?)", detail)
                yield Outcome(spec, failure, LOCAL)
            else:
                queue.appendleft(spec)


def _run_pool(
    queue: collections.deque[RunSpec], size: int
) -> Generator[Outcome, None, list[RunSpec]]:
    """Run ``queue`` on one pool of ``size`` spawned workers, one run in flight per worker,
    yielding each result; the runs in flight when a worker died (the pool is then broken),
    none if the queue was emptied."""
    context = multiprocessing.get_context("spawn")
    with (
        _one_thread_children(),
        ProcessPoolExecutor(
            max_workers=size,
            mp_context=context,
            initializer=exit_with_parent,
            initargs=(os.getpid(),),
        ) as pool,
    ):
        pending: dict[Future[RunRecord | RunFailure], RunSpec] = {}
        try:
            while queue or pending:
                broken = False
                while queue and len(pending) < size:
                    spec = queue.popleft()
                    try:
                        pending[pool.submit(execute_run, spec)] = spec
                    except BrokenProcessPool:  # a worker died since the last wait
                        queue.appendleft(spec)  # this run never started
                        broken = True
                        break
                # In a broken pool every run in flight ends (with a result, or with the
                # break): wait for all of them, keep what finished, and hand back the rest.
                done, _ = wait(pending, return_when=ALL_COMPLETED if broken else FIRST_COMPLETED)
                lost = []
                for future in done:  # the runs that finished are kept, even in a break
                    spec = pending.pop(future)
                    try:
                        result = future.result()
                    except BrokenProcessPool:
                        lost.append(spec)
                        continue
                    yield Outcome(spec, result, LOCAL)
                if lost or broken:
                    lost += pending.values()
                    pending.clear()
                    return lost
        finally:
            for future in pending:
                future.cancel()
    return []


def _ray() -> Any:
    try:
        import ray
    except ImportError:
        raise UnavailableError("the ray executor needs Ray: pip install 'vlm-case[ray]'") from None
    return ray


def _node() -> str:
    """The Ray node this task runs on: its address and the start of its id."""
    ray = _ray()
    return f"{ray.util.get_node_ip_address()} {ray.get_runtime_context().get_node_id()[:8]}"


def _execute_on_node(spec: RunSpec) -> tuple[RunRecord | RunFailure, str]:
    """A Ray task's body: the run's result and the node it ran on."""
    return execute_run(spec), _node()


def run_ray(runs: list[RunSpec], workers: int, address: str | None = None) -> Iterator[Outcome]:
    """Execute ``runs`` as Ray tasks, on a local instance of ``workers`` CPUs or at ``address``.

    A task whose worker or node dies runs again elsewhere (at most
    :data:`WORKER_DEATHS_ALLOWED` times); a run that raises is not retried (it would raise
    again) but comes back as a :class:`RunFailure`, like a task that ran out of retries.
    """
    ray = _ray()
    started = not ray.is_initialized()
    if started:
        options: dict[str, Any] = {
            "include_dashboard": False,
            "log_to_driver": False,
            "configure_logging": False,
        }
        if address is None:
            options["num_cpus"] = workers
        else:
            options["address"] = address
        ray.init(**options)
    try:
        task = ray.remote(num_cpus=1, max_retries=WORKER_DEATHS_ALLOWED)(_execute_on_node)
        task = task.options(runtime_env={"env_vars": {"OMP_NUM_THREADS": "1"}})
        pending = {task.remote(spec): spec for spec in runs}
        try:
            while pending:
                done, _ = ray.wait(list(pending), num_returns=1)
                for ref in done:
                    spec = pending.pop(ref)
                    try:
                        result, node = ray.get(ref)
                    except ray.exceptions.RayError as error:  # out of retries, not the run
                        failure = RunFailure(spec.key, f"ray: {type(error).__name__}", str(error))
                        yield Outcome(spec, failure, "ray")
                        continue
                    yield Outcome(spec, result, node)
        finally:
            for ref in pending:
                ray.cancel(ref, force=True)
    finally:
        if started:
            ray.shutdown()


def check_executor(kind: ExecutorKind, workers: int, address: str | None) -> None:
    """Refuse settings no executor can run with.

    Raises:
        InvalidInputError: fewer than one worker, or an address for the local executor.
    """
    if isinstance(workers, bool) or workers < 1:
        raise InvalidInputError(f"--workers: must be >= 1, got {workers}")
    if address is not None and kind is not ExecutorKind.RAY:
        raise InvalidInputError("--address: only the ray executor joins a cluster")


def execute(
    runs: list[RunSpec],
    kind: ExecutorKind = ExecutorKind.LOCAL,
    *,
    workers: int = 1,
    address: str | None = None,
) -> Iterator[Outcome]:
    """Execute ``runs`` with the chosen executor, yielding each as it finishes."""
    check_executor(kind, workers, address)
    if kind is ExecutorKind.RAY:
        return run_ray(runs, workers, address)
    return run_local(runs, workers)
