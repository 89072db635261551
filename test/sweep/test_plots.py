"""The plots of a sweep, drawn here or in worker processes."""

from __future__ import annotations

from pathlib import Path
import shutil
import textwrap

from helpers.files import SINGLE, write
from pendimpact_ros.core.errors import PendimpactError
from pendimpact_ros.core.metrics import METRIC_NAMES
from pendimpact_ros.sweep.backends import ForkBackend
from pendimpact_ros.sweep.execution import execute
from pendimpact_ros.sweep.plots import plot_sweep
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
    assert [p.name for p in here] == [p.name for p in workers] == [
        f'{m}.png' for m in METRIC_NAMES]
    for a, b in zip(here, workers):
        assert a.read_bytes() == b.read_bytes(), a.name
    # An error in a worker (here: a folder where a figure goes) is one error here.
    (tmp_path / 'workers' / 'a_max.png').unlink()
    (tmp_path / 'workers' / 'a_max.png').mkdir()
    with pytest.raises(PendimpactError, match='drawing the plots failed: IsADirectoryError'):
        plot_sweep(sweep, tmp_path / 'workers', jobs=2)
