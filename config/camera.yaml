# Default parameters of the camera node (smart_camera); see docs/vision.md.
camera:
  ros__parameters:
    # http(s) snapshot URL (one GET per frame), a folder of images (or folder:PATH),
    # a device index (0), a video file or a stream URL for OpenCV's VideoCapture
    # (prefix cv: to force VideoCapture for an http MJPEG stream).
    source: http://127.0.0.1:8090/snapshot.bmp
    rate: 30.0              # frames per second for HTTP and folder sources
    frame_id: camera
    timeout: 2.0            # s, HTTP request timeout
    loop: true              # replay a folder source in a loop
    backoff_initial: 0.2    # s, first retry delay of a failing source (doubles each failure)
    backoff_max: 5.0        # s, largest retry delay
