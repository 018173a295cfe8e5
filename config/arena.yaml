# The arena and its calibration markers (arena frame: origin at corner 46,
# x along the long side, y to the left of x, z up; metres).
# Read by the simulator, the vision node and the planner.
arena:
  length: 2.0        # m, along x
  width: 1.5         # m, along y
  cell: 0.01         # m, occupancy-grid cell
corner_markers:
  dictionary: DICT_4X4_50
  size: 0.10         # m, side of the black square of each corner marker
  # id: [x, y] of the marker's centre in the arena frame
  positions:
    46: [0.0, 0.0]
    47: [2.0, 0.0]
    48: [2.0, 1.5]
    49: [0.0, 1.5]
camera:
  # Position of the camera's optical centre in the arena frame, measured once
  # with a tape; the vision node uses it to correct for the height of a
  # robot's marker above the floor (parallax) until a camera pose is
  # calibrated (smart calibrate pose: docs/vision.md), which replaces it.
  position: [1.0, 0.75, 2.0]
lens_board:
  # The ChArUco board of the lens calibration (smart markers prints it,
  # smart calibrate lens detects it): squares across and down, the side of a
  # square and of its marker (m), and an ArUco dictionary other than the
  # corner markers' and robots'.
  squares: [7, 5]
  square_size: 0.04
  marker_size: 0.03
  dictionary: DICT_5X5_100
