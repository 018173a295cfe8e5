"""Vision node: ArUco robot poses, arena calibration, obstacle occupancy grid."""
