"""
docs/sweeps.md tells the truth: its table of the shipped sweep files, its sweep file.

The counts come from the installed program (``sweep FILE --out DIR --check`` says what
would run), the interface the page documents.
"""

from __future__ import annotations

from pathlib import Path
import re
import shutil
import subprocess

from helpers.files import CONFIG
from helpers.installed import program
from helpers.markdown import blocks, read, table

PAGE = 'docs/sweeps.md'


def planned_runs(sweep_file: Path, tmp_path: Path) -> int:
    """Return the runs ``sweep --check`` plans for a sweep file."""
    result = subprocess.run([str(program('sweep')), str(sweep_file), '--out',
                             str(tmp_path / 'out'), '--check'],
                            capture_output=True, text=True, check=False)
    assert result.returncode == 0, result.stderr
    found = re.match(r'.*: (\d+) runs of ', result.stdout)
    assert found, result.stdout
    return int(found.group(1))


def test_the_page_lists_every_shipped_sweep_file_with_its_runs(tmp_path: Path) -> None:
    documented = {row[0].strip('`'): int(row[-1])
                  for row in table(read(PAGE), '| file | figure |')}
    shipped = {path.name: planned_runs(path, tmp_path)
               for path in sorted((CONFIG / 'sweeps').glob('*.yaml'))}
    assert len(shipped) >= 6
    assert documented == shipped


def test_the_example_sweep_file_is_a_valid_sweep_file(tmp_path: Path) -> None:
    # The example names its base relative to itself, as the shipped files do.
    example = next(block for block in blocks(PAGE) if block.language == 'yaml')
    (tmp_path / 'sweeps').mkdir()
    shutil.copy(CONFIG / 'paper_single.yaml', tmp_path)
    path = tmp_path / 'sweeps' / 'example.yaml'
    path.write_text(example.text, encoding='utf-8')
    # Its vary entries make 201 * 5 * 3 points, and each meets both sets.
    assert planned_runs(path, tmp_path) == 201 * 5 * 3 * 2
