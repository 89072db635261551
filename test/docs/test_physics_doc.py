"""The README tells the truth: its parameter table and its figures are the program's."""

from __future__ import annotations

from pathlib import Path
import re

from pendimpact_ros.core.params import Params, SPECS
from pendimpact_ros.core.simulator import run
import pytest

README = (Path(__file__).resolve().parents[2] / 'README.md').read_text()
CONFIG = Path(__file__).resolve().parents[2] / 'config'


def parameter_row(name: str) -> str:
    """Return the README table row that describes parameter ``name``."""
    spec = next(s for s in SPECS if s.name == name)
    default = spec.default
    if isinstance(default, tuple):
        default = list(default)
    if isinstance(default, bool):
        default = str(default).lower()
    if default == '':
        default = "''"
    allowed = spec.allowed()
    for words in ('a finite number in ', 'an integer in ', 'one of '):
        allowed = allowed.replace(words, '')
    running = ' (read-only while running)' if spec.read_only else ''
    return (f'| `{spec.name}` | {spec.unit} | {default} | {allowed} | '
            f'{spec.description}{running} |')


@pytest.mark.parametrize('name', [s.name for s in SPECS])
def test_every_parameter_is_in_the_readme_table(name: str) -> None:
    assert parameter_row(name) in README.splitlines(), parameter_row(name)


def test_the_readme_table_has_no_other_parameters() -> None:
    section = README.split('\n### Parameters\n', 1)[1].split('\n### ', 1)[0]
    listed = re.findall(r'^\| `([a-z_]+\.[a-z_]+)` \|', section, flags=re.M)
    assert sorted(listed) == sorted(s.name for s in SPECS)


@pytest.mark.parametrize('row, config', [
    ('Fig. 5, single stop', 'paper_single'),
    ('Fig. 6, double stop', 'paper_double'),
    ('Fig. 12, classical', 'paper_classical'),
])
def test_the_formulation_and_integrator_table(row: str, config: str) -> None:
    line = next(line for line in README.splitlines() if line.startswith(f'| {row}'))
    quoted = [float(v) for v in re.findall(r'(\d+\.\d{4}) m', line)]
    base = Params.from_yaml(CONFIG / f'{config}.yaml')
    variants = [{}, {'model.formulation': 'paper'},
                {'model.integrator': 'euler', 'model.euler_step': 1e-3},
                {'model.integrator': 'euler', 'model.euler_step': 1e-4}]
    if config == 'paper_classical':
        del variants[1]                 # the README says: the same as exact
    computed = [run(base.with_overrides(v), 300.0).metrics.a_ss for v in variants]
    assert quoted == [round(a, 4) for a in computed]
