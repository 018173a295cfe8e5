# Parameters of the bt_bridge node (smart_bt_bridge); see docs/bt_bridge.md.
# Comments generated from the config dataclasses: python scripts/params_docs.py --write-docs
bt_bridge:
  ros__parameters:
    # robots YAML; empty = config/robots.yaml of the repository
    robots_file: ''
    # folder with <kind>/<move>.txt basic moves; empty = share/smart_common/moves, then the source tree
    moves_dir: ''
    # time a walking robot may overrun its command's expected end before it is stopped; 0 = off [s; ≥ 0]
    watchdog_timeout: 4.0
    # time without any motion command or keep-alive (same sequence) after which a walking robot is stopped;
    # never within its first gait cycle; 0 = off [s; ≥ 0]
    max_silence: 3.0
    # first wait before reopening a failed port [s; > 0]
    reconnect_backoff_min: 0.5
    # longest wait between reopen attempts (the wait doubles); at least reconnect_backoff_min [s; > 0]
    reconnect_backoff_max: 2.0
    # bytes written but not yet carried by the line, at most (9600 baud: 33 ms) [B; ≥ 1]
    max_in_flight_bytes: 32
    # motion commands waiting per robot, at most (the newest wins) [≥ 1]
    queue_size: 4
    # time between the AT-script lines sent on connect [s; ≥ 0]
    at_guard_time: 0.1
    # time between reads of the port (notices a closed socket) [s; (0, 1]]
    poll_interval: 0.1
    # time between /diagnostics messages [s; > 0]
    diagnostics_period: 1.0
