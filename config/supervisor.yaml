# Parameters of the supervisor node (smart_control); see docs/supervisor.md.
supervisor:
  ros__parameters:
    robots_file: ''                 # robots YAML (ids, kinds); empty = config/robots.yaml of the repository or share/
    arena_file: ''                  # arena YAML (length, width): goals outside are refused; empty = config/arena.yaml
    nets_dir: ''                    # folder of the task nets (*.pnml); empty = share/smart_control/nets
    timer_period: 0.1               # s between timeout checks
    latency_log_every: 50           # log the decision latency median/p95 every this many decisions (0 = only at exit)
    decision_log: ''                # CSV file: one line per motion command decided on a world (docs/latency.md); empty = off
    arrival_tolerance: 0.03         # m, the final waypoint is reached within this distance
    waypoint_tolerance: 0.0         # m, intermediate waypoints are passed within this; 0 = max(arrival, step length)
    heading_slack: 0.02             # rad, heading tolerance = turn angle per step / 2 + this
    steps_per_decision: 1           # gait cycles per walking decision
    max_forward_steps: 1            # up to this many forward cycles in one command when far and aligned (1 = every step)
    step_timeout: 8.0               # s beyond cycle time x steps for the bridge to report a move done
    world_timeout: 1.0              # s without a WorldState that count as "world stale"
    invisible_grace: 0.3            # s a robot may be unseen before its case pauses ("robot not visible")
    pause_timeout: 10.0             # s a paused case waits before it fails with the reason
    safety_distance: 0.3            # m, robot centres are never brought closer than this by a step
    collision_margin: 0.12          # m, a collision case starts at safety_distance + this
    release_margin: 0.2             # m, the pair is re-armed (and the waiting robot released) beyond safety_distance + this
    replan_interval: 2.0            # s between replans of a blocked case
    plan_retries: 5                 # failed replans of a running case before it fails with "no path"
    retry_delay: 2.0                # s between those replans
    blocked_lookahead: 0.3          # m of the remaining path checked for new obstacles
    blocked_clearance: 0.05         # m, the path is blocked when it passes closer than this to an obstacle
    goal_obstacle_margin: -1.0      # m, a goal this close to an obstacle is refused; < 0 = the robot footprint radius
    clear_path_margin: 0.05         # m, clear_path: corridor half width = A's radius + this; the obstacle clears it by this
    clear_path_clearance: 0.04      # m, clear_path: the helper's gap behind the obstacle before pushing
    back_off_distance: 0.08         # m, clear_path: the helper walks backwards this far after the push
    system_publish_period: 0.5      # s between TaskStates of the example1 system case
    plan_timeout: 10.0              # s for /smart/plan_path to answer
    plan_speed: 0.05                # m/s the planner's timed waypoints assume (the planner's robot_speed)
    keepalive_period: 1.0           # s between republishes of a walking command while it plays (bridge keep-alive; 0 = off)
