"""
Where the Rerun viewer is: the one the installed rerun-sdk ships.

The SDK's ``spawn`` looks for an executable named ``rerun`` on PATH. rerun-sdk installs
one, as a console script in its environment's ``bin/``, and the viewer binary itself in
its ``rerun_cli`` package; but ``ros2 run``, ``ros2 launch`` and the programs started as
``install/lib/pendimpact_ros/NAME`` run the environment's Python without its ``bin/``
on PATH, and ``review --spawn`` and ``rerun.mode: spawn`` then failed with "Failed to
find Rerun Viewer executable in PATH". The viewer is looked up here instead, in the
order that gives the SDK's own version first.

No rerun import: this runs in the node's process, which leaves rerun to the view's.
"""

from __future__ import annotations

import importlib.util
import os
from pathlib import Path
import shutil
import sys


def viewer_candidates() -> list[Path]:
    """
    Return where a viewer may be, most trusted first (not checked to exist).

    ``RERUN_CLI_PATH`` (honoured by rerun's own launcher too), the binary in the
    installed ``rerun_cli`` package (the same release as the SDK), the ``rerun`` script
    beside this Python (its environment's ``bin/``), and ``rerun`` on PATH.
    """
    found: list[Path] = []
    override = os.environ.get('RERUN_CLI_PATH')
    if override:
        found.append(Path(override))
    try:
        spec = importlib.util.find_spec('rerun_cli')
    except (ImportError, ValueError):
        spec = None
    if spec is not None and spec.origin:
        found.append(Path(spec.origin).parent / _executable('rerun'))
    # sys.executable as started, not resolved: a venv's python is a link out of its bin/.
    found.append(Path(sys.executable).parent / _executable('rerun'))
    on_path = shutil.which('rerun')
    if on_path:
        found.append(Path(on_path))
    return found


def viewer_executable() -> str | None:
    """Return the first viewer of :func:`viewer_candidates` that can run, or None."""
    for path in viewer_candidates():
        if path.is_file() and os.access(path, os.X_OK):
            return str(path)
    return None


def _executable(name: str) -> str:
    return name + '.exe' if sys.platform.startswith('win') else name
