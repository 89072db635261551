"""docs/analysis.md: its pictures exist and its commands are ones the programs accept."""

from __future__ import annotations

from pathlib import Path
import re
import shlex

from pendimpact_ros.cli.analyze import build_parser as analyze_parser
from pendimpact_ros.cli.simulate import build_parser as simulate_parser
import pytest

DOCS = Path(__file__).resolve().parents[2] / 'docs'
TEXT = (DOCS / 'analysis.md').read_text(encoding='utf-8')


def commands() -> list[list[str]]:
    """Return the indented command lines (continued with backslashes), as argv."""
    joined = re.sub(r'\\\n\s*', ' ', TEXT)
    found = []
    for line in joined.splitlines():
        words = line.strip().lstrip('$ ').strip()
        # The synopsis lines (CONFIG, [options], ...) are not commands.
        if line.startswith('    ') and words.startswith(('analyze ', 'simulate ')) and (
                'CONFIG' not in words):
            found.append(shlex.split(words))
    return found


def test_the_pictures_exist() -> None:
    pictures = re.findall(r'\]\((analysis/[^)]+\.png)\)', TEXT)
    assert len(pictures) == 4
    for picture in pictures:
        assert (DOCS / picture).read_bytes()[:4] == b'\x89PNG', picture


@pytest.mark.parametrize('argv', commands(), ids=lambda argv: ' '.join(argv[:2]))
def test_the_commands_parse(argv: list[str]) -> None:
    parser = analyze_parser('analyze') if argv[0] == 'analyze' else simulate_parser('simulate')
    parser.parse_args(argv[1:])


def test_every_command_is_checked() -> None:
    assert sum(argv[0] == 'analyze' for argv in commands()) >= 4
    assert any(argv[0] == 'simulate' for argv in commands())
