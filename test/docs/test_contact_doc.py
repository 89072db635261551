"""docs/contact.md tells the truth: its restitution table is what the engine returns."""

from __future__ import annotations

from helpers.markdown import read, table
from pendimpact_ros.core.params import Params
from pendimpact_ros.core.simulator import Simulator
import pytest

PAGE = read('docs/contact.md')
MODELS = ('flores', 'lankarani_nikravesh', 'gonthier', 'kelvin_voigt')


def restitution(model: str, r: float) -> float:
    """Return what an isolated contact of a free impactor against a wall returns."""
    contact = 'kelvin_voigt' if model == 'kelvin_voigt' else 'hunt_crossley'
    damping = 'flores' if model == 'kelvin_voigt' else model
    params = Params({
        'absorber.type': 'classical', 'structure.natural_frequency': 1e-7,
        'structure.damping': 0.0, 'excitation.amplitude': 0.0, 'absorber.gap': 0.01,
        'initial.state': [0.0, 0.0, 0.0, 1.0], 'absorber.restitution': r,
        'model.contact': contact, 'contact.damping_model': damping,
        'contact.stiffness': 1e7, 'model.rtol': 1e-12, 'model.atol': 1e-15})
    event = next(iter(Simulator(params).advance_to(0.1).impacts))
    return float(event.v_after / -event.v_before)


@pytest.mark.parametrize('row', table(PAGE, '| requested r |'), ids=lambda row: row[0])
def test_the_restitution_table(row: list[str]) -> None:
    r = float(row[0])
    assert [float(v) for v in row[1:]] == [round(restitution(m, r), 4) for m in MODELS]
