"""
The results table of a sweep (``results.csv``) and its output folder.

A :class:`ResultsTable` has a header (the varied parameters, the metrics of
:data:`~pendimpact_ros.core.metrics.METRIC_NAMES`, ``status``), then one row per
finished run, appended as runs finish and flushed after each chunk, so that an
interrupted sweep keeps what it did; reopened, it says which runs are still
:attr:`~ResultsTable.pending` (resume). Once every run has its row, the rows are put in
sweep order, so that the file does not depend on how the runs were spread over workers.
:func:`read_results` reads a table back; :func:`prepare_output` creates the output
folder or checks, by the fingerprint in ``sweep.json``, that it holds an earlier part
of the same sweep. :class:`CsvLog` and :func:`open_folder` are the resumable table and
folder for other programs too (the optimizer's history).
"""

from __future__ import annotations

import csv
import dataclasses
import io
import json
import math
import os
from pathlib import Path
from typing import Any, Callable, IO, Iterator, Mapping, Sequence

from pendimpact_ros.core.errors import ConfigError
from pendimpact_ros.core.metrics import METRIC_NAMES
from pendimpact_ros.sweep.schema import Sweep
from pendimpact_ros.sweep.tasks import Outcome, parse_value, result_row, Run

#: File names in the output folder.
RESULTS_FILE = 'results.csv'
BARE_FILE = 'bare.csv'
MANIFEST_FILE = 'sweep.json'

#: The last column of a results table.
STATUS = 'status'


class CsvLog:
    """
    A CSV file of rows appended as they come, under a fixed header.

    What a resumable output folder keeps: a sweep's results, an optimizer's history.
    :meth:`rows` reads an existing file back, dropping a last row cut short by a kill;
    :meth:`write` appends (the header first, into a new or empty file), :meth:`flush`
    pushes the rows to the file and :meth:`close` closes it (idempotent). ``owner``
    names what the file is of in messages ('sweep', 'problem').
    """

    def __init__(self, path: Path, header: Sequence[str], owner: str) -> None:
        self.path = path
        self.header = list(header)
        self.owner = owner
        self._file: IO[str] | None = None
        self._writer: Any = None

    def rows(self) -> Iterator[tuple[int, list[str]]]:
        """
        Yield ``(line number, row)`` for every row of the file, if there is one.

        Raises
        ------
        ConfigError
            If its header is not :attr:`header`, or a row has another number of fields.

        """
        if not self.path.exists():
            return
        with open(self.path, 'r+', encoding='utf-8', newline='') as f:
            text = f.read()
            if text and not text.endswith('\n'):
                # The last row was cut short (the program was killed while writing it).
                keep = text.rfind('\n') + 1
                f.truncate(len(text[:keep].encode('utf-8')))
                text = text[:keep]
        reader = csv.reader(io.StringIO(text))
        header = next(reader, None)
        if header is None:
            return
        if header != self.header:
            raise ConfigError(f'{self.path}: its columns ({", ".join(header)}) are not '
                              f'this {self.owner}\'s ({", ".join(self.header)}): use another '
                              '--out')
        for line, row in enumerate(reader, start=2):
            if len(row) != len(self.header):
                raise ConfigError(f'{self.path}:{line}: expected {len(self.header)} fields, '
                                  f'found {len(row)}: the file is damaged')
            yield line, row

    def write(self, row: Sequence[str]) -> None:
        """Append ``row`` (flushed by :meth:`flush`)."""
        if self._file is None:
            new = not self.path.exists() or self.path.stat().st_size == 0
            self._file = open(self.path, 'a', encoding='utf-8', newline='')
            self._writer = csv.writer(self._file, lineterminator='\n')
            if new:
                self._writer.writerow(self.header)
        self._writer.writerow(row)

    def flush(self) -> None:
        """Push the rows written so far to the file."""
        if self._file is not None:
            self._file.flush()

    def close(self) -> None:
        """Close the file (idempotent)."""
        if self._file is not None:
            self._file.close()
            self._file = None


class ResultsTable:
    """
    A results file: a header, then one row per finished run, appended as runs finish.

    Parameters
    ----------
    path
        The CSV file.
    columns
        The varied parameters, the first columns.
    runs
        The runs the table is for; an existing file's rows must each be one of them.

    """

    def __init__(self, path: Path, columns: Sequence[str], runs: Sequence[Run]) -> None:
        self.path = path
        self.columns = tuple(columns)
        self.header = [*self.columns, *METRIC_NAMES, STATUS]
        self.runs = tuple(runs)
        self._by_key = {run.key: run for run in self.runs}
        self.done: dict[int, list[str]] = {}
        self._log = CsvLog(path, self.header, 'sweep')
        for line, row in self._log.rows():
            run = self._by_key.get(tuple(row[:len(self.columns)]))
            if run is None:
                label = ', '.join(f'{c} = {v}' for c, v in zip(self.columns, row))
                raise ConfigError(f'{self.path}:{line}: the row {label} is not a run of '
                                  'this sweep any more: use another --out')
            self.done[run.index] = row

    @property
    def pending(self) -> list[Run]:
        """Return the runs without a row yet, in sweep order."""
        return [run for run in self.runs if run.index not in self.done]

    def append(self, outcome: Outcome) -> None:
        """Write the row of a finished run (flushed by :meth:`flush`)."""
        run = self.runs[outcome.index]
        row = result_row(run, outcome)
        self._log.write(row)
        self.done[run.index] = row

    def flush(self) -> None:
        """Push the rows written so far to the file."""
        self._log.flush()

    def close(self) -> None:
        """
        Close the file; once every run has its row, put the rows in sweep order.

        The order of a finished table is then the same however the runs were spread
        over workers, so two runs of one sweep give identical files.
        """
        self._log.close()
        if len(self.done) != len(self.runs) or not self.runs:
            return
        tmp = self.path.with_name(self.path.name + '.tmp')
        with open(tmp, 'w', encoding='utf-8', newline='') as f:
            writer = csv.writer(f, lineterminator='\n')
            writer.writerow(self.header)
            writer.writerows(self.done[run.index] for run in self.runs)
        os.replace(tmp, self.path)


