"""The ``sim`` node: everything that imports rclpy or the ROS message packages."""
