"""
A run that did not end ok is never drawn as a result, whatever values its row keeps.

A live run that lost samples (the node published faster than the sweep read) keeps
the metrics of the samples it got, with a status that says so; the plots used to draw
them as a point of the curve while saying "1 failed runs not shown".
"""

from __future__ import annotations

import csv
from pathlib import Path

from helpers.files import write
from pendimpact_ros.core.metrics import METRIC_NAMES
from pendimpact_ros.sweep import plots
from pendimpact_ros.sweep.results import RESULTS_FILE, STATUS
from pendimpact_ros.sweep.schema import load_sweep
from pendimpact_ros.sweep.tasks import OK

SWEEP = """
duration: 50
steady_periods: 2
vary:
  absorber.restitution: [0.2, 0.5, 0.8]
"""
INCOMPLETE = 'incomplete: 40 of 5000 samples were lost'


def draw(tmp_path: Path, name: str, middle: tuple[str, str]) -> bytes:
    """Plot a_max of a made-up table whose middle row has (a_max, status) ``middle``."""
    out = tmp_path / name
    out.mkdir()
    sweep = load_sweep(write(tmp_path, SWEEP))
    values = [('1.0', OK), middle, ('3.0', OK)]
    with open(out / RESULTS_FILE, 'w', newline='') as f:
        table = csv.writer(f)
        table.writerow(['absorber.restitution', *METRIC_NAMES, STATUS])
        for run, (a_max, status) in zip(sweep.runs, values):
            table.writerow([run.key[0], a_max, *['0.5'] * (len(METRIC_NAMES) - 1), status])
    (written,) = plots.plot_sweep(sweep, out, metrics=('a_max',))
    return written.read_bytes()


def test_an_incomplete_run_is_drawn_as_no_run(tmp_path: Path) -> None:
    with_values = draw(tmp_path, 'with_values', ('2.6', INCOMPLETE))
    without = draw(tmp_path, 'without', ('', INCOMPLETE))
    assert with_values == without
    # The check can fail: the same value, ok, is drawn.
    assert draw(tmp_path, 'ok', ('2.6', OK)) != without
