"""The source tree's paths, and writing and reading the small files tests make."""

from __future__ import annotations

import csv
from pathlib import Path
import textwrap

REPO = Path(__file__).resolve().parents[2]
CONFIG = REPO / 'config'
SINGLE = CONFIG / 'paper_single.yaml'


def write(folder: Path, text: str, name: str = 'sweep.yaml') -> Path:
    """Write ``text`` (dedented) into ``folder``/``name`` and return its path."""
    path = folder / name
    path.write_text(textwrap.dedent(text), encoding='utf-8')
    return path


def rows(path: Path) -> list[list[str]]:
    """Return the rows of a CSV file, the header first."""
    with open(path, newline='') as f:
        return list(csv.reader(f))
