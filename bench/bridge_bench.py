"""bt_bridge benchmarks: link utilisation, pose rate per protocol, stop latency.

Run:  source scripts/env.sh && python bench/bridge_bench.py [--trials 30] [--quick]

1. Link utilisation while walking at 9600 baud: a SerialLink plays FORWARD into a
   fake endpoint (TCP server); utilisation = bytes written / (walking time x 960 B/s).
2. Pose updates per second for a 12-servo robot per protocol: theoretical
   (960 B/s / bytes per pose) and measured (the paced writer streams poses back to
   back, keyframe durations of 1 ms, so the line is the limit).
3. Stop latency: the real bt_bridge process walks a robot; the bench publishes a
   STOP at a random moment and times the arrival of the stop pose's first byte at
   the fake endpoint (median, p95, max), and how many walking bytes followed the STOP.
4. CPU of one bt_bridge process serving nine (``--robots``) walking robots (and idle), and per keyframe sent.
5. What one keyframe costs the links alone (no ROS, no sockets): 9 and 40 SerialLinks in this
   process walk into ports that only count bytes; CPU ms per keyframe (process time / keyframes),
   and the port writes and writer wake-ups per keyframe.
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path
import random
import signal
import statistics
import subprocess
import sys
import tempfile
import time

import yaml

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / 'src' / 'smart_common'))
sys.path.insert(0, str(ROOT / 'src' / 'smart_bt_bridge'))
sys.path.insert(0, str(ROOT / 'src' / 'smart_bt_bridge' / 'test'))

from fake_endpoint import FakeEndpoint  # noqa: E402

from smart_bt_bridge.link import LinkOptions, Motion, SerialLink  # noqa: E402
from smart_common import protocols, topics  # noqa: E402
from smart_common.moves import ServoPose, load_moves_for, to_servo_poses  # noqa: E402
from smart_common.robot_config import RobotConfig, load_description  # noqa: E402


def robot(kind: str, protocol: str, url: str, rid: int = 1) -> RobotConfig:
    return RobotConfig(rid, kind, rid, url, 9600, protocol, (), load_description(kind))


def wait_for(pred, timeout: float, what: str):
    deadline = time.monotonic() + timeout
    while not pred():
        if time.monotonic() > deadline:
            raise RuntimeError(f'timed out waiting for {what}')
        time.sleep(0.002)


def pct(values: list[float], q: float) -> float:
    s = sorted(values)
    return s[min(len(s) - 1, round(q * (len(s) - 1)))]


def run_link(r: RobotConfig, poses: dict, steps: int, ep: FakeEndpoint) -> tuple[float, int]:
    """Play FORWARD x steps; return (utilisation, bytes)."""
    writes: list[tuple[float, int]] = []
    link = SerialLink(r.id, ep.url, r.baud, r.protocol, poses, options=LinkOptions(poll_interval=0.05))
    link.write_log = lambda t, data: writes.append((t, len(data)))
    link.start()
    try:
        wait_for(lambda: link.state().connected, 10, 'connect')
        link.submit(Motion(1, steps, 1, time.monotonic()))
        wait_for(lambda: link.state().steps_done == steps and not link.state().busy, 60, 'walk')
    finally:
        link.close()
    total = sum(n for _t, n in writes)
    # Line time: from the first byte to the end of the last one (line model, 8N1).
    rate = r.baud / 10.0
    line_free = writes[0][0]
    for t, n in writes:
        line_free = max(line_free, t) + n / rate
    walking = max(line_free, writes[0][0] + steps * sum(p.duration for p in poses['forward']))
    return total / ((walking - writes[0][0]) * rate), total


def bench_utilisation(steps: int) -> None:
    print('== 1. link utilisation while walking (FORWARD, 9600 baud, line capacity 960 B/s)')
    print(f'{"robot":<10}{"protocol":<10}{"B/pose":>8}{"keyframe":>10}{"bytes":>8}{"utilisation":>13}')
    for kind, protocol in (('robot4l', 'pololu'), ('robot3l', 'mini_ssc'), ('robot4l', 'mini_ssc'),
                           ('robot4l', 'maestro')):
        ep = FakeEndpoint()
        try:
            r = robot(kind, protocol, ep.url)
            poses = {n: to_servo_poses(m, r) for n, m in load_moves_for(kind).items()}
            util, total = run_link(r, poses, steps, ep)
        finally:
            ep.close()
        bpp = protocols.bytes_per_pose(protocol, r.description.channels())
        kf = poses['forward'][0].duration * 1000
        note = '  (shipped)' if (kind, protocol) in (('robot4l', 'pololu'), ('robot3l', 'mini_ssc')) else ''
        print(f'{kind:<10}{protocol:<10}{bpp:>8}{kf:>8.0f}ms{total:>8}{util * 100:>12.1f}%{note}')


def bench_pose_rate(seconds: float) -> None:
    print('\n== 2. pose updates per second, 12-servo robot, 9600 baud (960 B/s)')
    print(f'{"protocol":<10}{"B/pose":>8}{"theory/s":>10}{"measured/s":>12}{"ratio":>8}')
    for protocol in protocols.PROTOCOLS:
        ep = FakeEndpoint()
        try:
            r = robot('robot4l', protocol, ep.url)
            base = {n: to_servo_poses(m, r) for n, m in load_moves_for('robot4l').items()}
            # The line is the limit: 1 ms keyframes of the FORWARD poses.
            fast = [ServoPose(0.001, p.values) for p in base['forward']]
            n_cycles = max(1, int(seconds * 960 / (protocols.bytes_per_pose(protocol, range(12)) * len(fast))) + 1)
            poses = {**base, 'forward': fast}
            writes: list[tuple[float, int]] = []
            link = SerialLink(1, ep.url, 9600, protocol, poses, options=LinkOptions(poll_interval=0.05))
            link.write_log = lambda t, data, w=writes: w.append((t, len(data)))
            link.start()
            wait_for(lambda lk=link: lk.state().connected, 10, 'connect')
            link.submit(Motion(1, n_cycles, 1, time.monotonic()))
            wait_for(lambda lk=link, n=n_cycles: lk.state().steps_done == n, 60, 'stream')
            link.close()
        finally:
            ep.close()
        bpp = protocols.bytes_per_pose(protocol, range(12))
        line_end = writes[0][0]
        for t, n in writes:  # when the line has carried the last byte (8N1 line model)
            line_end = max(line_end, t) + n / 960.0
        measured = n_cycles * len(fast) / (line_end - writes[0][0])
        theory = 960.0 / bpp
        print(f'{protocol:<10}{bpp:>8}{theory:>10.1f}{measured:>12.1f}{measured / theory:>8.2f}')


def stop_bridge(proc: subprocess.Popen, node, ctx) -> None:
    """End the bench's ROS node and context, then the bt_bridge process (SIGINT, SIGKILL after 10 s)."""
    import rclpy

    node.destroy_node()
    rclpy.try_shutdown(context=ctx)
    proc.send_signal(signal.SIGINT)
    try:
        proc.wait(10)
    except subprocess.TimeoutExpired:
        proc.kill()


