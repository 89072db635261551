"""
The viewer that ``review --spawn`` and ``rerun.mode: spawn`` start: the installed SDK's.

Found without PATH, as under ``ros2 run`` or ``install/lib/pendimpact_ros/NAME``, where
the environment's bin/ is not on it. No viewer is started here (it needs a display):
the executable found must exist and answer ``--version`` with the SDK's version.
"""

from __future__ import annotations

import importlib.metadata
import os
import subprocess
import sys

FIND = 'from pendimpact_ros.viz.viewer import viewer_executable; print(viewer_executable())'


def find_viewer(**env: str) -> str:
    """Return what a fresh process of this Python finds, with ``env`` in its environment."""
    done = subprocess.run([sys.executable, '-P', '-c', FIND], capture_output=True, text=True,
                          env=dict(os.environ, **env), check=True, timeout=60)
    return done.stdout.strip()


def test_the_viewer_is_found_without_the_environment_on_path() -> None:
    found = find_viewer(PATH='/usr/bin:/bin')
    assert found != 'None' and os.access(found, os.X_OK)
    done = subprocess.run([found, '--version'], capture_output=True, text=True, timeout=60,
                          env=dict(os.environ, PATH='/usr/bin:/bin'), check=False)
    assert done.returncode == 0, done.stderr
    sdk = importlib.metadata.version('rerun-sdk')
    assert sdk in done.stdout, (done.stdout, sdk)


def test_rerun_cli_path_wins(tmp_path: os.PathLike[str]) -> None:
    viewer = os.path.join(tmp_path, 'my-rerun')
    with open(viewer, 'w') as f:
        f.write('#!/bin/sh\n')
    os.chmod(viewer, 0o755)
    assert find_viewer(RERUN_CLI_PATH=viewer) == viewer
