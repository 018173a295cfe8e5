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


def aruco_times(grays: list, runs: int, period: float = 0.0) -> tuple[list[float], list[float]]:
    """(CPU s, wall s) of each of ``runs`` calls of OpenCV's ArUco detector alone on the grey frames, cycled.

    DICT_4X4_50, OpenCV's default detector parameters, one OpenCV thread and CPU time of this
    thread (what the detector costs, not how long it waited for a core): the issue's reference
    for vision. ``period`` > 0: one call every ``period`` s, as frames come from the camera
    (caches and branch predictors cool between calls; back to back they stay warm).
    """
    import cv2

    det = cv2.aruco.ArucoDetector(cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_4X4_50),
                                  cv2.aruco.DetectorParameters())
    threads = cv2.getNumThreads()
    cv2.setNumThreads(1)
    cpu, wall = [], []
    try:
        for k in range(runs):
            c0, t0 = time.thread_time(), time.perf_counter()
            det.detectMarkers(grays[k % len(grays)])
            cpu.append(time.thread_time() - c0)
            wall.append(time.perf_counter() - t0)
            if period > 0:
                time.sleep(max(0.0, period - (time.perf_counter() - t0)))
    finally:
        cv2.setNumThreads(threads)
    return cpu, wall
