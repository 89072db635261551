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

# Named one by one: a listed module that is missing fails, and so does a module of the
# package that is in neither list.
STRICT = (
    'pendimpact_ros/__init__.py',
    'pendimpact_ros/_jit.py',
    'pendimpact_ros/cdr.py',
    'pendimpact_ros/cli.py',
    'pendimpact_ros/cli_mcap_recover.py',
    'pendimpact_ros/cli_review.py',
    'pendimpact_ros/cli_simulate.py',
    'pendimpact_ros/cli_sweep.py',
    'pendimpact_ros/errors.py',
    'pendimpact_ros/kernel.py',
    'pendimpact_ros/metrics.py',
    'pendimpact_ros/model.py',
    'pendimpact_ros/msgdefs.py',
    'pendimpact_ros/params.py',
    'pendimpact_ros/recorder.py',
    'pendimpact_ros/review.py',
    'pendimpact_ros/ros_messages.py',
    'pendimpact_ros/simulator.py',
    'pendimpact_ros/sinks.py',
    'pendimpact_ros/sweep.py',
    'pendimpact_ros/sweep_plots.py',
    'pendimpact_ros/tableau.py',
    'pendimpact_ros/urdf.py',
    'pendimpact_ros/visualiser.py',
    'pendimpact_ros/worker.py',
)

RCLPY_ADAPTERS = (
    'pendimpact_ros/node.py',
    'pendimpact_ros/qos.py',
    'pendimpact_ros/sweep_live.py',
)

# What --strict reports about rclpy rather than about our code.
RCLPY_RELAXED = ('--allow-untyped-calls', '--implicit-reexport', '--no-warn-return-any',
                 '--follow-imports=silent')


def test_every_module_is_checked(repo_root: Path) -> None:
    present = {str(p.relative_to(repo_root)) for p in (repo_root / 'pendimpact_ros').glob('*.py')}
    listed = set(STRICT) | set(RCLPY_ADAPTERS)
    assert not present - listed, f'add to a list in {Path(__file__).name}: {present - listed}'
    assert not listed - present, f'listed but missing: {listed - present}'


def _mypy(repo_root: Path, *args: str) -> subprocess.CompletedProcess[str]:
    # The per-module settings (packages without type information) are in setup.cfg.
    return subprocess.run(
        [sys.executable, '-m', 'mypy', '--strict', '--config-file', 'setup.cfg', *args],
        cwd=repo_root, capture_output=True, text=True, check=False)


@pytest.mark.linter
@pytest.mark.mypy
def test_mypy_strict(repo_root: Path) -> None:
    result = _mypy(repo_root, *STRICT)
    assert result.returncode == 0, result.stdout + result.stderr


@pytest.mark.linter
@pytest.mark.mypy
def test_mypy_rclpy_adapters(repo_root: Path) -> None:
    result = _mypy(repo_root, *RCLPY_RELAXED, *RCLPY_ADAPTERS)
    assert result.returncode == 0, result.stdout + result.stderr
