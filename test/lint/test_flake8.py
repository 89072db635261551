"""ament_flake8 (flake8 with ROS 2's configuration) on our Python sources."""

from ament_flake8.main import main_with_errors
import pytest


@pytest.mark.flake8
@pytest.mark.linter
def test_flake8(lint_paths: list[str]) -> None:
    rc, errors = main_with_errors(argv=lint_paths)
    assert rc == 0, \
        'Found %d code style errors / warnings:\n' % len(errors) + \
        '\n'.join(errors)
