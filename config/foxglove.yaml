# Parameters of the Foxglove live-view node (smart_record); see docs/recording.md.
# Comments generated from the config dataclasses: python scripts/params_docs.py --write-docs
foxglove:
  ros__parameters:
    # address to bind (127.0.0.1: this host only; the server has no authentication)
    host: 127.0.0.1
    # WebSocket port (0 = any free one, logged) [0–65535]
    port: 8765
    # messages buffered per client before its oldest are dropped [≥ 1]
    backlog: 16
    # regex of the topics to serve
    include: ^/smart/.*|^/diagnostics$
    # regex of topics never served (empty = none)
    exclude: ^/smart/vision/debug_image$|^/smart/recorder/
    # serve the camera images (2.7 MB each)
    images: true
    # time between look-ups of new topics [s; > 0]
    discovery_period: 1.0
