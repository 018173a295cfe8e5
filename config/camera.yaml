# Default parameters of the camera node (smart_camera); see docs/vision.md.
# Comments generated from the config dataclasses: python scripts/params_docs.py --write-docs
camera:
  ros__parameters:
    # http(s) snapshot URL (one GET per frame), a folder of images (or folder:PATH), a device index (0), a
    # video file or a stream URL for OpenCV VideoCapture (cv: prefix forces VideoCapture for an http MJPEG
    # stream)
    source: http://127.0.0.1:8090/snapshot.bmp
    # frames per second for HTTP and folder sources (VideoCapture sources run at their own rate) [1/s; > 0;
    # run time]
    rate: 30.0
    # header.frame_id of the images [run time]
    frame_id: camera
    # HTTP connect/read timeout [s; > 0]
    timeout: 2.0
    # replay a folder source in a loop (false: stop with an error at its end)
    loop: true
    # first retry delay of a failing source (doubled per failure) [s; > 0; run time]
    backoff_initial: 0.2
    # largest retry delay [s; > 0; run time]
    backoff_max: 5.0
    # stamp HTTP frames with the camera's X-Capture-Wall-Time header when it sends one and it agrees with our
    # clock [run time]
    use_capture_time: true
    # largest accepted difference between the camera clock and ours [s; ≥ 0; run time]
    max_clock_offset: 1.0
    # also publish each frame as JPEG (sensor_msgs/CompressedImage) on /smart/camera/image_raw/compressed, for
    # vision on another host; encoded only while something subscribes
    publish_compressed: false
    # JPEG quality of the compressed image [1–100; run time]
    jpeg_quality: 80
    # frames per second while vision in this process (camera_vision) reports the arena idle (nothing moved for
    # a second; never slower than vision can take without going stale); the full rate is back on the first
    # frame where something moves; >= rate: always rate [1/s; > 0; run time]
    idle_rate: 10.0
