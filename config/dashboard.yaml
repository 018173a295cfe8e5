# Parameters of the dashboard node (the operator's web page); see docs/dashboard.md.
dashboard:
  ros__parameters:
    bind_address: 127.0.0.1   # loopback only; 0.0.0.0 opens the page to the network
    port: 8080
    update_rate: 20.0         # most state pushes per second to each page
    camera_rate: 5.0          # most camera frames per second to each page (JPEG, only while a page is open)
    camera_max_width: 960     # px; wider frames are shrunk before encoding
    jpeg_quality: 70
    command_timeout: 5.0      # s to wait for the supervisor's answer
    snapshot_url: ''          # e.g. http://127.0.0.1:8090/snapshot.jpg to show the simulator's camera directly
    image_topic: /smart/camera/image_raw
    corner_markers: true      # map the view with the arena's corner markers once the camera shows them
    pixels_per_metre: 0.0     # 0 = the arena width + 0.2 m fills the image height (the simulated camera)
    camera_stale_after: 2.0
    world_stale_after: 2.0
    task_keep: 30.0           # s a finished task stays listed
    robots_file: ''           # '' = config/robots.yaml
    arena_file: ''            # '' = config/arena.yaml
    nets_dir: ''              # '' = share/smart_control/nets
    # image_corners: [u0, v0, u1, v1, u2, v2, u3, v3]  # arena corners in the image, for a tilted real camera
