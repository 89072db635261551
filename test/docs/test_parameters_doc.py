"""docs/parameters.md is what its generator prints from the parameter declarations."""

from __future__ import annotations

import os
import subprocess
import sys

from helpers.files import REPO
from pendimpact_ros.core.param_specs import SPECS
from pendimpact_ros.core.params import yaml_load
from pendimpact_ros.core.params_doc import COLUMNS

PAGE = REPO / 'docs' / 'parameters.md'


def test_the_page_is_what_the_generator_prints() -> None:
    # The command of the module's docstring, against the install the tests check.
    printed = subprocess.run(
        [sys.executable, '-P', '-m', 'pendimpact_ros.core.params_doc'], capture_output=True,
        text=True, check=True, env=dict(os.environ, PYTHONSAFEPATH='1')).stdout
    assert PAGE.read_text(encoding='utf-8') == printed, (
        'docs/parameters.md is stale: print it again with '
        '`.venv/bin/python -m pendimpact_ros.core.params_doc > docs/parameters.md`')


def table() -> list[dict[str, str]]:
    """Return the rows of the page's table as {column: cell}."""
    lines = [line for line in PAGE.read_text(encoding='utf-8').splitlines()
             if line.startswith('| ')]
    header = [cell.strip() for cell in lines[0].strip('|').split(' | ')]
    assert tuple(header) == COLUMNS
    return [dict(zip(header, (cell.strip() for cell in line.strip('|').split(' | '))))
            for line in lines[1:]]


def test_every_parameter_has_one_row_with_its_flags_and_default() -> None:
    rows = table()
    assert [row['parameter'].strip('`') for row in rows] == [spec.name for spec in SPECS]
    for row, spec in zip(rows, SPECS):
        assert row['while running'] == ('read-only' if spec.read_only else 'can change')
        # A default is written as a parameter file would write it.
        assert spec.check(yaml_load(row['default'])) == spec.default, row
        assert row['unit'] == spec.unit and row['meaning'] == spec.description
