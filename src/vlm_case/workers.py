"""What every worker process of a pool shares: it ends itself when the pool's owner is gone."""

from __future__ import annotations

import os
import threading
import time

PARENT_CHECK_S = 1.0
"""How often a worker checks that the process that started it is still there."""


def exit_with_parent(parent_pid: int) -> None:
    """Watch the parent from a daemon thread; end this worker as soon as it is gone
    (a killed render or sweep leaves no idle workers behind)."""

    def watch() -> None:
        while True:
            time.sleep(PARENT_CHECK_S)
            if os.getppid() != parent_pid:
                os._exit(1)  # the pool's owner is gone: nobody will ever read our results

    threading.Thread(target=watch, name="parent-watch", daemon=True).start()
