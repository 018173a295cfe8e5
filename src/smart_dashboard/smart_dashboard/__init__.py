"""The operator's web page: an aiohttp server with no rclpy.

The ``dashboard`` node (:mod:`smart_dashboard.dashboard_node`) converts ROS
messages into the plain types of :mod:`.model`, hands them to a
:class:`.model.DashboardState`, and runs a :class:`.server.DashboardServer` on
its own asyncio loop in a thread. The page itself (``static/``) is plain
HTML, JavaScript and CSS with no build step and no network dependencies.
"""
