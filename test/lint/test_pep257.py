"""ament_pep257 (pydocstyle with ROS 2's convention) on our Python sources."""

from ament_pep257.main import main
import pytest


@pytest.mark.linter
@pytest.mark.pep257
def test_pep257(lint_paths: list[str]) -> None:
    rc = main(argv=lint_paths)
    assert rc == 0, 'Found code style errors / warnings'
