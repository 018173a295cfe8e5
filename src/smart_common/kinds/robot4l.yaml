# Robot description of the four-legged SMART robot (kind robot4l).
# Body frame: origin = robot centre on the floor, x = heading, y left, z up.
# Lengths in m, angles of mounts in degrees (yaw_deg: direction the leg points
# to, counter-clockwise from the heading). Read by smart_common.robot_config;
# see docs/robot_model.md for every field.
kind: robot4l
body_radius: 0.08          # round body, seen from above
body_height: 0.12          # top plate above the floor
footprint_radius: 0.14     # circle around the centre containing body and legs while walking
marker_size: 0.08          # side of the marker's black square (4x4 + border = 6 cells)
marker_height: 0.12        # marker plane above the floor (on the top plate)
marker_quiet_zone: 0.0134  # white margin around the black square (one cell)
leg_geometry:              # shared by every leg unless a leg overrides it
  l1: 0.04                 # hip -> knee, horizontal, along the leg
  l2: 0.01                 # hip -> knee, vertical drop
  l3: 0.04                 # knee -> foot at ext = 0
joint_limits:
  hip: [-1.0471975511965976, 1.0471975511965976]    # rad, +-pi/3
  knee: [-1.0471975511965976, 1.0471975511965976]   # rad, +-pi/3
  ext: [0.0, 0.10]                                  # m
legs:
  - name: front_left
    mount: [0.049497, 0.049497, 0.08]
    yaw_deg: 45
    channels: {hip: 0, knee: 1, ext: 2}
  - name: rear_left
    mount: [-0.049497, 0.049497, 0.08]
    yaw_deg: 135
    channels: {hip: 3, knee: 4, ext: 5}
  - name: rear_right
    mount: [-0.049497, -0.049497, 0.08]
    yaw_deg: 225
    channels: {hip: 6, knee: 7, ext: 8}
  - name: front_right
    mount: [0.049497, -0.049497, 0.08]
    yaw_deg: 315
    channels: {hip: 9, knee: 10, ext: 11}
# pulse_us = neutral_us + direction * scale * (q - zero); limits min_us..max_us.
calibration:
  defaults:
    hip:  {neutral_us: 1500, scale: 636.6198, direction: 1, zero: 0.0, min_us: 800, max_us: 2200}   # us/rad
    knee: {neutral_us: 1500, scale: 636.6198, direction: 1, zero: 0.0, min_us: 800, max_us: 2200}   # us/rad
    ext:  {neutral_us: 1000, scale: 10000.0, direction: 1, zero: 0.0, min_us: 1000, max_us: 2000}   # us/m
  channels:                # per-channel differences from the defaults (mirrored servos, trims)
    6: {direction: -1}
    7: {direction: -1}
    9: {direction: -1}
    10: {direction: -1}
    4: {neutral_us: 1510}
gait:
  cycle_time: 1.92         # s per gait cycle (one basic move)
  keyframes_per_cycle: 24  # 80 ms each: 72 B Pololu-mode pose = 75 ms at 9600 baud
  step_length: 0.05        # m the body advances per FORWARD/BACKWARD cycle
  turn_angle: 0.35         # rad the body turns per TURN_LEFT/TURN_RIGHT cycle
  lift_height: 0.02        # m, swing apex above the floor
  swing_fraction: 0.25     # part of the cycle each leg swings
  phase_order: [rear_left, front_left, rear_right, front_right]  # swing order, equal phase gaps
  stand_reach: 0.04        # m, horizontal hip-axis -> foot distance at stand
  knee: forward            # IK configuration used by the gait
  start_phase: 0.25       # cycle start in the leg timing (fraction); least slide from stand (test_gait.py)
