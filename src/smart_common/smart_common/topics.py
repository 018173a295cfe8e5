"""The names of SMART's ROS interfaces (DESIGN.md, "Topics", "Services", "Actions"): one place.

Every node, client, bench and test takes a name from here instead of writing
the string again, so a rename is one edit and a typo is an AttributeError
rather than a topic nobody publishes. Pure: no rclpy.
"""

from __future__ import annotations

NAMESPACE = '/smart'

# --- topics -------------------------------------------------------------------
IMAGE = '/smart/camera/image_raw'
IMAGE_COMPRESSED = '/smart/camera/image_raw/compressed'
WORLD = '/smart/world'
MAP = '/smart/map'
COSTMAP = '/smart/costmap'
TASKS = '/smart/tasks'
TASK_NETS = '/smart/task_nets'
VISION_DEBUG_IMAGE = '/smart/vision/debug_image'
RECORDER_STATUS = '/smart/recorder/status'
DIAGNOSTICS = '/diagnostics'
CLOCK = '/clock'

# --- services -----------------------------------------------------------------
MOVE_TO = '/smart/move_to'
STOP = '/smart/stop'
FREE_RIDE = '/smart/free_ride'
RUN_TASK = '/smart/run_task'
PLAN_PATH = '/smart/plan_path'
PLAN_COSTS = '/smart/plan_costs'
WORLD_STATE = '/smart/world_state'
LOAD_TASK = '/smart/load_task'
RECORDER_START = '/smart/recorder/start'
RECORDER_STOP = '/smart/recorder/stop'

# --- actions ------------------------------------------------------------------
NAVIGATE = '/smart/navigate'
TASK = '/smart/task'

# Per-robot topics: /smart/robot_<id>/<leaf>.
MOTION = 'motion'
LINK = 'link'
PATH = 'path'


def robot_topic(robot_id: int, leaf: str) -> str:
    """``/smart/robot_<id>/<leaf>``, e.g. ``robot_topic(3, MOTION)`` → ``/smart/robot_3/motion``."""
    return f'{NAMESPACE}/robot_{int(robot_id)}/{leaf}'


def robot_prefix(robot_id: int) -> str:
    """``/smart/robot_<id>``: the namespace of one robot's topics."""
    return f'{NAMESPACE}/robot_{int(robot_id)}'
