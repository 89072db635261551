"""The plots of a sweep, drawn here or in worker processes."""

from __future__ import annotations

from pathlib import Path
import shutil
import textwrap

from helpers.files import SINGLE, write
from pendimpact_ros.core.errors import PendimpactError
from pendimpact_ros.core.metrics import CONTACT_METRIC_NAMES, METRIC_NAMES
from pendimpact_ros.sweep.backends import ForkBackend
from pendimpact_ros.sweep.execution import execute
from pendimpact_ros.sweep.plots import axis_label, drawn_metrics, plot_sweep, value_label
from pendimpact_ros.sweep.schema import load_sweep
import pytest

pytest.importorskip('matplotlib')


def test_plots_drawn_in_workers_are_the_plots_drawn_here(tmp_path: Path) -> None:
    sweep = load_sweep(write(tmp_path, textwrap.dedent(f"""\
        base: {SINGLE}
        duration: 10
        steady_periods: 2
        vary:
          excitation.frequency: [1.3, 1.5, 1.7]
          absorber.mass_ratio: [0.02, 0.04]
        """)))
    execute(sweep, tmp_path / 'here', ForkBackend(2))
    shutil.copytree(tmp_path / 'here', tmp_path / 'workers')
    here = plot_sweep(sweep, tmp_path / 'here', jobs=1)
    workers = plot_sweep(sweep, tmp_path / 'workers', jobs=2)
    # A rigid sweep has no contacts: no (empty) plots of their metrics.
    assert [p.name for p in here] == [p.name for p in workers] == [
        f'{m}.png' for m in METRIC_NAMES if m not in CONTACT_METRIC_NAMES]
    assert not any((tmp_path / 'here' / f'{m}.png').exists() for m in CONTACT_METRIC_NAMES)
    for a, b in zip(here, workers):
        assert a.read_bytes() == b.read_bytes(), a.name
    # An error in a worker (here: a folder where a figure goes) is one error here.
    (tmp_path / 'workers' / 'a_max.png').unlink()
    (tmp_path / 'workers' / 'a_max.png').mkdir()
    with pytest.raises(PendimpactError, match='drawing the plots failed: IsADirectoryError'):
        plot_sweep(sweep, tmp_path / 'workers', jobs=2)


def test_contact_metrics_are_drawn_when_a_run_has_compliant_contacts(tmp_path: Path) -> None:
    sweep = load_sweep(write(tmp_path, textwrap.dedent(f"""\
        base: {SINGLE}
        duration: 10
        vary:
          model.contact: [rigid, hunt_crossley]
        """)))
    assert drawn_metrics(sweep) == list(METRIC_NAMES)


def test_legends_and_axes_say_what_a_reader_reads() -> None:
    assert value_label('absorber.type', 'single') == 'single stop'
    assert value_label('absorber.type', 'classical') == 'classical absorber'
    assert value_label('model.contact', 'hunt_crossley') == 'Hunt–Crossley contact'
    assert value_label('absorber.pendulum_frequency', 0.75) == 'ω = 0.75 rad/s'
    assert value_label('contact.damping_model', 'lankarani_nikravesh') == (
        'damping = lankarani nikravesh')
    assert axis_label('excitation.frequency') == 'excitation frequency Ω [rad/s]'
    for name in ('absorber.type', 'model.contact', 'absorber.mass_ratio'):
        assert name not in value_label(name, 'x' if 'type' in name else 0.1)
