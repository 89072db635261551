"""mypy --strict on the sweep tool's modules, which import no ROS."""

from __future__ import annotations

from pathlib import Path
import subprocess
import sys

import pytest

# sweep_live.py imports rclpy and is left to the flake8 and pep257 tests.
STRICT = (
    'pendimpact_ros/sweep.py',
    'pendimpact_ros/sweep_plots.py',
    'pendimpact_ros/cli_sweep.py',
)


@pytest.mark.linter
@pytest.mark.mypy
def test_mypy_strict_sweep(repo_root: Path) -> None:
    missing = [path for path in STRICT if not (repo_root / path).is_file()]
    assert not missing, f'listed for mypy but missing: {missing}'
    result = subprocess.run(
        [sys.executable, '-m', 'mypy', '--strict', '--config-file', 'setup.cfg',
         '--follow-imports', 'silent', *STRICT],
        cwd=repo_root, capture_output=True, text=True, check=False)
    assert result.returncode == 0, result.stdout + result.stderr
