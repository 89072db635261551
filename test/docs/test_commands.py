"""
Every command block of the README and docs/ runs as written, or says why it cannot.

A ``bash`` or ``python`` block runs unless its first line is ``# Not run by the tests:``
and a reason. The blocks of a page run in order in one scratch folder that holds what the
repository root holds for them (``config/``, ``install/``, ``.venv``), with the
environment of ``source install/setup.bash`` but without the venv's ``bin/`` on PATH, as
a user's shell after the README's setup has it: a bare ``sweep``, ``python`` or ``rerun``
would fail here as it does there. A ``text`` block right after a block that runs is its
expected output: each of its lines must be a line of what the block printed.
"""

from __future__ import annotations

import os
from pathlib import Path
import subprocess
import sys

from helpers.files import REPO
from helpers.installed import installed
from helpers.markdown import Block, blocks, PAGES
import pytest

RUNNABLE = ('bash', 'python')
KNOWN = (*RUNNABLE, 'text', 'yaml')
TIMEOUT = 120.0


def user_environment() -> dict[str, str]:
    """Return this environment without the venv's bin/ on PATH."""
    venv_bin = Path(sys.executable).parent.resolve()
    path = [entry for entry in os.environ.get('PATH', '').split(os.pathsep)
            if entry and Path(entry).resolve() != venv_bin]
    env = dict(os.environ, PATH=os.pathsep.join(path))
    env.pop('VIRTUAL_ENV', None)
    return env


def scratch(folder: Path) -> Path:
    """Make ``folder`` look like the repository root to the commands."""
    (folder / 'config').symlink_to(REPO / 'config')
    (folder / 'install').symlink_to(installed())
    (folder / '.venv').symlink_to(Path(sys.executable).parent.parent)
    return folder


def expected_output(page: list[Block], index: int) -> list[str]:
    """Return the lines of the text block that follows block ``index`` directly, if any."""
    if index + 1 < len(page):
        following = page[index + 1]
        if following.language == 'text' and not following.before.strip():
            return [line for line in following.text.splitlines() if line.strip()]
    return []


def run_block(block: Block, folder: Path) -> str:
    """Run one block in ``folder``; return what it printed, or fail naming the block."""
    if block.language == 'bash':
        command = ['bash', '-e', '-o', 'pipefail', '-c', block.text]
    else:
        script = folder / f'block_{block.line}.py'
        script.write_text(block.text, encoding='utf-8')
        command = [sys.executable, script.name]
    result = subprocess.run(command, cwd=folder, env=user_environment(), capture_output=True,
                            text=True, timeout=TIMEOUT, check=False)
    printed = result.stdout + result.stderr
    assert result.returncode == 0, f'{block.where} failed ({result.returncode}):\n{printed}'
    return printed


def test_every_block_names_its_language_and_every_skip_its_reason() -> None:
    for page in PAGES:
        for block in blocks(page):
            assert block.language in KNOWN, f'{block.where}: a ``` block needs one of {KNOWN}'
            if block.language in RUNNABLE and block.reason_not_run is not None:
                assert len(block.reason_not_run) > 10, f'{block.where}: say why it cannot run'


def test_most_pages_have_blocks_that_run() -> None:
    # The test below is worth something only if it finds blocks to run.
    running = {page for page in PAGES for block in blocks(page)
               if block.language in RUNNABLE and block.reason_not_run is None}
    assert {'README.md', 'docs/sweeps.md', 'docs/recording.md', 'docs/engine.md'} <= running


@pytest.mark.parametrize('page', PAGES)
def test_the_command_blocks_run_as_written(page: str, tmp_path: Path) -> None:
    folder = scratch(tmp_path)
    found = blocks(page)
    for index, block in enumerate(found):
        if block.language not in RUNNABLE or block.reason_not_run is not None:
            continue
        printed = run_block(block, folder).splitlines()
        for line in expected_output(found, index):
            assert line in printed, f'{block.where} did not print {line!r}:\n' + '\n'.join(
                printed)


def test_a_bare_program_name_fails_as_it_does_for_a_user(tmp_path: Path) -> None:
    # The environment the blocks run in is the user's: the programs are not on PATH.
    block = Block('(this test)', 0, 'bash', 'sweep --help\n', '')
    with pytest.raises(AssertionError, match='failed'):
        run_block(block, scratch(tmp_path))
