# A walking command for one robot, executed by the bt_bridge as basic moves.

uint8 STOP=0
uint8 FORWARD=1
uint8 BACKWARD=2
uint8 TURN_LEFT=3
uint8 TURN_RIGHT=4

# stamp = when the command was decided (for latency measurement);
# frame_id unused.
std_msgs/Header header
# Robot id, 1-45; must be in the robots YAML or the command is ignored.
uint8 robot_id
# One of the constants above. STOP ends any running move at once and sends
# the robot's stand pose; a new primitive preempts the running one.
uint8 primitive
# Number of gait cycles (basic-move files) to play; ignored for STOP.
# 0 with a walking primitive is treated as STOP.
uint16 steps
# Sequence number chosen by the sender, echoed in logs and diagnostics; 0 = none.
uint32 sequence
