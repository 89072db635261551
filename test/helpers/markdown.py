"""Reading the README and docs/: their fenced blocks and their tables."""

from __future__ import annotations

import dataclasses
import re

from helpers.files import REPO

#: The pages whose command blocks and tables the tests check.
PAGES = ('README.md', *sorted(f'docs/{p.name}' for p in (REPO / 'docs').glob('*.md')))

#: The first line of a command block that the tests do not run; the reason follows it.
NOT_RUN = '# Not run by the tests'

_FENCE = re.compile(r'^```(\S*)[^\n]*\n(.*?)^```[ \t]*$', re.M | re.S)


@dataclasses.dataclass(frozen=True)
class Block:
    """One fenced block of a page."""

    page: str
    line: int          # of the opening fence, 1-based
    language: str
    text: str
    #: The text between the end of the previous block and this one.
    before: str

    @property
    def reason_not_run(self) -> str | None:
        """Return why the tests do not run this block (None: they do)."""
        first = self.text.split('\n', 1)[0]
        if not first.startswith(NOT_RUN):
            return None
        return first[len(NOT_RUN):].lstrip(' :').strip()

    @property
    def where(self) -> str:
        """Name the block for a failure message."""
        return f'{self.page}:{self.line}'


def read(page: str) -> str:
    """Return the text of a page (a path relative to the repository root)."""
    return (REPO / page).read_text(encoding='utf-8')


def blocks(page: str) -> list[Block]:
    """Return the fenced blocks of a page, in order."""
    text = read(page)
    found = []
    end = 0
    for match in _FENCE.finditer(text):
        found.append(Block(page, text.count('\n', 0, match.start()) + 1, match.group(1),
                           match.group(2), text[end:match.start()]))
        end = match.end()
    return found


def table(text: str, header: str) -> list[list[str]]:
    """Return the rows (cells stripped) of the table whose header line starts ``header``."""
    lines = text.splitlines()
    start = next(i for i, line in enumerate(lines) if line.startswith(header))
    rows = []
    for line in lines[start + 2:]:
        if not line.startswith('|'):
            break
        rows.append([cell.strip() for cell in line.strip().strip('|').split(' | ')])
    return rows
