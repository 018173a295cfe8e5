"""Recordings of a real run: record, read back, report against the arena's truth, crash, replay.

One example2 run on the simulated arena (arena, camera at 15 frames/s,
vision, planner, bt_bridge, supervisor as separate processes) recorded by the
``recorder`` node with JPEG images, ~20 s long (the issue's 60 s run is
``bench/record_bench.py``, docs/recording.md): robot 1 walks ~20 cm towards
robot 2, robot 2's link is dropped for 2 s and the camera freezes for 2 s.
The recording is then opened with the mcap and rosbags readers, reported on
and the report checked against ``GET /state`` polled during the run and the
supervisor's decision log; a second recorder is SIGKILLed and its folder read;
and the recorded images are replayed through vision with the camera stopped.
"""

from __future__ import annotations

import itertools
import json
import math
import re
import subprocess
import threading
import time

from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
import pytest
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rosbags.rosbag2 import Reader
from smart_harness import http_json, start_pipeline, wait_until, write_robots
from smart_record.report import analyse, write_report
from std_msgs.msg import String

from smart_common import topics
from smart_msgs.msg import WorldState
from smart_record import bag

pytestmark = pytest.mark.graph
GOAL = (0.60, 0.58)  # from robot 1 at (0.55, 0.35) towards robot 2 at (0.30, 0.75), 0.345 m short of it
TRANSIENT = ('not visible', 'link down', 'world stale', 'planner', 'did not answer', 'no map', 'not available')


class Truth:
    """``GET /state`` every 50 ms on a thread: the arena's own account of the run."""

    def __init__(self, base: str) -> None:
        self.base = base
        self.samples: list[dict] = []
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while not self._stop.wait(0.05):
            try:
                self.samples.append(http_json(f'{self.base}/state'))
            except OSError:
                continue  # a busy moment of the arena's HTTP server: the next sample comes 50 ms later

    def stop(self) -> None:
        self._stop.set()
        self._thread.join(5)

    def robot(self, sample: dict, rid: int) -> dict:
        return next(r for r in sample['robots'] if r['id'] == rid)


def smart_move(rid: int, x: float, y: float) -> tuple[float, str]:
    """``smart move --wait``, a start-up refusal retried; returns (accepted → done wall seconds, output)."""
    deadline = time.monotonic() + 60
    while True:
        proc = subprocess.Popen(['smart', '--timeout', '10', 'move', str(rid), str(x), str(y), '--wait',
                                 '--wait-timeout', '120'], stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        first = proc.stdout.readline()
        t_accepted = time.monotonic()
        if first.startswith('accepted'):
            rest, _ = proc.communicate(timeout=150)
            assert proc.returncode == 0, first + rest
            return time.monotonic() - t_accepted, first + rest
        proc.communicate(timeout=30)
        assert any(t in first for t in TRANSIENT) and time.monotonic() < deadline, first
        time.sleep(0.5)  # the graph is still coming up: ask again


def recorder_status(ros) -> dict:
    got: list[str] = []
    qos = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)
    sub = ros.node.create_subscription(String, topics.RECORDER_STATUS, lambda m: got.append(m.data), qos)
    try:
        ros.spin_until(lambda: got, 10, 'a recorder status')
    finally:
        ros.node.destroy_subscription(sub)
    return json.loads(got[-1])


