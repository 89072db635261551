"""The analysis is pure Python on the core: no ROS, no recording, no viewer."""

from __future__ import annotations

import os
import subprocess
import sys

from helpers.files import REPO

# Import every module given, with the named top-level packages made unimportable.
BLOCKED_IMPORT = """
import importlib, importlib.abc, sys
blocked = set(sys.argv[1].split(','))
class Block(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path=None, target=None):
        if name.split('.')[0] in blocked:
            raise ImportError(f'{name} is blocked for this check')
        return None
sys.meta_path.insert(0, Block())
for module in sys.argv[2:]:
    importlib.import_module(module)
"""


def test_analysis_imports_no_ros_mcap_or_rerun() -> None:
    names = sorted('pendimpact_ros.analysis.' + path.stem
                   for path in (REPO / 'pendimpact_ros' / 'analysis').glob('*.py')
                   if path.stem != '__init__')
    assert 'pendimpact_ros.analysis.orbit' in names
    blocked = 'rclpy,rerun,mcap,mcap_ros2,rosbags,std_msgs,sensor_msgs,dask'
    done = subprocess.run([sys.executable, '-P', '-c', BLOCKED_IMPORT, blocked, *names],
                          capture_output=True, text=True, check=False,
                          env=dict(os.environ, PYTHONSAFEPATH='1'))
    assert done.returncode == 0, done.stderr
