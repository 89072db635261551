"""Import modules in a fresh Python with some packages made unimportable, or watched."""

from __future__ import annotations

import os
import subprocess
import sys

from helpers.files import REPO

# A Python that cannot import the named top-level packages, then imports every module
# given on its command line.
BLOCKING_IMPORTER = """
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
# A Python that imports every module given and fails if any of the named top-level
# packages was loaded all the same (an optional import such as numba's fails quietly
# when blocked, so being blocked is not enough).
WATCHING_IMPORTER = """
import importlib, sys
for module in sys.argv[2:]:
    importlib.import_module(module)
loaded = sorted(set(sys.argv[1].split(',')) & {n.split('.')[0] for n in sys.modules})
if loaded:
    sys.exit(f'loaded: {loaded}')
"""


def modules(folder: str) -> list[str]:
    """Return the dotted names of every module under pendimpact_ros/``folder``."""
    root = REPO / 'pendimpact_ros'
    found = []
    for path in sorted((root / folder).rglob('*.py')):
        parts = path.relative_to(root.parent).with_suffix('').parts
        found.append('.'.join(parts[:-1] if parts[-1] == '__init__' else parts))
    return found


def import_with(script: str, packages: tuple[str, ...],
                names: list[str]) -> subprocess.CompletedProcess[str]:
    """Run ``script`` (an importer above) on ``packages`` and the modules ``names``."""
    env = dict(os.environ, PYTHONSAFEPATH='1')
    return subprocess.run([sys.executable, '-P', '-c', script, ','.join(packages), *names],
                          capture_output=True, text=True, env=env, check=False)
