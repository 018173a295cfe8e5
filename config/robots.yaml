# The robots of the SMART arena, one entry per robot. The same file is read
# by bt_bridge (serial links), the simulated arena (bodies and endpoints),
# vision (marker ids), the planner (footprints) and the supervisor.
# `kind` names a robot description shipped in smart_common
# (config/<kind>.yaml: legs, servo channels and calibration, gait).
# Fields (docs/robot_model.md): id 1-45 (the legacy gateway reaches 1-9), kind robot4l|robot3l, marker_id
# (ArUco DICT_4X4_50, 0-45), serial_url (anything serial.serial_for_url opens:
# /dev/rfcomm0, /dev/ttyUSB0, socket://host:port), baud, protocol
# mini_ssc|pololu|maestro; optional at_script (lines sent on connect, e.g.
# ["AT", "AT*AMBR=9600"]) and calibration (per-channel overrides, e.g.
# {4: {neutral_us: 1490}}).
robots:
  - id: 1
    kind: robot4l
    marker_id: 1
    serial_url: socket://127.0.0.1:7001
    baud: 9600
    protocol: pololu
  - id: 2
    kind: robot3l
    marker_id: 2
    serial_url: socket://127.0.0.1:7002
    baud: 9600
    protocol: mini_ssc