def bench_stop_latency(trials: int) -> None:
    print(f'\n== 3. stop latency: STOP published -> first stop-pose byte at the endpoint ({trials} trials, '
          'bt_bridge process, robot4l Pololu mode)')
    import rclpy
    from rclpy.context import Context
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

    from smart_msgs.msg import MotionCommand, RobotLink

    ep = FakeEndpoint()
    tmp = Path(tempfile.mkdtemp(prefix='bridge_bench_'))
    robots = tmp / 'robots.yaml'
    robots.write_text(yaml.safe_dump({'robots': [{'id': 1, 'kind': 'robot4l', 'marker_id': 1,
                                                  'serial_url': ep.url, 'baud': 9600, 'protocol': 'pololu'}]}))
    proc = subprocess.Popen(['bt_bridge', '--ros-args', '-p', f'robots_file:={robots}'],
                            stdout=subprocess.DEVNULL, stderr=subprocess.STDOUT)
    ctx = Context()
    rclpy.init(context=ctx)
    node = rclpy.create_node('bridge_bench', context=ctx)
    from rclpy.executors import SingleThreadedExecutor

    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(node)
    links: list = []
    qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)
    node.create_subscription(RobotLink, topics.robot_topic(1, topics.LINK), links.append, qos)
    pub = node.create_publisher(MotionCommand, topics.robot_topic(1, topics.MOTION), 10)

    def spin_until(pred, timeout, what):
        deadline = time.monotonic() + timeout
        while not pred():
            if time.monotonic() > deadline:
                raise RuntimeError(f'timed out waiting for {what}')
            ex.spin_once(timeout_sec=0.005)

    r = robot('robot4l', 'pololu', ep.url)
    mv = load_moves_for('robot4l')
    stand = protocols.encode_pose('pololu', to_servo_poses(mv['stand'], r)[0].values)
    kf_bytes = protocols.bytes_per_pose('pololu', range(12))
    lat: list[float] = []
    after: list[int] = []
    rng = random.Random(1)
    try:
        spin_until(lambda: links and links[-1].connected and pub.get_subscription_count() > 0, 30, 'bt_bridge')
        seq = 0
        for _ in range(trials):
            seq += 1
            ep.clear()
            pub.publish(MotionCommand(robot_id=1, primitive=MotionCommand.FORWARD, steps=100, sequence=seq))
            spin_until(lambda: len(ep.received()) > 0, 5, 'walking')
            t_wait = time.monotonic() + rng.uniform(0.1, 0.6)
            spin_until(lambda t=t_wait: time.monotonic() >= t, 2, 'random moment')
            n_before = len(ep.received())
            seq += 1
            t_pub = time.monotonic()
            pub.publish(MotionCommand(robot_id=1, primitive=MotionCommand.STOP, steps=0, sequence=seq))
            spin_until(lambda: ep.received().endswith(stand), 5, 'stand pose')
            off = len(ep.received()) - len(stand)
            lat.append(ep.arrival_of(off) - t_pub)
            after.append(off - n_before)
    finally:
        stop_bridge(proc, node, ctx)
        ep.close()
    ms = [v * 1000 for v in lat]
    print(f'latency ms: median {statistics.median(ms):.1f}, p95 {pct(ms, 0.95):.1f}, max {max(ms):.1f} '
          f'(one keyframe = 80 ms)')
    print(f'walking bytes after the STOP: median {statistics.median(after):.0f}, max {max(after)} '
          f'(one keyframe = {kf_bytes} B, max_in_flight_bytes = 32)')


