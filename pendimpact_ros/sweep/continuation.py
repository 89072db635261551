"""
A sweep file's ``continuation: up|down|both``: its one parameter stepped as a branch.

Instead of independent runs from ``initial.state``, the values of the one ``vary``
entry are stepped up, down, or up and back down, each point settling for
``settle_periods`` excitation periods from where the previous one ended, with the
excitation phase continuous: the machinery of ``analyze continuation``
(:mod:`pendimpact_ros.analysis.continuation`), so that coexisting motions show as two
branches with their jumps. :func:`run_continuation` writes what ``analyze continuation``
writes: ``continuation.csv`` and the response, bifurcation and section plots. The
points of a branch follow each other, so they run in this process, one after the
other; a second call computes them again.

The checks are here without the engine, for the sweep file's reader.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

from pendimpact_ros.core.errors import ConfigError
from pendimpact_ros.core.param_specs import spec

if TYPE_CHECKING:   # the engine loads only for a run
    from pendimpact_ros.analysis.continuation import Point
    from pendimpact_ros.sweep.schema import Sweep

#: The directions of ``continuation:``.
CONTINUATION_DIRECTIONS = ('up', 'down', 'both')
#: Sections of the parameters that may vary along a continuation: the physical ones that
#: a running simulator can change (not absorber.type, model.*, initial.state, sim.*).
CONTINUATION_SECTIONS = ('structure.', 'excitation.', 'absorber.')
#: Excitation periods a point settles for, unless the file says ``settle_periods``.
DEFAULT_SETTLE_PERIODS = 200


def check_continuable(name: str, where: str = '') -> None:
    """Refuse a parameter that cannot vary along a continuation."""
    declared = spec(name)
    if declared.kind != 'float' or not name.startswith(CONTINUATION_SECTIONS) or (
            declared.read_only):
        raise ConfigError(
            f'{where}{name} cannot vary along a continuation: allowed are the physical '
            'parameters structure.*, excitation.* and absorber.* (not absorber.type)')


def run_continuation(sweep: Sweep, out: Path, *, plots: bool = True) -> list[Point]:
    """
    Run the branches of ``sweep`` (``continuation`` set) and write its files into ``out``.

    Returns the points, branch by branch (see
    :func:`pendimpact_ros.analysis.continuation.continuation`).
    """
    from pendimpact_ros.analysis import continuation as cont
    from pendimpact_ros.core.params import Params

    if not sweep.continuation:
        raise ValueError(f'{sweep.path} is not a continuation')
    name = sweep.columns[0]
    values = [float(run.values[0]) for run in sweep.runs]
    params = Params(sweep.common)
    out.mkdir(parents=True, exist_ok=True)
    points = cont.continuation(params, name, values, direction=sweep.continuation,
                               settle_periods=sweep.settle_periods,
                               steady_periods=sweep.steady_periods)
    cont.write_files(out, params, name, points, plots=plots)
    return points
