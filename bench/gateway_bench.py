#!/usr/bin/env python3
"""Benchmark of the legacy TCP gateway: WHERE frames/s with 50 clients, and reply latency.

    source scripts/env.sh && python bench/gateway_bench.py            # ~70 s
    python bench/gateway_bench.py --clients 50 --duration 10 --rate 5000

Starts the installed ``gateway`` executable on a free loopback port (private
ROS domain, ``rate_limit:=0`` so the limiter does not answer for it), publishes
a /smart/world from this process, and drives the gateway from a separate load
generator process (this script with ``--loadgen``). Phases:

1. open loop: ``--rate`` WHERE frames/s in total (then twice that), spread
   evenly over the clients; latency = send → reply, per frame;
2. closed loop: every client keeps one WHERE outstanding (send, wait for the
   reply, send again): the sustained maximum;
3. closed loop with 8 frames outstanding per client (pipelined);
4. isolation: 49 clients at ``--rate`` in total while one client floods from
   a third process (20,000 frames outstanding at a time); latencies of the 49.

Prints frames/s, latency median / p95 / p99 / max for each phase, and the
decoder's own speed (frames/s of FrameDecoder.feed, in this process) as a
reference for how much of the time is protocol and how much is TCP + asyncio.

``--idle S``: instead, the gateway's CPU with nothing to do (a still world at 30 Hz; no
client yet, then one connected client that sends nothing), S seconds each, beside a bare
``/smart/world`` subscriber process (bench/idle_probe.py: the floor any node that takes every
world pays) in the same windows, and the /diagnostics reports the gateway sent meanwhile.

    python bench/gateway_bench.py --idle 20
"""

from __future__ import annotations

import argparse
import asyncio
import json
import os
from pathlib import Path
import random
import shutil
import signal
import socket
import statistics
import subprocess
import sys
import threading
import time

ROOT = Path(__file__).resolve().parent.parent
WHERE_1 = bytes([0x37, 0x31, 0x2C, 0, 0x2C, 0, 0x25])


def percentile(values: list[float], q: float) -> float:
    if not values:
        return float('nan')
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, int(q * len(ordered)))]


# --------------------------------------------------------------------------- load generator
class _Client(asyncio.Protocol):
    def __init__(self, stats: dict) -> None:
        self.stats = stats
        self.sent: list[float] = []
        self.head = 0
        self.buf = b''
        self.transport: asyncio.Transport | None = None
        self.event = asyncio.Event()
        self.bad = 0

    def connection_made(self, transport) -> None:
        self.transport = transport

    def send(self, n: int = 1) -> None:
        now = time.perf_counter()
        self.sent.extend([now] * n)
        self.transport.write(WHERE_1 * n)

    def data_received(self, data: bytes) -> None:
        now = time.perf_counter()
        self.buf += data
        k = len(self.buf) // 7
        if not k:
            return
        replies, self.buf = self.buf[:7 * k], self.buf[7 * k:]
        lat = self.stats['latencies']
        for i in range(k):
            if replies[7 * i:7 * i + 2] != b'71':
                self.bad += 1
            sent = self.sent[self.head]
            lat.append((sent, now - sent))
            self.head += 1
        self.stats['replies'] += k
        self.event.set()


