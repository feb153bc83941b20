"""Benchmark: MPC solve times per solver mode on a recorded snow lead-braking episode.

Run: ``python benchmarks/bench_mpc.py`` (the same as ``vlm-case bench mpc``; prints figures).
"""

from __future__ import annotations

from vlm_case.cli.main import main

if __name__ == "__main__":
    raise SystemExit(main(["bench", "mpc"]))
