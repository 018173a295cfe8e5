# Parameters of the planner node (smart_planner); see docs/planner.md.
# Comments generated from the config dataclasses: python scripts/params_docs.py --write-docs
planner:
  ros__parameters:
    # robots YAML (ids, kinds; footprint radii come from the kinds); empty = config/robots.yaml
    robots_file: ''
    # arena YAML (length, width): goals outside it are refused, cells outside are obstacles; empty =
    # config/arena.yaml
    arena_file: ''
    # Nav2 map_server YAML (+ PGM/PNG): static map instead of /smart/map; empty = subscribe to /smart/map
    map_file: ''
    # /smart/map cells with occupancy at or above this are obstacles [0–100; run time]
    occupied_threshold: 65
    # footprint radius of a robot whose kind gives none [m; ≥ 0; run time]
    default_robot_radius: 0.08
    # added to the robot radius: impassable zone round obstacles, distance kept between robots [m; ≥ 0; run
    # time]
    safety_margin: 0.02
    # distance from an obstacle where the inflation cost reaches 0 [m; ≥ 0; run time]
    inflation_radius: 0.3
    # exponential decay of the inflation cost (Nav2) [1/m; ≥ 0; run time]
    cost_scaling_factor: 10.0
    # cell travel cost = 1 + multiplier * cost / 252 (Smac 2D) [≥ 0; run time]
    cost_travel_multiplier: 2.0
    # the edge of the map counts as an obstacle (robots stay inside the arena) [run time]
    border_is_obstacle: true
    # cells of unknown occupancy (-1) are obstacles [run time]
    unknown_is_obstacle: false
    # line-of-sight simplification of the A* path into waypoints [run time]
    simplify: true
    # time new paths around the other robots' reserved paths (waits) [run time]
    coordination: true
    # nominal walking speed used for the timing of paths [m/s; > 0; run time]
    robot_speed: 0.05
    # sampling step of the timing along a path; 0 = one map cell [m; ≥ 0; run time]
    coordination_step: 0.0
    # time a reserved path stays in the table after its planned end [s; ≥ 0; run time]
    reservation_hold: 5.0
