"""
The physics core: parameters, model, integrator, simulator, metrics, geometry.

Imports numpy, numba, PyYAML and the standard library only: never rclpy, rerun, mcap
or rosbags.
"""
