# Default parameters of the vision node (smart_vision); see docs/vision.md.
vision:
  ros__parameters:
    robots_file: ''             # empty = config/robots.yaml of the repository
    arena_file: ''              # empty = config/arena.yaml of the repository
    calibration_file: ''        # empty = $ROS_HOME/smart/vision_calibration.yaml (~/.ros/...)
    intrinsics_file: ''         # OpenCV camera YAML (camera_matrix, distortion_coefficients); empty = none
    dictionary: DICT_4X4_50
    stale_after: 0.3            # s without a frame before /smart/world says stale (robots stop within 0.5 s)
    detect_scale: 0.5           # find markers on the half-size image, refine corners at full size (1 = off)
    full_scan_every: 30         # periodic full-resolution scan (also whenever a marker is lost); 0 = no periodic
    segmentation_mode: dark     # dark (dark on light floor) | hsv
    dark_ratio: 0.6             # obstacle when darker than this fraction of the local floor
    background_window: 0.45     # m, window of the local floor brightness (larger than any obstacle)
    hsv_lower: [0, 0, 0]        # hsv mode: H (0-180), S, V lower bound
    hsv_upper: [180, 255, 80]   # hsv mode: upper bound
    min_obstacle_area: 0.0004   # m², smaller blobs are noise
    footprint_margin: 0.015     # m added to each robot's footprint radius before clearing it
    track_gate: 0.05            # m, largest jump of a tracked obstacle between frames
    track_max_missed: 5         # frames an obstacle track survives unseen
    map_confirm_frames: 2       # a map cell flips only after this many frames in a row disagree (1 = off)
