"""A machine reference for the benchmarks: a fixed pure-Python loop timed in the same run.

Printed beside a benchmark's numbers so that they can be scaled on a slower or
busier machine (machines of the same kind differ 2-3x in speed).
"""

from __future__ import annotations

import time


def reference_loop() -> float:
    """Seconds for a fixed pure-Python loop (2e6 additions): the CPU this process gets."""
    t0 = time.perf_counter()
    total = 0
    for i in range(2_000_000):
        total += i
    return time.perf_counter() - t0
