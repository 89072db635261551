"""
The installed programs, for the benchmarks that run them, and the machine's load.

A benchmark imports this module as ``installed`` after putting this folder on its path
(PYTHONSAFEPATH, set by env.sh, keeps a script's own folder off it).
"""

from __future__ import annotations

import os
from pathlib import Path
import subprocess
import sys

REPO = Path(__file__).resolve().parent.parent


def environment() -> dict[str, str]:
    """Return the environment of the installed programs (as tools/bootstrap sets it)."""
    env = dict(os.environ)
    site = REPO / 'install' / 'lib' / f'python{sys.version_info[0]}.{sys.version_info[1]}'
    paths = [str(site / 'site-packages')]
    if env.get('PYTHONPATH'):
        paths.append(env['PYTHONPATH'])
    env['PYTHONPATH'] = os.pathsep.join(paths)
    return env


def program(name: str) -> Path:
    """Return the installed program ``name``, or exit saying how to install it."""
    path = REPO / 'install' / 'lib' / 'pendimpact_ros' / name
    if not path.is_file():
        sys.exit(f'{path} is missing: run tools/bootstrap setup first')
    return path


def uptime() -> str:
    """Return the machine's load as ``uptime`` says it."""
    return subprocess.run(['uptime'], capture_output=True, text=True, check=False).stdout.strip()
