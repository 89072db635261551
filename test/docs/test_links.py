"""The README and docs/ hold together: short front door, links that lead somewhere."""

from __future__ import annotations

from pathlib import Path
import re

from helpers.files import REPO
from helpers.markdown import PAGES, read
import pytest

# [text](target) and ![alt](target); the alt text of the README's picture spans lines.
_LINK = re.compile(r'\]\(([^)\s]+)\)')


def prose(page: str) -> str:
    """Return a page without its fenced blocks (whose comments look like headings)."""
    return re.sub(r'^```.*?^```', '', read(page), flags=re.M | re.S)


def anchors(page: str) -> set[str]:
    """Return the anchors GitHub gives the headings of a page."""
    found = set()
    for heading in re.findall(r'^#+ (.+)$', prose(page), flags=re.M):
        slug = re.sub(r'[^\w\- ]', '', heading.strip().lower()).replace(' ', '-')
        found.add(slug)
    return found


def test_the_readme_is_a_front_door() -> None:
    assert len(read('README.md').splitlines()) <= 200


@pytest.mark.parametrize('page', PAGES)
def test_every_relative_link_leads_to_a_file_and_heading(page: str) -> None:
    links = [target for target in _LINK.findall(prose(page)) if '://' not in target]
    for target in links:
        path, _, anchor = target.partition('#')
        resolved = (REPO / page).parent / path if path else REPO / page
        assert resolved.exists(), f'{page}: {target} leads nowhere'
        if anchor:
            name = str(resolved.relative_to(REPO))
            assert anchor in anchors(name), f'{page}: {name} has no heading #{anchor}'


def test_the_readme_links_every_page_of_docs() -> None:
    linked = set(_LINK.findall(read('README.md')))
    assert {page for page in PAGES if page.startswith('docs/')} <= linked


def test_nothing_cites_a_design_file_the_repository_does_not_have() -> None:
    # The design notes live in docs/; a file that cites DESIGN.md points at nothing.
    assert not (REPO / 'DESIGN.md').exists()
    folders = ('pendimpact_ros', 'test', 'bench', 'tools', 'launch', 'docs', 'config')
    citing = [str(path.relative_to(REPO)) for folder in folders
              for path in sorted((REPO / folder).rglob('*'))
              if path.suffix in ('.py', '.md', '.yaml', '') and path.is_file()
              and 'DESIGN.md' in path.read_text(encoding='utf-8', errors='replace')
              and path != Path(__file__)]
    citing += ['README.md'] if 'DESIGN.md' in read('README.md') else []
    assert not citing
