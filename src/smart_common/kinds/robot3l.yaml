# Robot description of the three-legged SMART robot (kind robot3l).
# Same conventions as robot4l.yaml; see docs/robot_model.md.
kind: robot3l
body_radius: 0.08
body_height: 0.11
footprint_radius: 0.14
marker_size: 0.08
marker_height: 0.11
marker_quiet_zone: 0.0134
leg_geometry:
  l1: 0.04
  l2: 0.01
  l3: 0.04
joint_limits:
  hip: [-1.0471975511965976, 1.0471975511965976]
  knee: [-1.0471975511965976, 1.0471975511965976]
  ext: [0.0, 0.10]
legs:
  - name: front_left
    mount: [0.035, 0.060622, 0.08]
    yaw_deg: 60
    channels: {hip: 0, knee: 1, ext: 2}
  - name: rear
    mount: [-0.07, 0.0, 0.08]
    yaw_deg: 180
    channels: {hip: 3, knee: 4, ext: 5}
  - name: front_right
    mount: [0.035, -0.060622, 0.08]
    yaw_deg: 300
    channels: {hip: 6, knee: 7, ext: 8}
calibration:
  defaults:
    hip:  {neutral_us: 1500, scale: 636.6198, direction: 1, zero: 0.0, min_us: 800, max_us: 2200}
    knee: {neutral_us: 1500, scale: 636.6198, direction: 1, zero: 0.0, min_us: 800, max_us: 2200}
    ext:  {neutral_us: 1000, scale: 10000.0, direction: 1, zero: 0.0, min_us: 1000, max_us: 2000}
  channels:
    6: {direction: -1}
    7: {direction: -1}
gait:
  cycle_time: 1.8          # s
  keyframes_per_cycle: 60  # 30 ms each: 27 B Mini SSC pose = 28 ms at 9600 baud
  step_length: 0.04
  turn_angle: 0.30
  lift_height: 0.02
  swing_fraction: 0.25     # one leg swings at a time; all three down 25 % of the cycle
  phase_order: [front_left, front_right, rear]
  stand_reach: 0.04
  knee: forward
  start_phase: 0.43333333 # cycle start in the leg timing (fraction); least slide from stand (test_gait.py)
