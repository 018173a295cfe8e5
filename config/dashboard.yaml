# Parameters of the dashboard node (the operator's web page); see docs/dashboard.md.
# Comments generated from the config dataclasses: python scripts/params_docs.py --write-docs
dashboard:
  ros__parameters:
    # address to serve the page on; 127.0.0.1 = this host only, 0.0.0.0 = every interface; anything but
    # 127.0.0.1, ::1 or localhost needs a token
    bind_address: 127.0.0.1
    # access token (at least 16 characters): once in the URL (?token=...), then a cookie, or an Authorization:
    # Bearer header; empty = none, allowed only when bound to this host (scripts/run.sh generates one)
    token: ''
    # with a token: the page, its state and the camera without the token (commands still need it)
    public_reads: false
    # commands per second per client on average (token bucket; stops have their own); over it HTTP 429; 0 = no
    # limit [1/s; ≥ 0]
    command_rate: 10.0
    # commands a client may send at once above command_rate (bucket size) [> 0]
    command_burst: 20.0
    # HTTP port; 0 = any free port (logged: dashboard at http://...) [0–65535]
    port: 8080
    # most state pushes per second to each page [1/s; > 0]
    update_rate: 20.0
    # most camera frames per second to each page (JPEG, only while a page is open) [1/s; > 0]
    camera_rate: 5.0
    # frames wider than this are shrunk before JPEG encoding; 0 = no limit [px; ≥ 0]
    camera_max_width: 960
    # JPEG quality of the camera frames [1–100]
    jpeg_quality: 70
    # time to wait for the supervisor's answer [s; > 0]
    command_timeout: 5.0
    # fetch camera frames (JPEG/BMP) from this HTTP URL (e.g. the simulator's /snapshot.jpg) instead of
    # subscribing to image_topic; empty = use the topic
    snapshot_url: ''
    # sensor_msgs/Image topic (sensor-data QoS; bgr8, rgb8, bgra8, rgba8, mono8)
    image_topic: /smart/camera/image_raw
    # u, v image pixels of the arena corners (0,0) (L,0) (L,W) (0,W), for a tilted real camera (overrides the
    # markers); unset = a camera straight above camera.position of the arena file [px]
    # image_corners: [u0, v0, u1, v1, u2, v2, u3, v3]
    # find the arena corner markers of the arena file in the camera image and map the view with them (a tilted
    # camera); until they are found, and when false, the overhead geometry
    corner_markers: true
    # scale of the overhead view; 0 = the arena width + 0.2 m fills the image height (the simulated camera)
    # [px/m; ≥ 0]
    pixels_per_metre: 0.0
    # time without any /smart/world before "no world from vision" (whether the world is stale otherwise is
    # vision's own verdict, shown as it says) [s; > 0]
    world_timeout: 2.0
    # time a finished task stays on the page (at most 20 finished) [s; ≥ 0]
    task_keep: 30.0
    # robots YAML; empty = config/robots.yaml
    robots_file: ''
    # arena YAML; empty = config/arena.yaml
    arena_file: ''
    # folder of the task nets (PNML); empty = the source tree's nets/, else share/smart_control/nets
    nets_dir: ''
