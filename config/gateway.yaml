# Default parameters of the legacy TCP gateway (smart_gateway `gateway`); see docs/gateway.md.
# Comments generated from the config dataclasses: python scripts/params_docs.py --write-docs
gateway:
  ros__parameters:
    # address to listen on; 127.0.0.1 = this host only, 0.0.0.0 = every interface (opens it to the network);
    # anything but 127.0.0.1, ::1 or localhost needs an allowlist
    bind_address: 127.0.0.1
    # TCP port; 0 = any free port (logged at start-up) [0–65535]
    port: 5555
    # connections over this number are closed at once [≥ 1]
    max_clients: 64
    # frames per second per client on average (token bucket); frames over it get status 8; 0 = no limit [1/s;
    # ≥ 0]
    rate_limit: 200.0
    # frames a client may send at once above rate_limit (bucket size) [> 0]
    rate_burst: 100.0
    # client IP addresses or CIDR networks allowed to connect (others are logged and closed); unset or empty =
    # everyone, allowed only when bound to this host
    # allowlist: ["127.0.0.1", "192.168.1.0/24"]
    # bytes of unsent replies after which a client that does not read is dropped [B; ≥ 1]
    max_send_buffer: 65536
    # SO_SNDBUF of client sockets; 0 = kernel default (autotuned) [B; ≥ 0]
    socket_send_buffer: 0
    # time to wait for the supervisor before answering status 5 [s; > 0]
    service_timeout: 5.0
    # calls to one supervisor service outstanding at once; more wait in the gateway (the service's request
    # queue, depth 10 by default, would drop them) [≥ 1]
    max_inflight: 8
    # WHERE reports a robot not visible in the latest world at its last pose if it was seen at most this long
    # before that world; older: 255, 255 [s; ≥ 0]
    where_max_age: 2.0
    # time without any /smart/world after which WHERE reports no robot (255, 255: vision is not running); a
    # stale world (no camera frames) reports none at once [s; > 0]
    world_timeout: 2.0
    # robots YAML (robot ids); empty = config/robots.yaml ($SMART_ROOT, the checkout, or share/)
    robots_file: ''
    # arena YAML (grid cell size); empty = config/arena.yaml
    arena_file: ''