async def _loadgen(port: int, clients: int, duration: float, mode: str, rate: float, depth: int) -> dict:
    loop = asyncio.get_running_loop()
    stats = {'latencies': [], 'replies': 0}
    conns: list[_Client] = []
    for _ in range(clients):
        _, proto = await loop.create_connection(lambda: _Client(stats), '127.0.0.1', port)
        conns.append(proto)
    warmup = min(1.0, duration / 5)
    t_start = time.perf_counter()
    t_measure = t_start + warmup
    t_end = t_measure + duration

    async def closed(c: _Client, n: int) -> None:
        while time.perf_counter() < t_end:
            target = c.head + n
            c.send(n)
            while c.head < target:
                c.event.clear()
                await c.event.wait()

    async def open_loop(group: list[_Client]) -> None:
        period = len(group) / rate  # each client sends one frame every `period` s
        due = [t_start + period * i / len(group) for i in range(len(group))]
        while (now := time.perf_counter()) < t_end:
            for i, c in enumerate(group):
                while due[i] <= now:
                    c.send()
                    due[i] += period
            await asyncio.sleep(0.001)

    if mode == 'open':
        await open_loop(conns)
    else:
        await asyncio.gather(*(closed(c, depth) for c in conns))
    await asyncio.sleep(0.2)  # let the last replies arrive
    # frames sent inside the measured window (after the warm-up), and their latencies
    lat = [x * 1000 for sent, x in stats['latencies'] if t_measure <= sent < t_end]
    unanswered = sum(len(c.sent) - c.head for c in conns)
    bad = sum(c.bad for c in conns)
    for c in conns:
        c.transport.close()
    return {
        'mode': mode, 'clients': clients, 'depth': depth, 'target_rate': rate if mode != 'closed' else None,
        'frames_per_s': len(lat) / duration, 'replies': stats['replies'], 'bad_replies': bad + unanswered,
        'median_ms': statistics.median(lat) if lat else float('nan'),
        'p95_ms': percentile(lat, 0.95), 'p99_ms': percentile(lat, 0.99), 'max_ms': max(lat) if lat else float('nan'),
    }


def loadgen_main(args: argparse.Namespace) -> None:
    result = asyncio.run(_loadgen(args.port, args.clients, args.duration, args.mode, args.rate, args.depth))
    print(json.dumps(result), flush=True)


# --------------------------------------------------------------------------- orchestration
def _free_port() -> int:
    with socket.socket() as s:
        s.bind(('127.0.0.1', 0))
        return s.getsockname()[1]


def _world_publisher(stop: threading.Event) -> None:
    import rclpy
    from rclpy.context import Context

    from smart_msgs.msg import RobotState, WorldState

    context = Context()
    rclpy.init(context=context)
    node = rclpy.create_node('gateway_bench_world', context=context)
    pub = node.create_publisher(WorldState, '/smart/world', 1)
    while not stop.is_set():
        now = time.time()
        msg = WorldState()
        msg.header.stamp.sec, msg.header.stamp.nanosec = int(now), int((now % 1) * 1e9)
        for rid in (1, 2):
            state = RobotState(id=rid, visible=True)
            state.pose.x, state.pose.y = 0.5 * rid + random.uniform(0, 0.01), 0.4
            state.last_seen = msg.header.stamp
            msg.robots.append(state)
        pub.publish(msg)
        stop.wait(0.1)
    node.destroy_node()
    rclpy.try_shutdown(context=context)


def _decoder_speed() -> float:
    sys.path.insert(0, str(ROOT / 'src' / 'smart_gateway'))
    from smart_gateway.codec import FrameDecoder

    chunk = WHERE_1 * 1000
    decoder = FrameDecoder()
    n = 0
    t0 = time.perf_counter()
    while time.perf_counter() - t0 < 1.0:
        n += len(decoder.feed(chunk))
    return n / (time.perf_counter() - t0)


