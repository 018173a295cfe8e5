# Parameters of the planner node (smart_planner); see docs/planner.md.
planner:
  ros__parameters:
    robots_file: ''            # empty = config/robots.yaml (footprint radii from the robot kinds)
    arena_file: ''             # empty = config/arena.yaml (goals outside the arena are refused)
    map_file: ''               # Nav2 map_server YAML for a static map; empty = subscribe to /smart/map
    occupied_threshold: 65     # /smart/map occupancy (0-100) at or above which a cell is an obstacle
    default_robot_radius: 0.08 # m, for a robot whose kind gives no footprint radius
    safety_margin: 0.02        # m, robot radius + margin = impassable zone; also kept between robots
    inflation_radius: 0.30     # m from an obstacle where the inflation cost reaches 0
    cost_scaling_factor: 10.0  # 1/m, exponential decay of the inflation cost (Nav2)
    cost_travel_multiplier: 2.0  # cell travel cost = 1 + multiplier * cost / 252
    border_is_obstacle: true   # the arena's edge is an obstacle
    unknown_is_obstacle: false # unknown cells (-1) are free
    simplify: true             # line-of-sight simplification into waypoints
    coordination: true         # time plans around other robots' reserved plans
    robot_speed: 0.05          # m/s, nominal walking speed for the timing
    coordination_step: 0.0     # m, 0 = one map cell
    reservation_hold: 5.0      # s a plan stays reserved after its planned end
