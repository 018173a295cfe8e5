# Everything the vision node knows about the arena for one processed frame.

# stamp = capture stamp of the image this state was computed from;
# frame_id = "arena".
std_msgs/Header header
# Every robot of the robots YAML, visible or not, ordered by id.
RobotState[] robots
# Obstacle blobs (robots' footprints removed).
Obstacle[] obstacles
# True when no new camera frame arrived for `stale_after` seconds; poses are
# then the last ones seen and must not be used to decide motion.
bool stale
# Arena size along x and y of the `arena` frame, metres.
float64 arena_length
float64 arena_width
# Number of the camera frame this state comes from (counts from 1; 0 = none yet).
uint32 frame_number
# Time the vision step took for this frame, seconds (0 when stale and no frame).
float64 processing_time
# Reason.OK, or why no robot can be placed although frames come:
# Reason.CAMERA_NOT_CALIBRATED while vision's calibration is missing or wrong
# (corner markers not seen yet, an uncalibrated lens beyond the bound, the
# camera moved since it was calibrated); every robot is then not visible.
# Its /diagnostics status 'vision: calibration' says which and the fix.
uint8 reason