def bench_cpu(n: int) -> None:
    print(f'\n== 4. bt_bridge CPU with {n} robots (robot4l Pololu mode / robot3l Mini SSC), all walking')
    import rclpy
    from rclpy.context import Context

    from smart_msgs.msg import MotionCommand

    eps = {i: FakeEndpoint() for i in range(1, n + 1)}
    tmp = Path(tempfile.mkdtemp(prefix='bridge_bench_'))
    robots = [{'id': i, 'kind': 'robot4l' if i % 2 else 'robot3l', 'marker_id': i, 'serial_url': eps[i].url,
               'baud': 9600, 'protocol': 'pololu' if i % 2 else 'mini_ssc'} for i in eps]
    (tmp / 'r9.yaml').write_text(yaml.safe_dump({'robots': robots}))
    # max_silence off: this bench sends each walk once, without keep-alives.
    proc = subprocess.Popen(['bt_bridge', '--ros-args', '-p', f'robots_file:={tmp / "r9.yaml"}',
                             '-p', 'max_silence:=0.0'],
                            stdout=subprocess.DEVNULL, stderr=subprocess.STDOUT)
    ctx = Context()
    rclpy.init(context=ctx)
    node = rclpy.create_node('bridge_bench_cpu', context=ctx)
    pubs = {i: node.create_publisher(MotionCommand, topics.robot_topic(i, topics.MOTION), 10) for i in eps}

    def cpu() -> float:
        f = Path(f'/proc/{proc.pid}/stat').read_text().split()
        return (int(f[13]) + int(f[14])) / os.sysconf('SC_CLK_TCK')

    try:
        wait_for(lambda: all(p.get_subscription_count() for p in pubs.values())
                 and all(e.connected for e in eps.values()), 60, f'bt_bridge with {n} links')
        time.sleep(1.0)
        c0, t0 = cpu(), time.monotonic()
        time.sleep(3.0)
        idle = (cpu() - c0) / (time.monotonic() - t0)
        for i, pub in pubs.items():
            pub.publish(MotionCommand(robot_id=i, primitive=MotionCommand.FORWARD, steps=5, sequence=1))
        wait_for(lambda: all(e.received() for e in eps.values()), 10, f'{n} robots walking')
        got0 = {i: len(e.received()) for i, e in eps.items()}
        c0, t0 = cpu(), time.monotonic()
        time.sleep(5.0)
        used = cpu() - c0
        walking = used / (time.monotonic() - t0)
        frame_bytes = {i: 72 if i % 2 else 27 for i in eps}  # robot4l Pololu mode / robot3l Mini SSC poses
        frames = sum((len(e.received()) - got0[i]) / frame_bytes[i] for i, e in eps.items())
    finally:
        stop_bridge(proc, node, ctx)
        for e in eps.values():
            e.close()
    print(f'CPU of one core: walking {walking * 100:.1f} %, idle {idle * 100:.1f} %; '
          f'{used * 1000 / frames:.3f} ms per keyframe sent ({frames:.0f} keyframes)')


