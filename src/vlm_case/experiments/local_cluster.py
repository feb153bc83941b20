"""A real Ray cluster of several nodes on this one machine, for tests and benchmarks.

Each node is its own ``ray start --block`` process with its own CPUs (the head first, then
the others joining its address), as on a cluster of machines; only the network is local.
A node can be killed outright (SIGKILL to every process of it, its workers included), which
is what a preempted machine looks like to the driver. Linux only (it reads ``/proc``).
"""

from __future__ import annotations

import contextlib
import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from vlm_case.validation import UnavailableError

OBJECT_STORE_BYTES = 100 * 2**20
"""Each node's object store (Ray's smallest is 75 MiB; runs return a few hundred kB)."""


class RayNode:
    """One ``ray start --block`` process, in a session of its own."""

    def __init__(self, arguments: list[str], cpus: int) -> None:
        ray_cli = Path(sys.executable).with_name("ray")
        command = [str(ray_cli), "start", "--block", "--num-cpus", str(cpus), *arguments]
        command += ["--object-store-memory", str(OBJECT_STORE_BYTES), "--disable-usage-stats"]
        self.process = subprocess.Popen(
            command,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
            start_new_session=True,  # the node's daemons and workers share this session
            env={**os.environ, "RAY_USAGE_STATS_ENABLED": "0", "OMP_NUM_THREADS": "1"},
        )
        self.node_id = ""

    def processes(self) -> dict[int, str]:
        """Its processes (its session: the node's daemons and its workers) and their titles."""
        found = {}
        for stat in Path("/proc").glob("[0-9]*/stat"):
            with contextlib.suppress(OSError, IndexError, ValueError):
                fields = stat.read_text().rsplit(")", 1)[1].split()
                if int(fields[3]) == self.process.pid:
                    title = (stat.parent / "cmdline").read_bytes().split(b"\0")[0]
                    found[int(stat.parent.name)] = title.decode(errors="replace")
        return found

    def is_running(self, task: str) -> bool:
        """Whether a worker of this node executes ``task`` (Ray titles a worker process
        ``ray::<task>`` while it runs one)."""
        return any(title == f"ray::{task}" for title in self.processes().values())

    def kill(self) -> None:
        """SIGKILL every process of the node, workers included (each has its own group)."""
        for pid in self.processes():
            with contextlib.suppress(ProcessLookupError):
                os.kill(pid, signal.SIGKILL)
        with contextlib.suppress(ProcessLookupError):
            self.process.kill()
        self.process.wait(timeout=30)


def _free_port() -> int:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return int(probe.getsockname()[1])


def _alive(ray: Any) -> set[str]:
    return {node["NodeID"] for node in ray.nodes() if node["Alive"]}


@contextlib.contextmanager
def local_cluster(cpus: list[int], timeout_s: float = 120.0) -> Iterator[tuple[str, list[RayNode]]]:
    """A head with ``cpus[0]`` CPUs and a node per further entry; yields the head's address
    and the nodes (head first, each with its ``node_id``), and kills them all on exit.

    Raises:
        UnavailableError: Ray is not installed, or the cluster did not come up in time.
    """
    try:
        import ray
    except ImportError:
        raise UnavailableError(
            "a local Ray cluster needs Ray: pip install 'vlm-case[ray]'"
        ) from None
    temp_dir = Path(tempfile.mkdtemp(prefix="ray", dir="/tmp"))  # Ray's socket paths are short
    address = f"127.0.0.1:{_free_port()}"
    port = address.rsplit(":", 1)[1]
    head_args = ["--head", "--port", port, "--include-dashboard=false", "--temp-dir", str(temp_dir)]
    nodes = [RayNode(head_args, cpus[0])]
    try:
        deadline = time.monotonic() + timeout_s
        while True:  # the head takes a few seconds to listen
            try:
                ray.init(address=address, log_to_driver=False, configure_logging=False)
                break
            except ConnectionError:
                if time.monotonic() > deadline:
                    raise UnavailableError(f"the Ray head at {address} did not start") from None
                time.sleep(1.0)
        try:
            (nodes[0].node_id,) = _alive(ray)
            for count in cpus[1:]:
                known = _alive(ray)
                node = RayNode(["--address", address], count)
                nodes.append(node)
                while not _alive(ray) - known:
                    if time.monotonic() > deadline:
                        raise UnavailableError("a Ray node did not join the head in time")
                    time.sleep(0.5)
                (node.node_id,) = _alive(ray) - known
        finally:
            ray.shutdown()  # sweeps join by the address, as --address does
        yield address, nodes
    finally:
        if ray.is_initialized():
            ray.shutdown()
        for node in reversed(nodes):
            node.kill()
        shutil.rmtree(temp_dir, ignore_errors=True)
