"""What every part of SMART reads, with no ROS: the robots file and robot kinds, the robot model
(kinematics, gait, Pololu protocols, basic moves, calibration), the arena file, config discovery
and the shared enums."""
