"""Fixtures shared by the tests."""

from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent

# What the linters check.  The repository root is both the package and the colcon
# workspace, so the linters' default, the current directory, would also take in build/,
# install/ and log/: name our own sources instead.  Folders not made yet are left out.
LINT_PATHS = ('pendimpact_ros', 'test', 'bench', 'launch', 'tools', 'setup.py')


@pytest.fixture
def repo_root() -> Path:
    """Return the root of the source tree (the package and the colcon workspace)."""
    return REPO


@pytest.fixture
def lint_paths(monkeypatch: pytest.MonkeyPatch) -> list[str]:
    """Change to the source root and return the paths there that the linters check."""
    monkeypatch.chdir(REPO)
    return [path for path in LINT_PATHS if (REPO / path).exists()]
