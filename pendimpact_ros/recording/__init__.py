"""MCAP logs: writing, reading back and recovering them (no rclpy)."""
