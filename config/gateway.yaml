# Default parameters of the legacy TCP gateway (smart_gateway `gateway`).
# See docs/gateway.md for the protocol and every parameter.
gateway:
  ros__parameters:
    bind_address: 127.0.0.1   # loopback only; 0.0.0.0 opens it to the network
    port: 5555                # 0 = any free port (logged at start-up)
    max_clients: 64
    rate_limit: 200.0         # frames/s per client on average (0 = no limit); over it: status 8
    rate_burst: 100.0         # frames a client may send at once
    # allowlist: ["127.0.0.1", "192.168.1.0/24"]   # unset = every address may connect
    max_send_buffer: 65536    # bytes of unread replies before a client is dropped
    socket_send_buffer: 0     # SO_SNDBUF of client sockets (0 = kernel default)
    service_timeout: 5.0      # s to wait for the supervisor before status 5
    max_inflight: 8           # calls outstanding per supervisor service; more wait in the gateway
    where_max_age: 2.0        # s a robot out of sight keeps its last cell in WHERE
    robots_file: ""           # "" = config/robots.yaml
    arena_file: ""            # "" = config/arena.yaml
