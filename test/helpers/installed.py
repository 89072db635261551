"""Where the tests find what colcon installed: they test the install, not the sources."""

from __future__ import annotations

import os
from pathlib import Path

import pytest


def installed(*parts: str) -> Path:
    """Return a path in the colcon install; fail (never skip) if it is not there."""
    install = os.environ.get('PENDIMPACT_INSTALL')
    if not install:
        pytest.fail('PENDIMPACT_INSTALL is not set: run the tests with tools/bootstrap test')
    path = Path(install, *parts)
    if not path.exists():
        pytest.fail(f'{path} is missing: colcon did not install it')
    return path


def program(name: str) -> Path:
    """Return the installed program ``name`` (lib/pendimpact_ros/NAME)."""
    return installed('lib', 'pendimpact_ros', name)
