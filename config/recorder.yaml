# Parameters of the recorder node (smart_record); see docs/recording.md.
# Comments generated from the config dataclasses: python scripts/params_docs.py --write-docs
recorder:
  ros__parameters:
    # the recording's folder (must not exist; a later recording of the same run gets -2, -3, ...); empty =
    # none, start refuses
    output: ''
    # start recording at once
    autostart: true
    # end the node on a disk error (the smart record command)
    exit_on_error: false
    # regex of the topics to record
    include: ^/smart/.*|^/diagnostics$
    # regex of topics never recorded (empty = none)
    exclude: ^/smart/vision/debug_image$|^/smart/recorder/
    # time between look-ups of new topics [s; > 0]
    discovery_period: 0.5
    # camera images: none, jpeg (CompressedImage) or raw (Image) [none, jpeg, raw]
    images: jpeg
    # images kept per second, 0 = every frame [1/s; ≥ 0]
    image_rate: 0.0
    # JPEG quality of recorded images [1–100]
    jpeg_quality: 90
    # messages (other than images) the write queue holds [≥ 1]
    queue_messages: 2000
    # size of the write queue [MB; > 0]
    queue_mb: 64.0
    # camera images waiting to be encoded and written [≥ 1]
    image_queue: 8
