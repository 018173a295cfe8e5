cmake_minimum_required(VERSION 3.8)
project(smart_msgs)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(builtin_interfaces REQUIRED)
find_package(std_msgs REQUIRED)
find_package(geometry_msgs REQUIRED)
find_package(nav_msgs REQUIRED)
find_package(action_msgs REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/RobotState.msg"
  "msg/Obstacle.msg"
  "msg/WorldState.msg"
  "msg/MotionCommand.msg"
  "msg/TaskState.msg"
  "msg/RobotLink.msg"
  "msg/Reason.msg"
  "msg/TaskNets.msg"
  "srv/MoveTo.srv"
  "srv/Stop.srv"
  "srv/FreeRide.srv"
  "srv/RunTask.srv"
  "srv/PlanPath.srv"
  "srv/GetWorldState.srv"
  "srv/LoadTask.srv"
  "srv/PlanCosts.srv"
  "action/Navigate.action"
  "action/RunTask.action"
  DEPENDENCIES builtin_interfaces std_msgs geometry_msgs nav_msgs action_msgs
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()
