"""Every smart_msgs interface round-trips through a publisher/subscriber or a service, in process."""

from __future__ import annotations

import pytest


def _sample_messages():
    from builtin_interfaces.msg import Time
    from geometry_msgs.msg import Point32, Polygon, Pose2D, PoseStamped

    from smart_msgs.msg import MotionCommand, Obstacle, RobotLink, RobotState, TaskState, WorldState

    robot = RobotState(id=3, kind='robot3l', marker_id=3, pose=Pose2D(x=0.5, y=0.25, theta=-1.0), visible=True,
                       last_seen=Time(sec=12, nanosec=5))
    obstacle = Obstacle(id=7, pose=Pose2D(x=1.0, y=0.7, theta=0.3), size_x=0.1, size_y=0.2, area=0.02,
                        outline=Polygon(points=[Point32(x=0.875, y=0.625), Point32(x=1.125, y=0.625),
                                                Point32(x=1.125, y=0.75)]))
    world = WorldState(robots=[robot], obstacles=[obstacle], stale=True, arena_length=2.0, arena_width=1.5,
                       frame_number=42, processing_time=0.004)
    world.header.frame_id = 'arena'
    motion = MotionCommand(robot_id=2, primitive=MotionCommand.TURN_LEFT, steps=3, sequence=9)
    task = TaskState(task_id='goto-1', net='goto', robot_ids=[1, 2], places=['walking'], tokens=[1],
                     last_transition='send_move', state=TaskState.PAUSED, message='world stale')
    link = RobotLink(robot_id=1, connected=True, sequence=4, primitive=MotionCommand.FORWARD, steps_done=1,
                     steps_total=2, busy=True, queue_depth=5, bytes_sent=1234, reconnects=1, refused=2,
                     last_error='port vanished')
    del PoseStamped
    return [robot, obstacle, world, motion, task, link]


def test_motion_constants():
    from smart_msgs.msg import MotionCommand

    assert (MotionCommand.STOP, MotionCommand.FORWARD, MotionCommand.BACKWARD, MotionCommand.TURN_LEFT,
            MotionCommand.TURN_RIGHT) == (0, 1, 2, 3, 4)


@pytest.mark.parametrize('index', range(6))
def test_message_round_trip(ros, index):
    from rclpy.qos import QoSProfile

    msg = _sample_messages()[index]
    received = []
    topic = f'/smart_test/roundtrip_{index}'
    ros.node.create_subscription(type(msg), topic, received.append, QoSProfile(depth=10))
    pub = ros.node.create_publisher(type(msg), topic, QoSProfile(depth=10))
    ros.spin_until(lambda: pub.get_subscription_count() > 0, 10, 'the subscription to match')
    pub.publish(msg)
    ros.spin_until(lambda: received, 10, f'{type(msg).__name__} to arrive')
    assert received[0] == msg


def _service_cases():
    from geometry_msgs.msg import Pose2D, PoseStamped

    from smart_msgs.msg import WorldState
    from smart_msgs.srv import FreeRide, GetWorldState, MoveTo, PlanPath, RunTask, Stop

    path_pose = PoseStamped()
    path_pose.pose.position.x = 1.25
    plan_res = PlanPath.Response(success=True, message='ok', length=1.5)
    plan_res.path.header.frame_id = 'arena'
    plan_res.path.poses = [path_pose]
    return [
        (MoveTo, MoveTo.Request(robot_id=1, x=0.5, y=0.25), MoveTo.Response(accepted=True, message='ok', task_id='t1')),
        (Stop, Stop.Request(robot_id=0), Stop.Response(ok=True, message='stopped all')),
        (FreeRide, FreeRide.Request(robot_id=2, primitive=1, steps=5),
         FreeRide.Response(accepted=False, message='link down')),
        (RunTask, RunTask.Request(name='clear_path', robot_ids=[2, 1], x=1.0, y=0.5),
         RunTask.Response(accepted=True, message='started', task_id='c1')),
        (PlanPath, PlanPath.Request(robot_id=1, use_start=True, start=Pose2D(x=0.1, y=0.1), goal=Pose2D(x=1.0, y=1.0)),
         plan_res),
        (GetWorldState, GetWorldState.Request(), GetWorldState.Response(valid=True, world=WorldState(frame_number=3))),
    ]


@pytest.mark.parametrize('index', range(6))
def test_service_round_trip(ros, index):
    srv_type, request, response = _service_cases()[index]
    seen = []

    def handle(req, res):
        seen.append(req)
        return response

    name = f'/smart_test/service_{index}'
    ros.node.create_service(srv_type, name, handle)
    client = ros.node.create_client(srv_type, name)
    ros.spin_until(client.service_is_ready, 10, 'the service')
    future = client.call_async(request)
    ros.spin_until(future.done, 10, 'the response')
    assert seen == [request]
    assert future.result() == response
