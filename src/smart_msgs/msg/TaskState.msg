# The state of one task case (a token run in a workflow Petri net).

uint8 RUNNING=0
uint8 PAUSED=1
uint8 DONE=2
uint8 FAILED=3
uint8 CANCELLED=4

# stamp = time of the marking change.
std_msgs/Header header
# Unique id of the case, e.g. "goto-3"; the task_id that services return.
string task_id
# Name of the Petri net the case runs in, e.g. "goto", "clear_path".
string net
# Robots taking part, ids 1-45; the first is the robot the task is for.
uint8[] robot_ids
# Current marking: places[i] holds tokens[i] tokens; places with 0 tokens
# are left out.
string[] places
uint32[] tokens
# Name of the transition that fired last; empty at the start.
string last_transition
# One of the constants above.
uint8 state
# Human-readable reason for PAUSED, FAILED or CANCELLED; empty otherwise.
string message