def test_an_example2_run_recorded_reported_crashed_and_replayed(graph, ros, tmp_path):
    robots = write_robots(tmp_path / 'robots.yaml')
    arena = graph.start('arena', ['arena', '--scenario', 'example2', '--robots', str(robots), '--http-port', '0'],
                        ready_output='arena ready')
    camera_url = arena.wait_for_output(r'camera: (http://\S+)').group(1)
    base = camera_url.rsplit('/', 1)[0]
    decisions = tmp_path / 'decisions.csv'
    start_pipeline(graph, robots, camera_url, tmp_path / 'cal.yaml',
                   supervisor_args=['-p', f'decision_log:={decisions}'])
    run = tmp_path / 'run'
    rec = graph.start('recorder', ['recorder', '--ros-args', '-p', f'output:={run}', '-p', 'images:=jpeg'],
                      services=[topics.RECORDER_STOP])
    wanted = {topics.WORLD, topics.IMAGE, topics.TASKS, topics.robot_topic(1, topics.MOTION),
              topics.robot_topic(2, topics.LINK), topics.DIAGNOSTICS}
    wait_until(lambda: wanted <= set(recorder_status(ros)['topics']), 30, f'the recorder to subscribe to {wanted}',
               interval=0.3)
    truth = Truth(base)

    # robot 1 walks ~24 cm towards robot 2 while robot 2's link is down for 2 s
    http_json(f'{base}/faults/link', {'robot': 2, 'seconds': 2})
    move_seconds, _ = smart_move(1, GOAL[0], GOAL[1])
    # then the camera serves one frame for 2 s: vision reports a stale world, then fresh ones again
    http_json(f'{base}/faults/camera', {'seconds': 2})
    wait_until(lambda: http_json(f'{base}/state')['camera']['frozen_for'] > 0, 5, 'the camera to freeze',
               interval=0.05)
    wait_until(lambda: http_json(f'{base}/state')['camera']['frozen_for'] == 0, 10, 'the camera to move again',
               interval=0.1)
    after = recorder_status(ros)['topics'][topics.WORLD]['written']
    wait_until(lambda: recorder_status(ros)['topics'][topics.WORLD]['written'] > after + 15, 15,
               'a second of worlds recorded after the freeze', interval=0.3)
    truth.stop()
    assert graph.stop('recorder') == 0
    out = rec.output()
    # Nothing but images may be dropped: on a loaded machine the JPEG queue can overflow (counted and
    # reported by topic, by design); worlds, tasks, motions and links never.
    stopped = re.search(r'recorder: stopped: .*; dropped (\d+)(?: \(([^)]*)\))?', out)
    assert stopped, out
    dropped_topics = {t.rsplit(' ', 1)[0] for t in (stopped.group(2) or '').split(', ') if t}
    assert dropped_topics <= {topics.IMAGE}, out

    # ---- the recording opens with both readers; every topic has its schema
    mcap_file = next(run.glob('*.mcap'))
    with open(mcap_file, 'rb') as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        summary = reader.get_summary()
        by_topic = {c.topic: c for c in summary.channels.values()}
        assert {topics.WORLD, topics.IMAGE_COMPRESSED, topics.TASKS, topics.MAP} <= set(by_topic)
        for channel in by_topic.values():
            schema = summary.schemas[channel.schema_id]
            assert channel.message_encoding == 'cdr' and schema.encoding == 'ros2msg' and schema.data
        counts = {summary.channels[c].topic: n for c, n in summary.statistics.channel_message_counts.items()}
        worlds = [(m.frame_number, m.stale) for _, _, _, m in reader.iter_decoded_messages(topics=[topics.WORLD])]
        goto_log = [(message.log_time * 1e-9, m.state)  # the times the report reads: when they were recorded
                    for _, _, message, m in reader.iter_decoded_messages(topics=[topics.TASKS]) if m.net == 'goto']
    with Reader(run) as rb:
        assert {c.topic: c.msgcount for c in rb.connections if c.msgcount} == counts
    assert counts[topics.WORLD] == len(worlds) > 100
    # every world vision made while recording is there: fresh frame numbers have no gap (a stale world
    # repeats the last frame number)
    frames = [f for f, stale in worlds if not stale]
    gaps = [(a, b) for a, b in itertools.pairwise(frames) if b != a + 1]
    assert not gaps, f'worlds lost between frames {gaps}'
    images = counts[topics.IMAGE_COMPRESSED]
    assert images > 150

    # ---- the report agrees with the arena's truth and the supervisor's decisions
    files = write_report(run)
    for kind in ('arena', 'distance', 'json', 'text'):
        assert files[kind].exists() and files[kind].stat().st_size > 0
    rep = json.loads(files['json'].read_text())
    tasks = [t for t in rep['tasks'] if t['net'] == 'goto']
    assert len(tasks) == 1 and tasks[0]['outcome'] == 'DONE', rep['tasks']
    # The report's duration is the case's own: its first TaskState to its DONE, as recorded (to the ms)...
    done = next(t for t, state in goto_log if state == 2)  # TaskState.DONE
    assert tasks[0]['duration_s'] == pytest.approx(done - goto_log[0][0], abs=0.002)
    # ... and no longer than the walk the client saw (accepted -> result; the client's own lag only adds to
    # its figure, by seconds under load: it is a bound on one side).
    assert 0.5 * move_seconds < tasks[0]['duration_s'] <= move_seconds + 1.0, (tasks[0], move_seconds)
    assert tasks[0]['planned_length_m'] == pytest.approx(math.hypot(GOAL[0] - 0.55, GOAL[1] - 0.35), abs=0.05)
    samples = truth.samples
    walked = sum(math.hypot(truth.robot(b, 1)['x'] - truth.robot(a, 1)['x'],
                            truth.robot(b, 1)['y'] - truth.robot(a, 1)['y']) for a, b in itertools.pairwise(samples))
    assert rep['robots']['1']['path_length_m'] == pytest.approx(walked, rel=0.15, abs=0.02)
    true_min = min(s['min_robot_distance'] for s in samples)
    assert rep['min_robot_distance']['distance_m'] == pytest.approx(true_min, abs=0.015)
    assert rep['link_drops'] == truth.robot(samples[-1], 2)['link_drops'] == 1
    # the camera froze for 2 s: the longest stale period (vision may also go stale for a moment under load)
    assert 0.3 < max(p['duration_s'] for p in rep['stale_periods']) < 3.5, rep['stale_periods']
    decided = [line.split(',') for line in decisions.read_text().splitlines()[1:]]
    assert rep['robots']['1']['commands'] == sum(1 for d in decided if d[0] == '1') > 0
    assert 0 < rep['capture_to_command_ms']['p50'] < 1000

    # ---- a recorder killed with SIGKILL leaves a folder the readers open
    crashed = tmp_path / 'crashed'
    graph.start('recorder2', ['recorder', '--ros-args', '-p', f'output:={crashed}', '-p', 'images:=jpeg'],
                services=[topics.RECORDER_STOP])

    def checkpointed() -> int:
        if not (crashed / 'metadata.yaml').exists():
            return 0
        table = bag.topic_table(crashed)
        return table[topics.WORLD].count if topics.WORLD in table else 0

    wait_until(lambda: checkpointed() > 30, 30, 'the second recorder to checkpoint 30 worlds', interval=0.2)
    graph.kill('recorder2')
    graph.processes.pop('recorder2')
    in_metadata = bag.topic_table(crashed)
    got = {}
    for m in bag.iter_messages(crashed):
        got[m.topic] = got.get(m.topic, 0) + 1
    for name, info in in_metadata.items():
        assert got.get(name, 0) >= info.count, f'{name}: metadata says {info.count}, the file has {got.get(name)}'
    fixed = bag.reindex(crashed)
    assert fixed == got
    with Reader(crashed) as rb:
        assert rb.message_count == sum(got.values())

    # ---- the recorded images through vision again, the camera stopped: the same worlds
    recorded = {}
    store = bag.smart_typestore()
    for m in bag.iter_messages(run, topics=[topics.WORLD]):
        w = store.deserialize_cdr(m.data, m.msgtype)
        recorded[(w.header.stamp.sec, w.header.stamp.nanosec)] = {r.id: (r.pose.x, r.pose.y) for r in w.robots
                                                                  if r.visible}
    graph.stop('camera')
    replayed: dict = {}

    def on_world(w) -> None:
        replayed[(w.header.stamp.sec, w.header.stamp.nanosec)] = {r.id: (r.pose.x, r.pose.y) for r in w.robots
                                                                  if r.visible}

    ros.node.create_subscription(WorldState, topics.WORLD, on_world,
                                 QoSProfile(depth=50, reliability=ReliabilityPolicy.RELIABLE))
    replay = graph.start('replay', ['replay', '--ros-args', '-p', f'bag:={run}', '-p',
                                    'topics:=[/smart/camera/image_raw]', '-p', 'wait_for_subscribers:=20.0'])
    ros.spin_until(lambda: 'replay done' in replay.output(), 120, 'the replay to end')
    last = max(recorded)
    ros.spin_until(lambda: any(k >= last for k in replayed) or len(replayed) > 0.9 * len(recorded), 10,
                   'the world of the last replayed image')
    matched = [k for k in replayed if k in recorded]
    assert len(matched) >= 0.5 * len(recorded), f'{len(matched)} of {len(recorded)} recorded worlds came again'
    worst = max(math.hypot(replayed[k][rid][0] - recorded[k][rid][0], replayed[k][rid][1] - recorded[k][rid][1])
                for k in matched for rid in recorded[k] if rid in replayed[k])
    print(f'\n[record graph] images {images}, worlds {len(frames)}, report {json.dumps(rep["robots"])}, '
          f'replayed {len(matched)} of {len(recorded)} worlds, worst pose difference {worst * 1000:.2f} mm')
    assert worst <= 0.002
    analyse(run)  # the folder is still a readable recording after all this
