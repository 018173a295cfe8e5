# Forty robots for the `forty` scenario (run it with config/arena_large.yaml), robots.yaml format
# of smart_common. Odd ids are four-legged (Pololu mode), even ids three-legged (Mini SSC mode).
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
  - id: 10
    kind: robot3l
    marker_id: 10
    serial_url: socket://127.0.0.1:7010
    baud: 9600
    protocol: mini_ssc
  - id: 11
    kind: robot4l
    marker_id: 11
    serial_url: socket://127.0.0.1:7011
    baud: 9600
    protocol: pololu
  - id: 12
    kind: robot3l
    marker_id: 12
    serial_url: socket://127.0.0.1:7012
    baud: 9600
    protocol: mini_ssc
  - id: 13
    kind: robot4l
    marker_id: 13
    serial_url: socket://127.0.0.1:7013
    baud: 9600
    protocol: pololu
  - id: 14
    kind: robot3l
    marker_id: 14
    serial_url: socket://127.0.0.1:7014
    baud: 9600
    protocol: mini_ssc
  - id: 15
    kind: robot4l
    marker_id: 15
    serial_url: socket://127.0.0.1:7015
    baud: 9600
    protocol: pololu
  - id: 16
    kind: robot3l
    marker_id: 16
    serial_url: socket://127.0.0.1:7016
    baud: 9600
    protocol: mini_ssc
  - id: 17
    kind: robot4l
    marker_id: 17
    serial_url: socket://127.0.0.1:7017
    baud: 9600
    protocol: pololu
  - id: 18
    kind: robot3l
    marker_id: 18
    serial_url: socket://127.0.0.1:7018
    baud: 9600
    protocol: mini_ssc
  - id: 19
    kind: robot4l
    marker_id: 19
    serial_url: socket://127.0.0.1:7019
    baud: 9600
    protocol: pololu
  - id: 20
    kind: robot3l
    marker_id: 20
    serial_url: socket://127.0.0.1:7020
    baud: 9600
    protocol: mini_ssc
  - id: 21
    kind: robot4l
    marker_id: 21
    serial_url: socket://127.0.0.1:7021
    baud: 9600
    protocol: pololu
  - id: 22
    kind: robot3l
    marker_id: 22
    serial_url: socket://127.0.0.1:7022
    baud: 9600
    protocol: mini_ssc
  - id: 23
    kind: robot4l
    marker_id: 23
    serial_url: socket://127.0.0.1:7023
    baud: 9600
    protocol: pololu
  - id: 24
    kind: robot3l
    marker_id: 24
    serial_url: socket://127.0.0.1:7024
    baud: 9600
    protocol: mini_ssc
  - id: 25
    kind: robot4l
    marker_id: 25
    serial_url: socket://127.0.0.1:7025
    baud: 9600
    protocol: pololu
  - id: 26
    kind: robot3l
    marker_id: 26
    serial_url: socket://127.0.0.1:7026
    baud: 9600
    protocol: mini_ssc
  - id: 27
    kind: robot4l
    marker_id: 27
    serial_url: socket://127.0.0.1:7027
    baud: 9600
    protocol: pololu
  - id: 28
    kind: robot3l
    marker_id: 28
    serial_url: socket://127.0.0.1:7028
    baud: 9600
    protocol: mini_ssc
  - id: 29
    kind: robot4l
    marker_id: 29
    serial_url: socket://127.0.0.1:7029
    baud: 9600
    protocol: pololu
  - id: 30
    kind: robot3l
    marker_id: 30
    serial_url: socket://127.0.0.1:7030
    baud: 9600
    protocol: mini_ssc
  - id: 31
    kind: robot4l
    marker_id: 31
    serial_url: socket://127.0.0.1:7031
    baud: 9600
    protocol: pololu
  - id: 32
    kind: robot3l
    marker_id: 32
    serial_url: socket://127.0.0.1:7032
    baud: 9600
    protocol: mini_ssc
  - id: 33
    kind: robot4l
    marker_id: 33
    serial_url: socket://127.0.0.1:7033
    baud: 9600
    protocol: pololu
  - id: 34
    kind: robot3l
    marker_id: 34
    serial_url: socket://127.0.0.1:7034
    baud: 9600
    protocol: mini_ssc
  - id: 35
    kind: robot4l
    marker_id: 35
    serial_url: socket://127.0.0.1:7035
    baud: 9600
    protocol: pololu
  - id: 36
    kind: robot3l
    marker_id: 36
    serial_url: socket://127.0.0.1:7036
    baud: 9600
    protocol: mini_ssc
  - id: 37
    kind: robot4l
    marker_id: 37
    serial_url: socket://127.0.0.1:7037
    baud: 9600
    protocol: pololu
  - id: 38
    kind: robot3l
    marker_id: 38
    serial_url: socket://127.0.0.1:7038
    baud: 9600
    protocol: mini_ssc
  - id: 39
    kind: robot4l
    marker_id: 39
    serial_url: socket://127.0.0.1:7039
    baud: 9600
    protocol: pololu
  - id: 40
    kind: robot3l
    marker_id: 40
    serial_url: socket://127.0.0.1:7040
    baud: 9600
    protocol: mini_ssc
