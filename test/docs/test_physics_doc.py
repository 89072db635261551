"""docs/physics.md tells the truth: its table of the paper's cases is what the engine computes."""

from __future__ import annotations

import re

from helpers.files import CONFIG
from helpers.markdown import read
from pendimpact_ros.core.params import Params
from pendimpact_ros.core.simulator import run
import pytest

PAGE = read('docs/physics.md')


@pytest.mark.parametrize('row, config', [
    ('Fig. 5, single stop', 'paper_single'),
    ('Fig. 6, double stop', 'paper_double'),
    ('Fig. 12, classical', 'paper_classical'),
])
def test_the_formulation_and_integrator_table(row: str, config: str) -> None:
    line = next(line for line in PAGE.splitlines() if line.startswith(f'| {row}'))
    quoted = [float(v) for v in re.findall(r'(\d+\.\d{4}) m', line)]
    base = Params.from_yaml(CONFIG / f'{config}.yaml')
    variants: list[dict[str, object]] = [
        {}, {'model.formulation': 'paper'},
        {'model.integrator': 'euler', 'model.euler_step': 1e-3},
        {'model.integrator': 'euler', 'model.euler_step': 1e-4}]
    if config == 'paper_classical':
        del variants[1]                 # the page says: the same as exact
    computed = [run(base.with_overrides(v), 300.0).metrics.a_ss for v in variants]
    assert quoted == [round(a, 4) for a in computed]


def test_the_paper_formulation_of_the_classical_absorber_is_the_exact_one() -> None:
    # What the table says instead of a number: eq. (8) is exact.
    base = Params.from_yaml(CONFIG / 'paper_classical.yaml')
    exact = run(base, 300.0).metrics.a_ss
    paper = run(base.with_overrides({'model.formulation': 'paper'}), 300.0).metrics.a_ss
    assert paper == exact
