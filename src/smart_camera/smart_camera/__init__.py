"""Camera node: HTTP snapshot, OpenCV or image-folder source to sensor_msgs/Image."""
