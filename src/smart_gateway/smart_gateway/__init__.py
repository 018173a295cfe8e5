"""The legacy 7-byte TCP protocol of the old SMART GUI clients.

Layers, from the wire inwards (none of them imports rclpy):

- :mod:`.codec`: framing (``FrameDecoder``: bytes in any chunking → frames and
  framing errors, resync to the next ``%``) and the reply/notification encoder.
- :mod:`.dispatch`: the command table (command id → handler), validation of
  robot ids and cell ranges, and the status mapping of supervisor refusals.
- :mod:`.session`: one object per connection: ``incoming(data)`` and an
  injected ``send``; replies leave in request order; per-client rate limit.
- :mod:`.server`: the asyncio TCP server in its own thread (sockets, no ROS).
- :mod:`.client`: the ``smart-legacy`` command-line client.

The ROS shell is :mod:`smart_gateway.gateway_node`.
"""
