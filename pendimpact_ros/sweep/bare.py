"""
The bare-structure runs a sweep's plots compare with.

Each is a sweep run with ``absorber.type: none`` and the absorber at rest, kept in
``bare.csv`` beside the results. Runs that differ only in what does not change the
structure alone (the absorber's parameters, the formulation) share one.
"""

from __future__ import annotations

from pendimpact_ros.core.params import Params
from pendimpact_ros.sweep.schema import Sweep
from pendimpact_ros.sweep.tasks import format_value, Run

#: Parameters that do not change the structure without absorber: the absorber's, and the
#: formulation (the two differ only in the absorber's mass on x).
BARE_IRRELEVANT = ('absorber.', 'model.formulation')


def bare_columns(sweep: Sweep) -> tuple[str, ...]:
    """Return the varied parameters that change the structure without absorber."""
    return tuple(c for c in sweep.columns if not c.startswith(BARE_IRRELEVANT))


def bare_params(params: Params) -> Params:
    """Return ``params`` for the structure alone: no absorber, absorber coordinates 0."""
    x0, xd0, _, _ = params['initial.state']
    return params.with_overrides({'absorber.type': 'none', 'model.formulation': 'exact',
                                  'initial.state': [x0, xd0, 0.0, 0.0]})


def bare_key(sweep: Sweep, run: Run) -> tuple[str, ...]:
    """Return the key, in the bare table, of the bare-structure run ``run`` compares with."""
    params = bare_params(run.params)
    return tuple(format_value(params[c]) for c in bare_columns(sweep))


def bare_runs(sweep: Sweep) -> tuple[Run, ...]:
    """
    Return the distinct runs of the bare structure the sweep's plots compare with.

    Each is a sweep run with ``absorber.type: none`` and the absorber at rest; runs that
    differ only in absorber parameters share one. None if every run is already bare.
    """
    if all(run.params.absorber_type == 'none' for run in sweep.runs):
        return ()
    columns = bare_columns(sweep)
    found: dict[tuple[str, ...], Run] = {}
    for run in sweep.runs:
        key = bare_key(sweep, run)
        if key not in found:
            params = bare_params(run.params)
            found[key] = Run(len(found), tuple(params[c] for c in columns), params)
    return tuple(found.values())
