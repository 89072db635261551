"""
mypy on every module of the package: --strict wherever the imports allow it.

The modules that import no rclpy are checked with --strict. rclpy itself is only partly
typed (untyped calls, names it does not re-export), so its three adapters are checked
with --strict less the three checks that only report rclpy's own gaps.
"""

from pathlib import Path
import subprocess
import sys

import pytest

# The modules that import rclpy: everything in node/, and the live sweep's client.
RCLPY_ADAPTERS = ('pendimpact_ros/node/', 'pendimpact_ros/sweep/live.py')
# The modules of node/ that import no rclpy (test_layering checks that): strict too.
RCLPY_FREE_IN_NODE = ('pendimpact_ros/node/pacing.py', 'pendimpact_ros/node/commands.py')


def modules(repo_root: Path) -> tuple[list[str], list[str]]:
    """Return the package's modules: those checked strictly, and the rclpy adapters."""
    package = repo_root / 'pendimpact_ros'
    found = sorted(str(p.relative_to(repo_root)) for p in package.rglob('*.py'))
    adapters = [m for m in found
                if m.startswith(RCLPY_ADAPTERS) and m not in RCLPY_FREE_IN_NODE]
    return [m for m in found if m not in adapters], adapters


# What --strict reports about rclpy rather than about our code.
RCLPY_RELAXED = ('--allow-untyped-calls', '--implicit-reexport', '--no-warn-return-any',
                 '--follow-imports=silent')


def test_the_adapters_exist(repo_root: Path) -> None:
    strict, adapters = modules(repo_root)
    assert 'pendimpact_ros/core/simulator.py' in strict
    assert 'pendimpact_ros/node/sim_node.py' in adapters
    assert all(m in strict for m in RCLPY_FREE_IN_NODE)
    assert 'pendimpact_ros/sweep/live.py' in adapters


def _mypy(repo_root: Path, *args: str) -> subprocess.CompletedProcess[str]:
    # The per-module settings (packages without type information) are in setup.cfg.
    return subprocess.run(
        [sys.executable, '-m', 'mypy', '--strict', '--config-file', 'setup.cfg', *args],
        cwd=repo_root, capture_output=True, text=True, check=False)


@pytest.mark.linter
@pytest.mark.mypy
def test_mypy_strict(repo_root: Path) -> None:
    result = _mypy(repo_root, *modules(repo_root)[0])
    assert result.returncode == 0, result.stdout + result.stderr


@pytest.mark.linter
@pytest.mark.mypy
def test_mypy_rclpy_adapters(repo_root: Path) -> None:
    result = _mypy(repo_root, *RCLPY_RELAXED, *modules(repo_root)[1])
    assert result.returncode == 0, result.stdout + result.stderr
