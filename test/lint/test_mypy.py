"""
mypy on the package and on the typed test folders: --strict wherever the imports allow it.

The modules that import no rclpy are checked with --strict. rclpy itself is only partly
typed (untyped calls, names it does not re-export), so its adapters, and the test
helpers that use it, are checked with --strict less the checks that only report rclpy's
own gaps.
"""

import os
from pathlib import Path
import re
import subprocess
import sys

import pytest

# The modules that import rclpy: everything in node/, and the live sweep's client.
RCLPY_ADAPTERS = ('pendimpact_ros/node/', 'pendimpact_ros/sweep/live.py')


def modules(repo_root: Path) -> tuple[list[str], list[str]]:
    """Return the package's modules: those checked strictly, and the rclpy adapters."""
    package = repo_root / 'pendimpact_ros'
    found = sorted(str(p.relative_to(repo_root)) for p in package.rglob('*.py'))
    adapters = [m for m in found if m.startswith(RCLPY_ADAPTERS)]
    return [m for m in found if m not in adapters], adapters


# The test folders whose modules are typed; a folder joins when its tests are.
TYPED_TEST_FOLDERS = ('test/core', 'test/helpers')
RCLPY_IMPORT = re.compile(r'^\s*(import rclpy|from rclpy\b)', re.MULTILINE)


def typed_test_modules(repo_root: Path) -> tuple[list[str], list[str]]:
    """Return the modules of the typed test folders: without rclpy, and with it."""
    found = sorted(str(p.relative_to(repo_root)) for folder in TYPED_TEST_FOLDERS
                   for p in (repo_root / folder).rglob('*.py'))
    with_rclpy = [m for m in found if RCLPY_IMPORT.search((repo_root / m).read_text())]
    return [m for m in found if m not in with_rclpy], with_rclpy


# What --strict reports about rclpy rather than about our code.
RCLPY_RELAXED = ('--allow-untyped-calls', '--implicit-reexport', '--no-warn-return-any',
                 '--follow-imports=silent')


def test_the_adapters_exist(repo_root: Path) -> None:
    strict, adapters = modules(repo_root)
    assert 'pendimpact_ros/core/simulator.py' in strict
    assert 'pendimpact_ros/node/sim_node.py' in adapters
    assert 'pendimpact_ros/sweep/live.py' in adapters


def test_the_typed_test_folders_exist(repo_root: Path) -> None:
    plain, with_rclpy = typed_test_modules(repo_root)
    assert 'test/core/test_integrator.py' in plain and 'test/helpers/files.py' in plain
    assert 'test/helpers/node_process.py' in with_rclpy


def _mypy(repo_root: Path, *args: str,
          env: dict[str, str] | None = None) -> subprocess.CompletedProcess[str]:
    # The per-module settings (packages without type information) are in setup.cfg.
    return subprocess.run(
        [sys.executable, '-m', 'mypy', '--strict', '--config-file', 'setup.cfg', *args],
        cwd=repo_root, capture_output=True, text=True, check=False, env=env)


def _mypy_tests(repo_root: Path, *args: str) -> subprocess.CompletedProcess[str]:
    # Tests import their helpers as `helpers.*` (pytest puts test/ on the path); the
    # folders are packages by their path from test/, so that test modules of the same
    # name in two folders stay two modules.
    env = dict(os.environ, MYPYPATH=str(repo_root / 'test'))
    return _mypy(repo_root, '--explicit-package-bases', *args, env=env)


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


@pytest.mark.linter
@pytest.mark.mypy
def test_mypy_strict_tests(repo_root: Path) -> None:
    result = _mypy_tests(repo_root, *typed_test_modules(repo_root)[0])
    assert result.returncode == 0, result.stdout + result.stderr


@pytest.mark.linter
@pytest.mark.mypy
def test_mypy_tests_with_rclpy(repo_root: Path) -> None:
    result = _mypy_tests(repo_root, *RCLPY_RELAXED, *typed_test_modules(repo_root)[1])
    assert result.returncode == 0, result.stdout + result.stderr
