"""mypy --strict on the pure core: the modules that import no ROS."""

from pathlib import Path
import subprocess
import sys

import pytest

# The modules checked with mypy --strict, named one by one: a listed module that is
# missing fails the test.  Add each core module here in the commit that creates it.
STRICT = (
    'pendimpact_ros/__init__.py',
    'pendimpact_ros/_jit.py',
    'pendimpact_ros/errors.py',
    'pendimpact_ros/kernel.py',
    'pendimpact_ros/metrics.py',
    'pendimpact_ros/model.py',
    'pendimpact_ros/params.py',
    'pendimpact_ros/simulator.py',
    'pendimpact_ros/tableau.py',
)

# The pure core as DESIGN.md names it; each of these that exists must be in STRICT.
CORE = ('errors', 'params', 'model', 'kernel', 'simulator', 'metrics')


def test_core_modules_are_listed(repo_root: Path) -> None:
    present = {f'pendimpact_ros/{name}.py' for name in CORE
               if (repo_root / 'pendimpact_ros' / f'{name}.py').exists()}
    unlisted = sorted(present - set(STRICT))
    assert not unlisted, f'add to STRICT in {Path(__file__).name}: {unlisted}'


@pytest.mark.linter
@pytest.mark.mypy
def test_mypy_strict(repo_root: Path) -> None:
    missing = [path for path in STRICT if not (repo_root / path).is_file()]
    assert not missing, f'listed for mypy but missing: {missing}'
    # The per-module settings (numba and yaml have no type information) are in setup.cfg.
    result = subprocess.run(
        [sys.executable, '-m', 'mypy', '--strict', '--config-file', 'setup.cfg', *STRICT],
        cwd=repo_root, capture_output=True, text=True, check=False)
    assert result.returncode == 0, result.stdout + result.stderr
