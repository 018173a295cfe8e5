# Parameters of the bt_bridge node (smart_bt_bridge); see docs/bt_bridge.md.
bt_bridge:
  ros__parameters:
    robots_file: ''              # empty = config/robots.yaml of the repository
    moves_dir: ''                # empty = share/smart_common/moves, then the package source tree
    watchdog_timeout: 4.0        # s a walking robot may run past its command's expected end (0 = off)
    max_silence: 3.0             # s without a motion command or keep-alive before a walking robot is stopped
                                 # (never within a move's first gait cycle; 0 = off)
    reconnect_backoff_min: 0.5   # s, first wait before reopening a vanished port
    reconnect_backoff_max: 2.0   # s, longest wait (the wait doubles after each failure)
    max_in_flight_bytes: 32      # bytes written but not yet on the wire, at most (9600 baud: 33 ms)
    queue_size: 4                # motion commands waiting per robot (the newest wins)
    at_guard_time: 0.1           # s between AT-script lines sent on connect
    poll_interval: 0.1           # s between reads of the port (notices a closed socket)
    diagnostics_period: 1.0      # s between /diagnostics messages
