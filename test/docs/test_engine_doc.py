"""docs/engine.md tells the truth: its convergence tables are what its script prints."""

from __future__ import annotations

from pathlib import Path
import subprocess
import sys

from helpers.files import REPO
from helpers.markdown import blocks, read

PAGE = 'docs/engine.md'


def test_the_convergence_tables_are_what_the_script_prints(tmp_path: Path) -> None:
    script = next(block for block in blocks(PAGE)
                  if block.language == 'python' and 'test_engine_doc' in block.text)
    (tmp_path / 'config').symlink_to(REPO / 'config')
    (tmp_path / 'convergence.py').write_text(script.text, encoding='utf-8')
    result = subprocess.run([sys.executable, 'convergence.py'], cwd=tmp_path,
                            capture_output=True, text=True, check=False)
    assert result.returncode == 0, result.stderr
    printed = result.stdout.splitlines()
    assert len(printed) == 11
    lines = read(PAGE).splitlines()
    missing = [row for row in printed if row not in lines]
    assert not missing, f'{PAGE} has other figures; the script now prints:\n' + '\n'.join(
        printed)
