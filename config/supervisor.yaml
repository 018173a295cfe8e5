# Parameters of the supervisor node (smart_control); see docs/supervisor.md.
# Comments generated from the config dataclasses: python scripts/params_docs.py --write-docs
supervisor:
  ros__parameters:
    # robots YAML (ids, kinds); empty = config/robots.yaml of the repository or share/
    robots_file: ''
    # arena YAML (length, width): goals outside are refused; empty = config/arena.yaml
    arena_file: ''
    # folder of the task nets (*.pnml); empty = share/smart_control/nets
    nets_dir: ''
    # folders of users' task nets (*.pnml, the plan language of docs/task_nets.md), separated by ':'; loaded
    # after the shipped examples (nets/examples), a later one replaces one of the same name
    task_dirs: ''
    # time between timeout checks while a case runs, a command is kept alive or a path is awaited (the timer
    # is off otherwise) [s; > 0]
    timer_period: 0.1
    # time without a fresh world (new frame, not stale) after which the supervisor treats the world as stale
    # by itself, without waiting for vision's stale flag (a safety stop under CPU load); counted from the
    # capture stamp when the clocks agree, at least 0.15 s after the arrival; 0 = off [s; ≥ 0]
    fresh_timeout: 0.35
    # log the decision latency median/p95 every this many decisions (0 = only at exit) [≥ 0]
    latency_log_every: 50
    # time the world is still followed after everything became quiet (no case but the system case, no command
    # kept alive, no path or goal pending); then it is only sampled [s; ≥ 0]
    follow_linger: 2.0
    # CSV file to append a line to per motion command decided on a world (robot, sequence, primitive, steps,
    # world frame, its capture stamp, the decision stamp; docs/latency.md); empty = off
    decision_log: ''
    # the final waypoint is reached within this distance [m; > 0; run time]
    arrival_tolerance: 0.03
    # intermediate waypoints are passed within this; 0 = max(arrival, step length) [m; run time]
    waypoint_tolerance: 0.0
    # heading tolerance = turn angle per step / 2 + this [rad; run time]
    heading_slack: 0.02
    # gait cycles per walking decision [≥ 1; run time]
    steps_per_decision: 1
    # up to this many forward cycles in one command when far and aligned (1 = re-decide every step) [≥ 1; run
    # time]
    max_forward_steps: 1
    # time beyond the robot's gait cycle time x steps for the bridge to report a move done [s; > 0; run time]
    step_timeout: 8.0
    # time without a WorldState that counts as "world stale" [s; > 0; run time]
    world_timeout: 1.0
    # time a robot may be unseen before its case pauses ("robot not visible") [s; run time]
    invisible_grace: 0.3
    # time a paused case waits before it fails with the reason [s; > 0; run time]
    pause_timeout: 10.0
    # robot centres are never brought closer than this by a step (two 0.14 m footprints + 2 cm) [m; > 0; run
    # time]
    safety_distance: 0.3
    # a collision case starts at safety_distance + this [m; run time]
    collision_margin: 0.12
    # the pair is re-armed (and the waiting robot released) beyond safety_distance + this [m; run time]
    release_margin: 0.2
    # time between replans of a blocked case [s; > 0; run time]
    replan_interval: 2.0
    # failed replans of a running case before it fails with "no path" [≥ 0; run time]
    plan_retries: 5
    # time between those replans [s; run time]
    retry_delay: 2.0
    # length of the remaining path checked for new obstacles [m; run time]
    blocked_lookahead: 0.3
    # the path is blocked when it passes closer than this to an obstacle [m; run time]
    blocked_clearance: 0.05
    # a goal this close to an obstacle is refused; < 0 = the robot's footprint radius [m; run time]
    goal_obstacle_margin: -1.0
    # clear_path: corridor half width = A's radius + this; the pushed obstacle clears it by this [m; run time]
    clear_path_margin: 0.05
    # clear_path: the helper's gap behind the obstacle before pushing [m; run time]
    clear_path_clearance: 0.04
    # clear_path: the helper walks backwards this far after the push [m; run time]
    back_off_distance: 0.08
    # time between TaskStates of the example1 system case [s; run time]
    system_publish_period: 0.5
    # time for /smart/plan_path to answer (its first plan compiles its kernels) [s; > 0; run time]
    plan_timeout: 10.0
    # speed the planner's timed waypoints assume (the planner's robot_speed) [m/s; > 0; run time]
    plan_speed: 0.05
    # time between republishes of a walking command while the robot plays it (the bridge's keep-alive: same
    # sequence); 0 = off [s; ≥ 0; run time]
    keepalive_period: 1.0
