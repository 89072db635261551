"""
The output folder's memory: ``history.csv``, every design evaluated, and its manifest.

``history.csv`` has one row per design in the order they were first computed: the
design variables, each metric reduced max, mean and min over the design's runs, and
``status``. Values are written in Python's shortest round-trip form, so a design read
back is the same float tuple the optimizer asked for, and its metrics are the ones it
was given: the table is the cache through which a second run with the same folder
computes nothing twice and replays the first exactly. ``optimize.json`` holds the
fingerprint of the runs that judge a design (:meth:`Problem.describe`); a folder made
for other runs is refused.
"""

from __future__ import annotations

import json
import math
import os
from pathlib import Path
from typing import Any

from pendimpact_ros.core.errors import ConfigError
from pendimpact_ros.optimize.evaluate import DesignResult
from pendimpact_ros.optimize.problem import Design, METRIC_COLUMNS, Problem
from pendimpact_ros.sweep.results import CsvLog, difference, open_folder, STATUS
from pendimpact_ros.sweep.tasks import format_value, OK

HISTORY_FILE = 'history.csv'
MANIFEST_FILE = 'optimize.json'
EVALUATION = 'evaluation'


class History:
    """
    The designs evaluated so far, by design; appended to ``history.csv`` as they come.

    Parameters
    ----------
    path
        The CSV file; the rows of an existing one are read (a last row cut short by a
        kill is dropped).
    names
        The design variables, the first columns after ``evaluation``.

    """

    def __init__(self, path: Path, names: tuple[str, ...]) -> None:
        self.path = path
        self.names = names
        self.header = [EVALUATION, *names, *METRIC_COLUMNS, STATUS]
        self.results: dict[Design, DesignResult] = {}
        self._log = CsvLog(path, self.header, 'problem')
        n = len(self.names)
        for line, row in self._log.rows():
            try:
                design = tuple(float(v) for v in row[1:1 + n])
                status = row[-1]
                values = ({c: float(v) for c, v in zip(METRIC_COLUMNS, row[1 + n:-1])}
                          if status == OK else {})
            except ValueError:
                raise ConfigError(f'{self.path}:{line}: a value is not a number: the file '
                                  'is damaged') from None
            self.results.setdefault(design, DesignResult(values, status))

    def __len__(self) -> int:
        return len(self.results)

    def get(self, design: Design) -> DesignResult | None:
        """Return what ``design`` gave, if it was evaluated."""
        return self.results.get(design)

    def add(self, design: Design, result: DesignResult) -> None:
        """Keep ``result`` and write its row (flushed by :meth:`flush`)."""
        if design in self.results:
            return
        self.results[design] = result
        metrics = [format_value(result.values[c]) if result.ok else ''
                   for c in METRIC_COLUMNS]
        self._log.write([str(len(self.results)), *map(format_value, design), *metrics,
                         result.status])

    def flush(self) -> None:
        """Push the rows written so far to the file."""
        self._log.flush()

    def close(self) -> None:
        """Close the file (idempotent)."""
        self._log.close()


def prepare_output(out: Path, problem: Problem) -> None:
    """
    Create the output folder, or check that its history is of the same runs.

    Raises
    ------
    ConfigError
        If ``out`` holds the history of other runs (the message says what differs) or
        a history not written by optimize.

    """
    open_folder(out, MANIFEST_FILE, HISTORY_FILE, 'optimize',
                {'file': str(problem.path.resolve()), 'fingerprint': problem.fingerprint(),
                 'describe': problem.describe()},
                difference, 'holds designs judged on other runs ({why}); their metrics '
                'would not be valid here')


def write_json(path: Path, document: Any) -> None:
    """Write ``document`` as JSON (nan as null), replacing ``path`` in one step."""
    tmp = path.with_name(path.name + '.tmp')
    tmp.write_text(json.dumps(_strict(document), indent=2) + '\n', encoding='utf-8')
    os.replace(tmp, path)


def _strict(value: Any) -> Any:
    """Return ``value`` with non-finite floats as None: JSON has no nan."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {k: _strict(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_strict(v) for v in value]
    return value