def _idle(port: int, gateway: subprocess.Popen, env: dict[str, str], seconds: float) -> None:
    """The gateway idle, no client then one silent client, beside the bare subscriber; prints the table."""
    sys.path.insert(0, str(ROOT / 'bench'))
    from diagnostic_msgs.msg import DiagnosticArray
    from idle_probe import WorldPublisher, cpu_percent, start_bare_subscriber, stop_process

    world = WorldPublisher({1: (0.5, 0.4, 0.0), 2: (1.0, 0.4, 0.0)})
    reports: list[float] = []
    world.node.create_subscription(
        DiagnosticArray, '/diagnostics',
        lambda m: reports.extend(time.monotonic() for s in m.status if s.name == 'smart/gateway'), 10)
    spin = threading.Event()
    spinner = threading.Thread(target=_spin, args=(world, spin), daemon=True)
    spinner.start()
    bare = start_bare_subscriber(env)
    rows = []
    try:
        time.sleep(2.0)  # start-up settles (discovery, the first /diagnostics report)
        n0 = len(reports)
        cpu = cpu_percent({'gateway': gateway.pid, 'bare': bare.pid}, seconds)
        rows.append(('no client', cpu['gateway'], cpu['bare'], len(reports) - n0))
        with socket.create_connection(('127.0.0.1', port), timeout=5) as sock:
            _wait_where(port)  # the world reaches the gateway now that a client is there
            time.sleep(2.0)  # the WHERE connections' reports go out; then nothing happens
            n0 = len(reports)
            cpu = cpu_percent({'gateway': gateway.pid, 'bare': bare.pid}, seconds)
            rows.append(('one client, silent', cpu['gateway'], cpu['bare'], len(reports) - n0))
            sock.close()
    finally:
        spin.set()
        spinner.join(5)
        stop_process(bare)
        world.close()
    load = ' '.join(f'{x:.2f}' for x in os.getloadavg())
    print(f'gateway idle: a still /smart/world at 30 Hz, {seconds:.0f} s per row, load average {load}, '
          f'{os.cpu_count()} CPUs')
    print(f'{"":<22} {"gateway %":>10} {"bare subscriber %":>18} {"ratio":>6} {"/diagnostics reports":>21}')
    for name, g, b, n in rows:
        print(f'{name:<22} {g:>10.2f} {b:>18.2f} {g / max(b, 0.01):>6.1f} {n:>21}')


def _spin(world, stop: threading.Event) -> None:
    from rclpy.executors import SingleThreadedExecutor

    executor = SingleThreadedExecutor(context=world.context)
    executor.add_node(world.node)
    while not stop.is_set():
        executor.spin_once(timeout_sec=0.1)
    executor.remove_node(world.node)


