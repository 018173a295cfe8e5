"""The SMART supervisor core: tasks as workflow Petri-net cases, closed-loop walking, safety.

Nothing in this package imports ``rclpy``; :mod:`smart_control.supervisor_node`
converts ROS messages to the domain types of :mod:`.model` and calls
:class:`.core.Supervisor`.
"""
