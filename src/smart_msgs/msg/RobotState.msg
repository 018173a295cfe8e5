# One robot as the vision node sees it, in the `arena` frame.

# Robot id, 1-45 (the legacy gateway addresses 1-9 only); 0 is never a robot.
uint8 id
# Robot kind from the robots YAML: "robot4l" or "robot3l"; empty if unknown.
string kind
# ArUco marker id on the robot's top (DICT_4X4_50 by default).
uint16 marker_id
# Position of the robot's centre on the floor, metres, and heading theta in
# radians, counter-clockwise from +x of the `arena` frame, in (-pi, pi].
# Meaningless (all 0) while `visible` is false and the robot was never seen.
geometry_msgs/Pose2D pose
# True when the robot's marker was found in the frame this state comes from.
bool visible
# Capture stamp of the last frame in which the robot was seen; 0 = never seen.
builtin_interfaces/Time last_seen
