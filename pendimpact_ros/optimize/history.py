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

import csv
import io
import json
import math
import os
from pathlib import Path
from typing import Any, IO

from pendimpact_ros.core.errors import ConfigError
from pendimpact_ros.optimize.evaluate import DesignResult
from pendimpact_ros.optimize.problem import Design, METRIC_COLUMNS, Problem
from pendimpact_ros.sweep.results import STATUS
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
        self._file: IO[str] | None = None
        self._writer: Any = None
        if path.exists():
            self._read()

    def __len__(self) -> int:
        return len(self.results)

    def get(self, design: Design) -> DesignResult | None:
        """Return what ``design`` gave, if it was evaluated."""
        return self.results.get(design)

    def _read(self) -> None:
        with open(self.path, 'r+', encoding='utf-8', newline='') as f:
            text = f.read()
            if text and not text.endswith('\n'):
                keep = text.rfind('\n') + 1
                f.truncate(len(text[:keep].encode('utf-8')))
                text = text[:keep]
        reader = csv.reader(io.StringIO(text))
        header = next(reader, None)
        if header is None:
            return
        if header != self.header:
            raise ConfigError(f'{self.path}: its columns ({", ".join(header)}) are not '
                              f'this problem\'s ({", ".join(self.header)}): use another '
                              '--out')
        n = len(self.names)
        for line, row in enumerate(reader, start=2):
            if len(row) != len(self.header):
                raise ConfigError(f'{self.path}:{line}: expected {len(self.header)} fields, '
                                  f'found {len(row)}: the file is damaged')
            try:
                design = tuple(float(v) for v in row[1:1 + n])
                status = row[-1]
                values = ({c: float(v) for c, v in zip(METRIC_COLUMNS, row[1 + n:-1])}
                          if status == OK else {})
            except ValueError:
                raise ConfigError(f'{self.path}:{line}: a value is not a number: the file '
                                  'is damaged') from None
            self.results.setdefault(design, DesignResult(values, status))

    def add(self, design: Design, result: DesignResult) -> None:
        """Keep ``result`` and write its row (flushed by :meth:`flush`)."""
        if design in self.results:
            return
        self.results[design] = result
        if self._file is None:
            new = not self.path.exists() or self.path.stat().st_size == 0
            self._file = open(self.path, 'a', encoding='utf-8', newline='')
            self._writer = csv.writer(self._file, lineterminator='\n')
            if new:
                self._writer.writerow(self.header)
        metrics = [format_value(result.values[c]) if result.ok else ''
                   for c in METRIC_COLUMNS]
        self._writer.writerow([str(len(self.results)), *map(format_value, design),
                               *metrics, result.status])

    def flush(self) -> None:
        """Push the rows written so far to the file."""
        if self._file is not None:
            self._file.flush()

    def close(self) -> None:
        """Close the file (idempotent)."""
        if self._file is not None:
            self._file.close()
            self._file = None


def prepare_output(out: Path, problem: Problem) -> None:
    """
    Create the output folder, or check that its history is of the same runs.

    Raises
    ------
    ConfigError
        If ``out`` holds the history of other runs (the message says what differs) or
        a history not written by optimize.

    """
    manifest = out / MANIFEST_FILE
    described = problem.describe()
    if manifest.exists():
        try:
            stored = json.loads(manifest.read_text(encoding='utf-8'))
            old = stored['describe']
            fingerprint = stored['fingerprint']
        except (OSError, ValueError, KeyError, TypeError):
            raise ConfigError(f'{manifest}: damaged; remove {out} or use another '
                              '--out') from None
        if fingerprint != problem.fingerprint():
            raise ConfigError(f'{out} holds designs judged on other runs '
                              f'({_difference(old, described)}); their metrics would not be '
                              'valid here: use another --out, or remove it')
    elif (out / HISTORY_FILE).exists():
        raise ConfigError(f'{out / HISTORY_FILE} exists but was not written by optimize (no '
                          f'{MANIFEST_FILE}): use another --out')
    out.mkdir(parents=True, exist_ok=True)
    if not manifest.exists():
        document = {'file': str(problem.path.resolve()),
                    'fingerprint': problem.fingerprint(), 'describe': described}
        tmp = manifest.with_name(manifest.name + '.tmp')
        tmp.write_text(json.dumps(document, indent=2) + '\n', encoding='utf-8')
        os.replace(tmp, manifest)


def _difference(old: dict[str, Any], new: dict[str, Any]) -> str:
    """Say in words how two :meth:`Problem.describe` results differ."""
    for key in sorted(set(old) | set(new)):
        if key == 'common':
            continue
        if old.get(key) != new.get(key):
            return f'{key} was {_brief(old.get(key))}, now {_brief(new.get(key))}'
    old_common = old.get('common') or {}
    new_common = new.get('common') or {}
    for name in sorted(set(old_common) | set(new_common)):
        if old_common.get(name) != new_common.get(name):
            return f'{name} was {old_common.get(name)!r}, now {new_common.get(name)!r}'
    return 'the fingerprint differs'


def _brief(value: Any) -> str:
    text = json.dumps(value)
    return text if len(text) <= 60 else text[:57] + '...'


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
