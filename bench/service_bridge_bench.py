#!/usr/bin/env python3
"""Benchmark of smart_ros.ServiceBridge: round trip and throughput of service calls from foreign threads.

    source scripts/env.sh && python bench/service_bridge_bench.py [--calls 500]

In one process, a private ROS domain: a server node (``/bench/echo``, MoveTo)
spun by its own executor thread, and a client node with a bridge spun by
another. Phases:

1. sequential: one thread calls, waits for the answer, calls again
   (round trip median / p95 / max, ms);
2. asyncio: one loop keeps 8 calls outstanding (``call_async``), calls/s;
3. threads: 8 threads x ``--calls``/8 calls at once with ``max_inflight`` 8, calls/s.
"""

from __future__ import annotations

import argparse
import asyncio
import os
from pathlib import Path
import random
import statistics
import sys
import threading
import time

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / 'src' / 'smart_ros'))

from reference import reference_loop  # noqa: E402 - bench/ is on sys.path when run as a script


def spin_in_thread(executor, stop: threading.Event) -> threading.Thread:
    def run():
        while not stop.is_set():
            executor.spin_once(timeout_sec=0.05)

    t = threading.Thread(target=run, daemon=True)
    t.start()
    return t


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--calls', type=int, default=500)
    args = parser.parse_args()
    print(f'reference: pure-Python loop of 2e6 additions {reference_loop():.3f} s', flush=True)
    os.environ.setdefault('ROS_DOMAIN_ID', str(random.SystemRandom().randint(1, 200)))
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'

    import rclpy
    from rclpy.executors import SingleThreadedExecutor

    from smart_msgs.srv import MoveTo
    from smart_ros.service_bridge import ServiceBridge

    rclpy.init()
    server = rclpy.create_node('bench_echo_server')

    def echo(request, response):
        response.accepted, response.message = True, str(request.robot_id)
        return response

    server.create_service(MoveTo, '/bench/echo', echo)
    node = rclpy.create_node('bench_bridge_client')
    stop = threading.Event()
    executors = []
    for n in (server, node):
        ex = SingleThreadedExecutor()
        ex.add_node(n)
        executors.append(ex)
    threads = [spin_in_thread(ex, stop) for ex in executors]
    client = node.create_client(MoveTo, '/bench/echo')
    if not client.wait_for_service(timeout_sec=10.0):
        sys.stderr.write('the echo service was not discovered\n')
        return 1
    bridge = ServiceBridge(node, max_inflight=8)
    try:
        for _ in range(20):  # warm-up
            bridge.call(client, MoveTo.Request(robot_id=1), 5.0).result(10)
        times = []
        for i in range(args.calls):
            t0 = time.perf_counter()
            bridge.call(client, MoveTo.Request(robot_id=i % 100), 5.0).result(10)
            times.append((time.perf_counter() - t0) * 1e3)
        times.sort()
        print(f'sequential from a thread: {args.calls} calls, round trip median {statistics.median(times):.2f} ms, '
              f'p95 {times[int(0.95 * len(times))]:.2f} ms, max {times[-1]:.2f} ms')

        async def outstanding(n: int, width: int = 8) -> None:
            sem = asyncio.Semaphore(width)

            async def one(i: int) -> None:
                async with sem:
                    await bridge.call_async(client, MoveTo.Request(robot_id=i % 100), 5.0)

            await asyncio.gather(*(one(i) for i in range(n)))

        t0 = time.perf_counter()
        asyncio.run(outstanding(args.calls))
        elapsed = time.perf_counter() - t0
        print(f'asyncio, 8 outstanding: {args.calls} calls in {elapsed:.2f} s = {args.calls / elapsed:.0f} calls/s')

        per = max(1, args.calls // 8)

        def caller() -> None:
            futures = [bridge.call(client, MoveTo.Request(robot_id=i % 100), 30.0) for i in range(per)]
            for f in futures:
                f.result(60)

        t0 = time.perf_counter()
        workers = [threading.Thread(target=caller) for _ in range(8)]
        for w in workers:
            w.start()
        for w in workers:
            w.join()
        elapsed = time.perf_counter() - t0
        print(f'8 threads at once, max_inflight 8: {8 * per} calls in {elapsed:.2f} s = '
              f'{8 * per / elapsed:.0f} calls/s; timeouts {bridge.timeouts}')
    finally:
        bridge.close()
        stop.set()
        for t in threads:
            t.join(5)
        node.destroy_node()
        server.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main())
