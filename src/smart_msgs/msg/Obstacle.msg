# One obstacle blob seen by the vision node, in the `arena` frame.

# Tracking id, stable from frame to frame while the blob stays in view; never 0.
uint32 id
# Centre of the blob's minimum-area rectangle (metres) and that rectangle's
# orientation theta (radians, counter-clockwise from +x).
geometry_msgs/Pose2D pose
# Side lengths of the minimum-area rectangle along its own x and y, metres.
float64 size_x
float64 size_y
# Area of the blob on the floor, square metres.
float64 area
# Outline of the blob on the floor (z = 0), metres, counter-clockwise.
geometry_msgs/Polygon outline
