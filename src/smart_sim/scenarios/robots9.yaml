# Nine robots for the `nine` scenario and benchmarks (robots.yaml format of smart_common).
# Odd ids are four-legged (Pololu mode), even ids three-legged (Mini SSC mode).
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
  - id: 3
    kind: robot4l
    marker_id: 3
    serial_url: socket://127.0.0.1:7003
    baud: 9600
    protocol: pololu
  - id: 4
    kind: robot3l
    marker_id: 4
    serial_url: socket://127.0.0.1:7004
    baud: 9600
    protocol: mini_ssc
  - id: 5
    kind: robot4l
    marker_id: 5
    serial_url: socket://127.0.0.1:7005
    baud: 9600
    protocol: pololu
  - id: 6
    kind: robot3l
    marker_id: 6
    serial_url: socket://127.0.0.1:7006
    baud: 9600
    protocol: mini_ssc
  - id: 7
    kind: robot4l
    marker_id: 7
    serial_url: socket://127.0.0.1:7007
    baud: 9600
    protocol: pololu
  - id: 8
    kind: robot3l
    marker_id: 8
    serial_url: socket://127.0.0.1:7008
    baud: 9600
    protocol: mini_ssc
  - id: 9
    kind: robot4l
    marker_id: 9
    serial_url: socket://127.0.0.1:7009
    baud: 9600
    protocol: pololu
