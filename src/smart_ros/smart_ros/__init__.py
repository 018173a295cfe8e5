"""Shared ROS 2 plumbing of the SMART nodes (this package imports rclpy; the pure packages never do)."""
