"""The analysis is pure Python on the core: no ROS, no recording, no viewer."""

from __future__ import annotations

from helpers.layering import BLOCKING_IMPORTER, import_with, modules


def test_analysis_imports_no_ros_mcap_or_rerun() -> None:
    names = modules('analysis')
    assert 'pendimpact_ros.analysis.orbit' in names
    done = import_with(BLOCKING_IMPORTER, ('rclpy', 'rerun', 'mcap', 'mcap_ros2', 'rosbags',
                                           'std_msgs', 'sensor_msgs', 'dask'), names)
    assert done.returncode == 0, done.stderr