class CountingPort:
    """A port that takes every write at once and only counts it (the line model still paces the link)."""

    def __init__(self) -> None:
        self.writes = 0
        self.bytes = 0

    def write(self, data: bytes) -> int:
        self.writes += 1
        self.bytes += len(data)
        return len(data)

    def read(self, _n: int) -> bytes:
        return b''

    def close(self) -> None:
        pass


def keyframe_cost(n: int, seconds: float) -> tuple[float, float, float]:
    """(CPU ms per keyframe, port writes per keyframe, keyframes) of ``n`` links walking for ``seconds``."""
    ports: list[CountingPort] = []
    links: list[SerialLink] = []
    frame_bytes: list[int] = []
    for i in range(1, n + 1):
        kind, protocol = ('robot4l', 'pololu') if i % 2 else ('robot3l', 'mini_ssc')
        r = robot(kind, protocol, 'counting://', i)
        poses = {name: to_servo_poses(m, r) for name, m in load_moves_for(kind).items()}
        port = CountingPort()
        link = SerialLink(i, 'counting://', 9600, protocol, poses, options=LinkOptions(max_silence=0.0),
                          opener=lambda *_a, p=port, **_k: p)
        ports.append(port)
        links.append(link)
        frame_bytes.append(len(protocols.encode_pose(protocol, poses['forward'][0].values)))
    for link in links:
        link.start()
    try:
        wait_for(lambda: all(lk.state().connected for lk in links), 10, 'links open')
        for link in links:
            link.submit(Motion(1, 100, 1, time.monotonic()))
        time.sleep(0.5)  # every link walking
        b0 = [p.bytes for p in ports]
        w0 = sum(p.writes for p in ports)
        c0 = time.process_time()
        time.sleep(seconds)
        cpu = time.process_time() - c0
        frames = sum((p.bytes - b) / fb for p, b, fb in zip(ports, b0, frame_bytes, strict=True))
        writes = sum(p.writes for p in ports) - w0
    finally:
        for link in links:
            link.close()
    return cpu * 1000 / frames, writes / frames, frames


def bench_keyframe_cost(seconds: float) -> None:
    print(f'\n== 5. what a keyframe costs the links (no ROS, no sockets; {seconds:g} s walking, median of 3)')
    print(f'{"links":>6}{"keyframes/s":>13}{"CPU ms/keyframe":>17}{"writes/keyframe":>17}{"CPU % of a core":>17}')
    for n in (9, 40):
        runs = [keyframe_cost(n, seconds) for _ in range(3)]
        ms = statistics.median(r[0] for r in runs)
        writes = statistics.median(r[1] for r in runs)
        rate = statistics.median(r[2] for r in runs) / seconds
        print(f'{n:>6}{rate:>13.0f}{ms:>17.3f}{writes:>17.1f}{ms * rate / 10:>16.1f}%')


def main() -> None:
    # A private DDS domain, so colleagues' graphs on this machine cannot answer or listen.
    os.environ['ROS_DOMAIN_ID'] = str(random.SystemRandom().randint(201, 232))
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    os.environ.pop('ROS_LOCALHOST_ONLY', None)
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--trials', type=int, default=30, help='stop-latency trials')
    parser.add_argument('--quick', action='store_true', help='fewer steps and trials')
    parser.add_argument('--sections', default='12345', help='which sections to run, e.g. 45 (default all)')
    parser.add_argument('--robots', type=int, default=9, help='robots of section 4 (1-45)')
    args = parser.parse_args()
    if '1' in args.sections:
        bench_utilisation(1 if args.quick else 3)
    if '2' in args.sections:
        bench_pose_rate(1.0 if args.quick else 3.0)
    if '3' in args.sections:
        bench_stop_latency(5 if args.quick else args.trials)
    if '4' in args.sections:
        bench_cpu(args.robots)
    if '5' in args.sections:
        bench_keyframe_cost(2.0 if args.quick else 4.0)


if __name__ == '__main__':
    main()
