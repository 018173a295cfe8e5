# Default parameters of the vision node (smart_vision); see docs/vision.md.
# Comments generated from the config dataclasses: python scripts/params_docs.py --write-docs
vision:
  ros__parameters:
    # robots YAML (marker ids, kinds: marker size and height, footprint); empty = config/robots.yaml of the
    # repository
    robots_file: ''
    # arena YAML (size, grid cell, corner markers, camera position); empty = config/arena.yaml of the
    # repository
    arena_file: ''
    # where the homography is saved and reloaded; empty = $ROS_HOME/smart/vision_calibration.yaml (~/.ros/...)
    calibration_file: ''
    # lens intrinsics: a ROS camera_info YAML (smart calibrate lens writes it) or OpenCV's FileStorage YAML
    # (camera_matrix, distortion_coefficients); empty = camera_info.yaml beside the calibration file if it is
    # there, else no lens model
    intrinsics_file: ''
    # the camera's pose in the arena frame (position, rotation, reprojection error), written by ~/calibrate
    # when there are lens intrinsics, read at start; empty = camera_pose.yaml beside the calibration file
    camera_pose_file: ''
    # largest floor error the lens check may find (95th percentile over the arena; the radial distortion the
    # corner markers show, against the homography in use) before the lens counts as uncalibrated and no robot
    # is placed (world reason CAMERA_NOT_CALIBRATED) [m; > 0]
    max_lens_error: 0.01
    # how far (mean over its corners) a corner marker may move in the image from where it was at calibration;
    # beyond, the camera counts as moved (confirmed on the next look): no robot is placed until ~/calibrate
    # [px; > 0]
    camera_moved_px: 2.0
    # ArUco dictionary of the markers (any cv2.aruco DICT_* name)
    dictionary: DICT_4X4_50
    # time without a frame before /smart/world is published with stale = true [s; > 0; run time]
    stale_after: 0.3
    # markers are found on the image shrunk by this factor, corners refined at full size (1 = off)
    detect_scale: 0.5
    # frames between whole-image scans at full resolution while a robot of the robots file is not tracked
    # (markers too small for the shrunk image); also how long a lost marker is looked for around its last
    # place; 0 = only the first frame [frames]
    full_scan_every: 30
    # frames between whole-image scans (at detect_scale) while a robot of the robots file is not tracked: a
    # robot entering is found within this many frames (sooner when the image changes where no robot is); the
    # frames between only look for the known markers in small windows; 1 = scan every frame [frames; ≥ 1]
    scan_every: 10
    # frames between whole-image scans (at detect_scale) while every robot of the robots file is tracked: they
    # report markers seen twice and unknown ids (a change of the image where no robot is scans at once); 0 =
    # never [frames; ≥ 0]
    check_every: 60
    # frames between obstacle segmentations while the image does not change outside the robots (a change is
    # segmented at once) [frames; ≥ 1]
    segment_every: 10
    # frames between change tests (the image compared with the last tested one outside the robots): a robot or
    # box put into the arena is noticed within this many frames and makes the frame a scan and a segmentation;
    # 1 = every frame [frames; ≥ 1]
    change_every: 2
    # obstacles: dark (dark on a light floor) or hsv (colour range) [dark, hsv]
    segmentation_mode: dark
    # dark mode: a cell is an obstacle below this fraction of the local floor brightness [(0, 1]]
    dark_ratio: 0.6
    # dark mode: window of the local floor brightness; larger than any obstacle [m; > 0]
    background_window: 0.45
    # hsv mode: lower H, S, V bound (OpenCV ranges: H 0-180) [0–255; 3 items]
    hsv_lower: [0, 0, 0]
    # hsv mode: upper H, S, V bound [0–255; 3 items]
    hsv_upper: [180, 255, 80]
    # smaller blobs are noise [m²; ≥ 0]
    min_obstacle_area: 0.0004
    # added to each robot's footprint radius before it is cleared from the map [m; ≥ 0]
    footprint_margin: 0.015
    # largest centre jump of a tracked obstacle between frames (at least half its size) [m]
    track_gate: 0.05
    # segmentations (see segment_every) an obstacle track survives without a blob [frames]
    track_max_missed: 5
    # raw: /smart/camera/image_raw (bgr8, shared memory on the camera's host); compressed:
    # /smart/camera/image_raw/compressed (JPEG, for vision on another host than the camera) [raw, compressed]
    image_transport: raw
    # OpenCV's worker threads in this process (cv2.setNumThreads; with camera_vision, for both nodes): 1 =
    # every OpenCV call in the calling thread, the least CPU (a tracking frame is many small calls; a pool
    # splits them for nothing); more = a whole-image scan takes less wall time [1–64]
    opencv_threads: 1
    # a map cell changes only after this many segmentations in a row disagree (a change in the image is
    # segmented on this many frames; 1 = no filter) [frames]
    map_confirm_frames: 2
