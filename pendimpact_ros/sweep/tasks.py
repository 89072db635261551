"""
What one run of a sweep is and does.

A :class:`Run` is a parameter set of a sweep, identified in the results table by its
:attr:`Run.key` (its varied values as written there, :func:`format_value`). What a
worker gets is a :class:`Task`, plain data that pickles small; :func:`run_task`
simulates it and returns an :class:`Outcome` (the metrics, or the error as a status:
never an exception), which :func:`result_row` turns into the run's row. The engine is
imported only when a task runs, so that sweep files can be checked without it.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path
from typing import Any, Iterable, Mapping, Sequence

from pendimpact_ros.core.errors import IntegrationError, PendimpactError
from pendimpact_ros.core.metrics import METRIC_NAMES
from pendimpact_ros.core.param_specs import spec
from pendimpact_ros.core.params import Params
from pendimpact_ros.sweep.outputs import write_output

#: The status of a run that went well; any other status is the error of a failed one.
OK = 'ok'


def format_value(value: Any) -> str:
    """
    Return a parameter or metric value as a results table writes it.

    Floats use Python's shortest round-trip form, so ``float(text) == value`` exactly
    (``nan``, ``inf`` included); lists are JSON; booleans ``true``/``false``.
    """
    if isinstance(value, bool):
        return 'true' if value else 'false'
    if isinstance(value, float):
        return repr(value)
    if isinstance(value, (tuple, list)):
        return json.dumps([float(v) for v in value])
    return str(value)


def parse_value(name: str, text: str) -> Any:
    """Read back a value of parameter ``name`` written by :func:`format_value`."""
    kind = spec(name).kind
    if kind == 'float':
        return float(text)
    if kind == 'int':
        return int(text)
    if kind == 'bool':
        return text == 'true'
    if kind == 'float[]':
        return tuple(float(v) for v in json.loads(text))
    return text


@dataclasses.dataclass(frozen=True)
class Run:
    """
    One parameter set of a sweep.

    Attributes
    ----------
    index
        Position in the sweep, from 0.
    values
        Values of the sweep's varied parameters (``Sweep.columns``), as validated.
    params
        The complete parameter set of the run.

    """

    index: int
    values: tuple[Any, ...]
    params: Params

    @property
    def key(self) -> tuple[str, ...]:
        """Return the values as written in the table: what identifies the run there."""
        return tuple(format_value(v) for v in self.values)


@dataclasses.dataclass(frozen=True)
class Task:
    """
    One run as sent to a worker: plain data that pickles small.

    ``table`` is 'results' or 'bare'; ``outputs`` maps per-run output kinds to file
    paths.
    """

    table: str
    index: int
    params: Mapping[str, Any]
    duration: float
    steady_periods: int
    outputs: Mapping[str, str] = dataclasses.field(default_factory=dict)


@dataclasses.dataclass(frozen=True)
class Outcome:
    """
    The result of one task.

    ``metrics`` holds the values of :data:`~pendimpact_ros.core.metrics.METRIC_NAMES` in
    order, or None when the run failed; ``status`` is 'ok' or the error, one line.
    """

    table: str
    index: int
    metrics: tuple[float, ...] | None
    status: str


def result_row(run: Run, outcome: Outcome) -> list[str]:
    """Return the row of ``run`` in its table: key, metrics (empty if it failed), status."""
    metrics = [format_value(m) for m in outcome.metrics or ()]
    metrics += [''] * (len(METRIC_NAMES) - len(metrics))
    return [*run.key, *metrics, outcome.status]


def run_task(task: Task) -> Outcome:
    """Simulate one task; any error becomes the outcome's status, never an exception."""
    # Imported here so that the sweep file can be checked without loading the engine.
    from pendimpact_ros.core.simulator import run as simulate

    try:
        params = Params(task.params)
        rate = float(params['sim.publish_rate']) if task.outputs else 0.0
        try:
            result = simulate(params, task.duration, steady_periods=task.steady_periods,
                              sample_rate=rate)
        except IntegrationError as exc:
            # A failed run's files hold what it simulated up to the failure.
            for key, file_name in task.outputs.items():
                write_output(key, Path(file_name), params, exc.output)
            raise
        for key, file_name in task.outputs.items():
            write_output(key, Path(file_name), params, result.output)
        metrics = tuple(result.metrics.to_dict().values())
        return Outcome(task.table, task.index, metrics, OK)
    except PendimpactError as exc:
        status = ' '.join(str(exc).split())
    except Exception as exc:  # noqa: B902 - one bad run must not end the sweep
        status = f'{type(exc).__name__}: {" ".join(str(exc).split())}'
    return Outcome(task.table, task.index, None, status or 'failed')


def run_tasks(tasks: Sequence[Task]) -> list[Outcome]:
    """Simulate a chunk of tasks: the unit of work sent to a worker process."""
    return [run_task(task) for task in tasks]


def warm_up(tasks: Iterable[Task]) -> None:
    """
    Load the engine's compiled code by a short run of each integrator the tasks use.

    Done in the parent before worker processes are forked, so that they inherit the
    loaded code instead of each loading the on-disk cache again (about 0.5 s each).
    """
    seen = set()
    for task in tasks:
        integrator = task.params.get('model.integrator')
        if integrator in seen:
            continue
        seen.add(integrator)
        short = dataclasses.replace(task, duration=min(task.duration, 1.0),
                                    steady_periods=1, outputs={})
        run_task(short)
