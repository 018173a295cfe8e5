# Why a request was refused or a goal ended: the `reason` field of every
# service response and action result of SMART carries one of these constants.
# Clients (gateway, dashboard, CLI) act on the constant, never on the message
# text (docs/gateway.md maps them to legacy status digits).

# Accepted, or ended as asked.
uint8 OK=0
# No robot with this id in the robots file.
uint8 UNKNOWN_ROBOT=1
# The goal lies outside the arena.
uint8 OUT_OF_ARENA=2
# The goal lies inside an (inflated) obstacle.
uint8 GOAL_IN_OBSTACLE=3
# The planner found no path.
uint8 NO_PATH=4
# The camera does not see the robot.
uint8 NOT_VISIBLE=5
# The robot's serial link is down.
uint8 LINK_DOWN=6
# The world is stale (no fresh camera frames).
uint8 WORLD_STALE=7
# The robot (or the service) is busy and the request does not preempt.
uint8 BUSY=8
# A request field is out of range, not finite, or malformed.
uint8 BAD_ARGUMENT=9
# No task net of that name is loaded.
uint8 UNKNOWN_TASK=10
# A newer goal or task for the same robot took over.
uint8 PREEMPTED=11
# Cancelled by a client (cancel request, /smart/stop).
uint8 CANCELLED=12
# The task ran and failed (the message says where).
uint8 TASK_FAILED=13
# A task net was refused at load (not a WF-net, unsound, bad labels).
uint8 INVALID_NET=14
# The supervisor is not ready (no world yet, or starting up).
uint8 NOT_READY=15
# The camera's calibration is missing or wrong while frames come: corner
# markers not seen, a lens without intrinsics that bends the floor beyond the
# bound, or the camera moved since it was calibrated (vision's /diagnostics
# status 'vision: calibration' says which; ~/calibrate clears a moved camera).
uint8 CAMERA_NOT_CALIBRATED=16

# A Reason value on its own, for topics that need one.
uint8 code
