# The state of one robot's serial link and of the move it is playing,
# published by bt_bridge on /smart/robot_<id>/link (reliable, transient local,
# depth 1) whenever it changes: connect/disconnect, a move starts, a gait
# cycle (step) ends, a move ends or is preempted. The supervisor uses it to
# re-decide after every step and to pause a task while the link is down.

# stamp = time of the change.
std_msgs/Header header
# Robot id, 1-45.
uint8 robot_id
# True while the serial port is open (for Bluetooth: the rfcomm link is up).
bool connected
# sequence of the MotionCommand being played, or of the last one played
# (0 = none yet).
uint32 sequence
# Primitive being played (MotionCommand constants); STOP when idle.
uint8 primitive
# Gait cycles of `sequence` finished so far, and how many were asked for.
uint16 steps_done
uint16 steps_total
# True while a move is being played (bytes of it still to send).
bool busy
# Keyframes waiting in the link's writer queue.
uint32 queue_depth
# Bytes written to the port since the bridge started.
uint64 bytes_sent
# Times the port was reopened after it vanished.
uint32 reconnects
# Motion commands refused because the link was down.
uint32 refused
# Last I/O error on the link; empty if none.
string last_error