@dataclasses.dataclass(frozen=True)
class Table:
    """
    A results file read back.

    Attributes
    ----------
    columns
        The varied parameters.
    rows
        One mapping per row: parameter values typed as declared, metrics as floats
        (nan where a run failed), and ``status``.
    keys
        The varied values of each row as written.

    """

    columns: tuple[str, ...]
    rows: tuple[Mapping[str, Any], ...]
    keys: tuple[tuple[str, ...], ...] = ()

    def by_key(self) -> dict[tuple[str, ...], Mapping[str, Any]]:
        """Return the rows by their varied values as written (:attr:`Run.key`)."""
        return dict(zip(self.keys, self.rows))


def read_results(path: str | Path) -> Table:
    """Read a ``results.csv`` (or ``bare.csv``) written by a sweep."""
    path = Path(path)
    with open(path, encoding='utf-8', newline='') as f:
        reader = csv.reader(f)
        header = next(reader, None)
        if header is None or header[-1] != STATUS:
            raise ConfigError(f'{path}: not a results table (no {STATUS} column)')
        first_metric = header.index(METRIC_NAMES[0]) if METRIC_NAMES[0] in header else -1
        if first_metric < 0 or tuple(header[first_metric:-1]) != METRIC_NAMES:
            raise ConfigError(f'{path}: not a results table (its metric columns differ)')
        columns = tuple(header[:first_metric])
        rows = []
        keys = []
        for row in reader:
            if len(row) != len(header):
                continue
            keys.append(tuple(row[:first_metric]))
            entry: dict[str, Any] = {c: parse_value(c, v) for c, v in zip(columns, row)}
            for name, text in zip(METRIC_NAMES, row[first_metric:-1]):
                entry[name] = float(text) if text else math.nan
            entry[STATUS] = row[-1]
            rows.append(entry)
    return Table(columns, tuple(rows), tuple(keys))


# -- the output folder --------------------------------------------------------------


def prepare_output(out: Path, sweep: Sweep, *, mode: str = 'offline') -> None:
    """
    Create the output folder or check that it holds an earlier part of this sweep.

    Raises
    ------
    ConfigError
        If ``out`` holds results of a different sweep (the message says what differs),
        or results not written by a sweep.

    """
    open_folder(out, MANIFEST_FILE, RESULTS_FILE, 'sweep',
                {'sweep_file': str(sweep.path.resolve()),
                 'fingerprint': sweep.fingerprint(mode), 'runs': len(sweep),
                 'describe': sweep.describe(mode)},
                difference, 'holds results of a different sweep ({why}); they would not '
                'be valid for this one')


def open_folder(out: Path, manifest_name: str, table_name: str, program: str,
                document: Mapping[str, Any],
                difference: Callable[[Mapping[str, Any], Mapping[str, Any]], str],
                refusal: str) -> None:
    """
    Create a resumable output folder, or check by its manifest that it is for this work.

    The manifest ``manifest_name``, ``document`` as JSON (with its ``fingerprint`` and
    ``describe``), sits beside the table ``table_name`` that ``program`` appends to. An
    existing manifest must hold the same fingerprint, or the folder is refused with
    ``refusal``, whose ``{why}`` is ``difference(stored describe, document's)``. A table
    without a manifest was not written by ``program``, and is refused too.

    Raises
    ------
    ConfigError
        If the folder holds other work, a damaged manifest, or a foreign table.

    """
    manifest = out / manifest_name
    if manifest.exists():
        try:
            stored = json.loads(manifest.read_text(encoding='utf-8'))
            old = stored['describe']
            fingerprint = stored['fingerprint']
        except (OSError, ValueError, KeyError, TypeError):
            raise ConfigError(f'{manifest}: damaged; remove {out} or use another '
                              '--out') from None
        if fingerprint != document['fingerprint']:
            why = difference(old, document['describe'])
            raise ConfigError(f'{out} {refusal.format(why=why)}: use another --out, or '
                              'remove it')
    elif (out / table_name).exists():
        raise ConfigError(f'{out / table_name} exists but was not written by {program} (no '
                          f'{manifest_name}): use another --out')
    out.mkdir(parents=True, exist_ok=True)
    if not manifest.exists():
        tmp = manifest.with_name(manifest.name + '.tmp')
        tmp.write_text(json.dumps(document, indent=2) + '\n', encoding='utf-8')
        os.replace(tmp, manifest)


def difference(old: Mapping[str, Any], new: Mapping[str, Any]) -> str:
    """
    Say in words how two descriptions of an output folder's work differ.

    The first entry that differs, in the order of ``new`` (``describe()`` of a sweep or
    a problem: layout and version first), then the first parameter of ``common``.
    """
    for key in [*new, *(k for k in sorted(old) if k not in new)]:
        if key != 'common' and old.get(key) != new.get(key):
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
