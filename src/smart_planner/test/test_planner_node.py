"""In-process tests of the planner node: static map, /smart/map + /smart/world, coordination, service latency."""

from __future__ import annotations

import array
import itertools
import math
import statistics
import time

from nav_msgs.msg import OccupancyGrid
import numpy as np
from planner_maps import save_map
import pytest
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

from smart_common.topics import COSTMAP, MAP, PLAN_PATH, WORLD
from smart_msgs.msg import RobotState, WorldState
from smart_msgs.srv import PlanPath
from smart_planner.exceptions import MapFileError
from smart_planner.grid import GridMap
from smart_planner.planner_node import PlannerNode

LATCHED = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)


def _box_map() -> GridMap:
    obstacle = np.zeros((150, 200), dtype=bool)
    obstacle[40:110, 95:105] = True  # box x 0.95-1.05, y 0.40-1.10
    return GridMap(obstacle, 0.01)


def _node(ros, **params) -> PlannerNode:
    overrides = [Parameter(k, value=v) for k, v in params.items()]
    node = PlannerNode(context=ros.context, parameter_overrides=overrides)
    ros.add(node)
    return node


def _call(ros, client, **fields) -> PlanPath.Response:
    req = PlanPath.Request()
    req.robot_id = fields.pop('robot_id', 1)
    for key, value in fields.items():
        if key in ('start', 'goal'):
            getattr(req, key).x, getattr(req, key).y = value
        else:
            setattr(req, key, value)
    future = client.call_async(req)
    ros.spin_until(future.done, timeout=20.0, what='the plan_path response')
    return future.result()


def _client(ros):
    client = ros.node.create_client(PlanPath, PLAN_PATH)
    ros.spin_until(lambda: client.service_is_ready(), timeout=10.0, what=PLAN_PATH)
    return client


def test_static_map_plan_and_costmap(ros, tmp_path) -> None:
    map_yaml = save_map(_box_map(), tmp_path / 'box.yaml')
    _node(ros, map_file=str(map_yaml), coordination=False)
    costmaps: list[OccupancyGrid] = []
    ros.node.create_subscription(OccupancyGrid, COSTMAP, costmaps.append, LATCHED)
    client = _client(ros)
    ros.spin_until(lambda: costmaps, what=f'{COSTMAP} (transient local)')
    cm = costmaps[-1]
    assert cm.header.frame_id == 'arena' and (cm.info.width, cm.info.height) == (200, 150)
    data = np.asarray(cm.data, dtype=np.int8).reshape(150, 200)
    assert data[75, 100] == 100 and data[75, 30] == 0 and data[75, 85] == 99

    resp = _call(ros, client, use_start=True, start=(0.4, 0.75), goal=(1.6, 0.75))
    assert resp.success, resp.message
    path = resp.path
    assert path.header.frame_id == 'arena' and all(p.header.frame_id == 'arena' for p in path.poses)
    xy = np.array([[p.pose.position.x, p.pose.position.y] for p in path.poses])
    assert xy[0].tolist() == pytest.approx([0.4, 0.75]) and xy[-1].tolist() == pytest.approx([1.6, 0.75])
    assert resp.length == pytest.approx(np.sum(np.hypot(*np.diff(xy, axis=0).T)))
    assert resp.length > 1.2  # around the box
    assert all(p.header.stamp.sec == 0 and p.header.stamp.nanosec == 0 for p in path.poses)
    q = path.poses[0].pose.orientation
    heading = 2 * math.atan2(q.z, q.w)
    assert math.isclose(heading, math.atan2(xy[1, 1] - xy[0, 1], xy[1, 0] - xy[0, 0]), abs_tol=1e-9)

    bad = _call(ros, client, use_start=True, start=(0.4, 0.75), goal=(1.0, 0.75))
    assert not bad.success and 'inside an obstacle' in bad.message and bad.length == 0.0 and not bad.path.poses
    outside = _call(ros, client, use_start=True, start=(0.4, 0.75), goal=(2.4, 0.75))
    assert not outside.success and 'outside the arena' in outside.message
    unknown = _call(ros, client, robot_id=7, use_start=True, start=(0.4, 0.75), goal=(1.6, 0.75))
    assert not unknown.success and 'unknown robot 7' in unknown.message
    no_world = _call(ros, client, use_start=False, goal=(1.6, 0.75))
    assert not no_world.success and f'no {WORLD}' in no_world.message


def test_bad_map_file_fails_at_start_naming_the_file(ros, tmp_path) -> None:
    bad = tmp_path / 'broken.yaml'
    bad.write_text('image: nowhere.pgm\nresolution: 0.01\norigin: [0.0, 0.0, 0.0]\n')
    with pytest.raises(MapFileError, match=r'broken\.yaml.*nowhere\.pgm.*does not exist'):
        PlannerNode(context=ros.context, parameter_overrides=[Parameter('map_file', value=str(bad))])


def _world(poses: dict[int, tuple[float, float]], stale: bool = False) -> WorldState:
    msg = WorldState()
    msg.header.frame_id = 'arena'
    msg.arena_length, msg.arena_width = 2.0, 1.5
    msg.stale = stale
    for rid in (1, 2):
        r = RobotState()
        r.id = rid
        if rid in poses:
            r.pose.x, r.pose.y = poses[rid]
            r.visible = True
            r.last_seen.sec = 1
        msg.robots.append(r)
    return msg


def _map_msg(grid: GridMap) -> OccupancyGrid:
    msg = OccupancyGrid()
    msg.header.frame_id = 'arena'
    msg.info.resolution = grid.resolution
    msg.info.width, msg.info.height = grid.width, grid.height
    msg.info.origin.orientation.w = 1.0
    data = array.array('b')
    data.frombytes(np.where(grid.obstacle, 100, 0).astype(np.int8).ravel().tobytes())
    msg.data = data
    return msg