def _wait_where(port: int, timeout: float = 20.0) -> None:
    """Until WHERE reports robot 1 (the world has reached the gateway)."""
    deadline = time.monotonic() + timeout
    while True:
        with socket.create_connection(('127.0.0.1', port), timeout=5) as s:
            s.sendall(WHERE_1)
            reply = s.recv(7)
        if len(reply) == 7 and reply[3] != 255:
            return
        if time.monotonic() > deadline:
            sys.exit('gateway_bench: no /smart/world reached the gateway')
        time.sleep(0.1)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--loadgen', action='store_true', help=argparse.SUPPRESS)
    parser.add_argument('--port', type=int, default=0, help=argparse.SUPPRESS)
    parser.add_argument('--mode', default='open', help=argparse.SUPPRESS)
    parser.add_argument('--depth', type=int, default=1, help=argparse.SUPPRESS)
    parser.add_argument('--clients', type=int, default=50)
    parser.add_argument('--duration', type=float, default=10.0, help='seconds measured per phase (default 10)')
    parser.add_argument('--rate', type=float, default=5000.0, help='open-loop WHERE frames/s in total')
    parser.add_argument('--idle', type=float, default=0.0, metavar='S',
                        help='measure the idle gateway instead (S seconds per row)')
    args = parser.parse_args()
    if args.loadgen:
        loadgen_main(args)
        return

    env = dict(os.environ)
    env['ROS_DOMAIN_ID'] = str(random.SystemRandom().randint(100, 200))
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    os.environ.update({k: env[k] for k in ('ROS_DOMAIN_ID', 'ROS_AUTOMATIC_DISCOVERY_RANGE')})
    exe = shutil.which('gateway')
    if exe is None:
        sys.exit('gateway_bench: no `gateway` on PATH; run scripts/setup.sh and source scripts/env.sh first')
    port = _free_port()
    gateway = subprocess.Popen(
        [exe, '--ros-args', '-p', f'port:={port}', '-p', 'rate_limit:=0.0', '-p', 'max_clients:=200'],
        env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, start_new_session=True,
    )
    stop = threading.Event()
    world = threading.Thread(target=_world_publisher, args=(stop,), daemon=True)
    results = []
    try:
        deadline = time.monotonic() + 30
        for line in gateway.stdout:
            if 'listening on' in line:
                break
            if time.monotonic() > deadline:
                sys.exit('gateway_bench: the gateway did not start')
        threading.Thread(target=lambda: [None for _ in gateway.stdout], daemon=True).start()
        if args.idle > 0:
            _idle(port, gateway, env, args.idle)
            return
        world.start()
        # wait until WHERE reports the published robot (the world has arrived)
        deadline = time.monotonic() + 20
        while True:
            with socket.create_connection(('127.0.0.1', port), timeout=5) as s:
                s.sendall(WHERE_1)
                reply = s.recv(7)
            if reply[3] != 255:
                break
            if time.monotonic() > deadline:
                sys.exit('gateway_bench: no /smart/world reached the gateway')
            time.sleep(0.1)
        def loadgen(mode: str, clients: int, depth: int, rate: float) -> subprocess.Popen:
            cmd = [sys.executable, __file__, '--loadgen', '--port', str(port), '--mode', mode, '--depth', str(depth),
                   '--clients', str(clients), '--duration', str(args.duration), '--rate', str(rate)]
            return subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)

        def result(proc: subprocess.Popen) -> dict:
            out, err = proc.communicate(timeout=args.duration + 60)
            if proc.returncode != 0:
                sys.exit(f'gateway_bench: load generator failed:\n{err}')
            return json.loads(out.strip().splitlines()[-1])

        for mode, depth, rate in [('open', 1, args.rate), ('open', 1, 2 * args.rate), ('closed', 1, 0.0),
                                  ('closed', 8, 0.0)]:
            results.append(result(loadgen(mode, args.clients, depth, rate)))
        # isolation: one flooding client in its own process beside clients - 1 well-behaved ones
        flooder = loadgen('closed', 1, 20000, 0.0)
        others = result(loadgen('open', args.clients - 1, 1, args.rate))
        others['flood'] = result(flooder)
        results.append(others)
    finally:
        stop.set()
        if gateway.poll() is None:
            os.killpg(gateway.pid, signal.SIGINT)
            try:
                gateway.wait(10)
            except subprocess.TimeoutExpired:
                os.killpg(gateway.pid, signal.SIGKILL)
        if world.is_alive():
            world.join(5)
    if args.idle > 0:
        return
    print(f'legacy gateway benchmark: {args.clients} clients sending WHERE over loopback, '
          f'{args.duration:.0f} s per phase, load generator in its own process, {os.cpu_count()} CPUs')
    print(f'{"phase":<28} {"frames/s":>10} {"median ms":>10} {"p95 ms":>8} {"p99 ms":>8} {"max ms":>8} {"bad":>5}')
    for r in results:
        if 'flood' in r:
            name = f'{r["clients"]} @ {r["target_rate"]:.0f}/s + 1 flood'
        elif r['mode'] == 'open':
            name = f'open loop @ {r["target_rate"]:.0f}/s'
        elif r['mode'] == 'closed':
            name = f'closed loop, {r["depth"]} in flight'
        print(f'{name:<28} {r["frames_per_s"]:>10.0f} {r["median_ms"]:>10.2f} {r["p95_ms"]:>8.2f} '
              f'{r["p99_ms"]:>8.2f} {r["max_ms"]:>8.1f} {r["bad_replies"]:>5}')
    flood = results[-1]
    print(f'(last row: the {flood["clients"]} well-behaved clients while one client, from another process, keeps '
          f'{flood["flood"]["depth"]} frames outstanding and is answered at {flood["flood"]["frames_per_s"]:.0f} '
          'frames/s)')
    print(f'FrameDecoder.feed alone (this process): {_decoder_speed():,.0f} frames/s')
    open_loop = results[0]
    best = max(r['frames_per_s'] for r in results)
    print(f'targets: >= 5000 frames/s sustained: {"met" if best >= 5000 else "MISSED"} ({best:.0f}); '
          f'p99 <= 10 ms at {open_loop["target_rate"]:.0f}/s: {"met" if open_loop["p99_ms"] <= 10 else "MISSED"} '
          f'({open_loop["p99_ms"]:.2f} ms)')


if __name__ == '__main__':
    main()
