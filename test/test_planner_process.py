"""Whole-graph test of the installed `planner` executable: static map mode, plan_path, costmap, bad map file."""

from __future__ import annotations

from pathlib import Path
import subprocess
import sys

from nav_msgs.msg import OccupancyGrid
import numpy as np
import pytest
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

from smart_common.topics import COSTMAP, PLAN_PATH
from smart_msgs.srv import PlanPath
from smart_planner.grid import GridMap

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / 'src' / 'smart_planner' / 'test'))
from planner_maps import save_map  # the planner tests' map writer (found through the line above)

pytestmark = pytest.mark.graph


def test_planner_process_static_map(graph, ros, tmp_path) -> None:
    obstacle = np.zeros((150, 200), dtype=bool)
    obstacle[40:110, 95:105] = True
    map_yaml = save_map(GridMap(obstacle, 0.01), tmp_path / 'box.yaml')
    graph.start('planner', ['planner', '--ros-args', '-p', f'map_file:={map_yaml}'],
                topics=[COSTMAP], services=[PLAN_PATH])
    latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)
    costmaps: list[OccupancyGrid] = []
    ros.node.create_subscription(OccupancyGrid, COSTMAP, costmaps.append, latched)
    client = ros.node.create_client(PlanPath, PLAN_PATH)
    ros.spin_until(client.service_is_ready, timeout=20.0, what=PLAN_PATH)
    req = PlanPath.Request()
    req.robot_id = 1
    req.use_start = True
    req.start.x, req.start.y = 0.4, 0.75
    req.goal.x, req.goal.y = 1.6, 0.75
    future = client.call_async(req)
    ros.spin_until(future.done, timeout=20.0, what='the plan_path response')
    resp = future.result()
    assert resp.success, resp.message
    assert resp.path.header.frame_id == 'arena' and len(resp.path.poses) >= 3 and resp.length > 1.2
    ros.spin_until(lambda: costmaps, timeout=10.0, what=COSTMAP)
    assert max(costmaps[-1].data) == 100


def test_planner_process_refuses_a_bad_map_file(tmp_path) -> None:
    bad = tmp_path / 'broken.yaml'
    bad.write_text('image: broken.pgm\nresolution: -1\norigin: [0, 0, 0]\n')
    proc = subprocess.run(['planner', '--ros-args', '-p', f'map_file:={bad}'], capture_output=True, text=True,
                          timeout=60)
    assert proc.returncode != 0
    out = proc.stdout + proc.stderr
    assert 'broken.yaml' in out and 'resolution must be > 0' in out