def test_map_and_world_topics_robots_and_coordination(ros) -> None:
    node = _node(ros)
    map_pub = ros.node.create_publisher(OccupancyGrid, MAP, LATCHED)
    world_pub = ros.node.create_publisher(WorldState, WORLD, QoSProfile(depth=1))
    client = _client(ros)
    no_map = _call(ros, client, use_start=True, start=(0.3, 0.3), goal=(1.7, 0.3))
    assert not no_map.success and 'no map yet' in no_map.message
    map_pub.publish(_map_msg(GridMap(np.zeros((150, 200), dtype=bool), 0.01)))
    ros.spin_until(lambda: node.planner.map is not None, what=f'the planner to take {MAP}')

    poses = {1: (0.3, 0.75), 2: (1.0, 0.25)}
    world_pub.publish(_world(poses))
    ros.spin_until(lambda: node._world.get() is not None, what=f'the planner to take {WORLD}')
    first = _call(ros, client, robot_id=1, use_start=False, goal=(1.7, 0.75))
    assert first.success, first.message
    assert first.path.poses[0].pose.position.x == pytest.approx(0.3)
    assert all(p.header.stamp.sec == 0 for p in first.path.poses), 'no wait: stamps stay 0'
    second = _call(ros, client, robot_id=2, use_start=False, goal=(1.0, 1.3))
    assert second.success, second.message
    assert 'robot 2 waits' in second.message and 'for robot 1' in second.message
    stamps = [p.header.stamp.sec + p.header.stamp.nanosec * 1e-9 for p in second.path.poses]
    assert all(s > 0 for s in stamps) and all(b > a for a, b in itertools.pairwise(stamps))
    xy = [(p.pose.position.x, p.pose.position.y) for p in second.path.poses]
    assert any(a == pytest.approx(b) for a, b in itertools.pairwise(xy)), 'a wait = one place, two stamps'

    world_pub.publish(_world({1: (0.3, 0.75)}))
    ros.spin_until(lambda: not any(r.visible for r in node._world.get().robots if r.id == 2), what='the new world')
    hidden = _call(ros, client, robot_id=2, use_start=False, goal=(1.0, 1.3))
    assert not hidden.success and 'not visible' in hidden.message
    world_pub.publish(_world(poses, stale=True))
    ros.spin_until(lambda: node._world.get().stale, what='the stale world')
    stale = _call(ros, client, robot_id=1, use_start=False, goal=(1.7, 0.75))
    assert not stale.success and 'stale' in stale.message


def test_service_round_trip(ros, tmp_path) -> None:
    """Round trip of /smart/plan_path on the default executor, median over repeated requests (printed)."""
    map_yaml = save_map(_box_map(), tmp_path / 'box.yaml')
    node = _node(ros, map_file=str(map_yaml), coordination=False)
    client = _client(ros)
    _call(ros, client, use_start=True, start=(0.4, 0.75), goal=(1.6, 0.75))  # warm
    rtts, cores = [], []
    for i in range(30):
        t0 = time.perf_counter()
        resp = _call(ros, client, use_start=True, start=(0.3, 0.3 + 0.02 * i), goal=(1.7, 1.2))
        rtts.append(time.perf_counter() - t0)
        assert resp.success, resp.message
        t1 = time.perf_counter()
        node.planner.plan_path(1, (0.3, 0.3 + 0.02 * i), (1.7, 1.2))
        cores.append(time.perf_counter() - t1)
    rtt, core = statistics.median(rtts) * 1e3, statistics.median(cores) * 1e3
    print(f'\nplan_path round trip, default executor: median {rtt:.2f} ms (the planner core alone {core:.2f} ms)')
    assert rtt < 500.0


def test_parameters_are_validated_at_run_time(ros, tmp_path) -> None:
    map_yaml = save_map(_box_map(), tmp_path / 'box.yaml')
    node = _node(ros, map_file=str(map_yaml))
    bad = node.set_parameters([Parameter('safety_margin', value=-0.5)])[0]
    assert not bad.successful and 'safety_margin' in bad.reason
    fixed = node.set_parameters([Parameter('map_file', value='other.yaml')])[0]
    assert not fixed.successful and 'read-only' in fixed.reason
    ok = node.set_parameters([Parameter('inflation_radius', value=0.4), Parameter('robot_speed', value=0.1)])
    assert all(r.successful for r in ok)
    assert node.planner.config.inflation_radius == 0.4 and node.planner.config.robot_speed == 0.1
    assert node.planner.map is not None, 'the map survives a parameter change'


def test_the_world_is_taken_on_demand_never_by_the_executor(ros, tmp_path) -> None:
    """No callback runs per world: the newest waits in the reader until a request takes it."""
    node = _node(ros, map_file=str(save_map(_box_map(), tmp_path / 'box.yaml')))
    ran = []
    node._world.subscription.callback = ran.append  # would record any world the executor delivered
    world_pub = ros.node.create_publisher(WorldState, WORLD, QoSProfile(depth=1))
    ros.spin_until(lambda: world_pub.get_subscription_count() > 0, what=f'the planner to subscribe {WORLD}')
    assert node._world.get() is None, 'nothing received yet'
    for frame in range(1, 6):
        msg = _world({1: (0.3, 0.75)})
        msg.frame_number = frame
        world_pub.publish(msg)
    ros.spin_until(lambda: node._world.get() is not None and node._world.get().frame_number == 5,
                   what='the newest of five worlds')
    assert node._world.get().frame_number == 5, 'read again: the same newest world'
    assert ran == [], 'the executor never ran the world subscription'
    ros.spin_until(lambda: not list(node.timers), what='the one-shot warm-up to run and leave no timer behind')
