# Parameters of the replay node (smart_record); see docs/recording.md.
# Comments generated from the config dataclasses: python scripts/params_docs.py --write-docs
replay:
  ros__parameters:
    # the recording's folder (empty or not a recording: the node does not start)
    bag: ''
    # speed, 1 = as recorded [> 0]
    rate: 1.0
    # time into the recording to start at [s; ≥ 0]
    start: 0.0
    # topics to replay (unset = all); naming the raw camera topic replays a JPEG recording's images decoded
    # topics: [/smart/camera/image_raw]
    # time to wait for a subscriber of every topic before the first message [s; ≥ 0]
    wait_for_subscribers: 0.0
    # end the node after the last message (false: stay up, as a part of scripts/run.sh --replay)
    exit_when_done: true
