# Robots of a real lab (see config/my_lab.yaml and docs/hardware.md).
# Each robot's ConnectBlue OEMSPA adapter is paired and bound to an rfcomm
# device; the Pololu controller behind it runs at 9600 baud.
robots:
  - id: 1
    kind: robot4l
    marker_id: 1
    serial_url: /dev/rfcomm0
    baud: 9600
    protocol: pololu
  - id: 2
    kind: robot3l
    marker_id: 2
    serial_url: /dev/rfcomm1
    baud: 9600
    protocol: mini_ssc
