"""
A recording split into MCAP files of bounded size or duration, as rosbag2 splits a bag.

One :class:`~pendimpact_ros.recording.mcap_log.McapLog` keeps the index of every chunk
it wrote until its summary is written at the end: its memory grows with the recording
(about 1 MB per simulated hour at 100 Hz). :class:`SplitLog` writes the same records
into a sequence of files, ``NAME_0.mcap``, ``NAME_1.mcap``, ... beside ``record.path``
(``NAME.mcap``), closing one and opening the next once it holds ``max_size`` bytes or
``max_duration`` of simulated time; all it keeps from one file to the next is what
each file repeats at its start. With neither limit it writes ``record.path`` itself.

Each file is complete and readable alone: its header, every schema and channel known
so far (with the same ids, registered in the same order), the metadata records written
with ``repeat`` (the run's parameters; the last set in force), the last message of each
latched (transient-local) topic (robot_description, impacts/fields, /tf_static), stamped
with the file's first log time, then its own messages, summary and index. A
``pendimpact.split`` metadata record in each says its place in the set and the set's
identity, so that a reader (:func:`split_set`) takes the files of one recording in order
and nothing of another recording that left files of the same names.
"""

from __future__ import annotations

import os
from pathlib import Path
import re
from typing import Mapping, Sequence
import uuid

import numpy as np
import numpy.typing as npt

from pendimpact_ros.core.errors import RecorderError
from pendimpact_ros.core.records import NS_PER_S
from pendimpact_ros.core.topics import TOPICS
from pendimpact_ros.recording.mcap_log import CHUNK_SIZE, FLUSH_INTERVAL, McapLog

#: Name of the metadata record that places a file in its split set.
SPLIT_METADATA = 'pendimpact.split'


def split_path(path: str | os.PathLike[str], index: int) -> Path:
    """Return the name of file ``index`` of the set recorded to ``path``: NAME_index.mcap."""
    base = Path(path)
    return base.with_name(f'{base.stem}_{index}{base.suffix}')


def _member_name(path: str | os.PathLike[str]) -> re.Pattern[str]:
    base = Path(path)
    return re.compile(re.escape(base.stem) + r'_[0-9]+' + re.escape(base.suffix))


def is_member(path: str | os.PathLike[str], other: str | os.PathLike[str]) -> bool:
    """Tell whether ``other`` names a file ``NAME_N.mcap`` of a set recorded to ``path``."""
    return (os.path.realpath(Path(other).parent) == os.path.realpath(Path(path).parent)
            and _member_name(path).fullmatch(Path(other).name) is not None)


def existing_member(path: str | os.PathLike[str]) -> Path | None:
    """Return a file ``NAME_N.mcap`` of a set recorded to ``path`` that exists, or None."""
    base = Path(path)
    pattern = _member_name(path)
    try:
        found = sorted(p for p in base.parent.iterdir() if pattern.fullmatch(p.name))
    except OSError:
        return None
    return found[0] if found else None


def first_file(path: str | os.PathLike[str], *, max_size: int = 0,
               max_duration: float = 0.0) -> Path:
    """Return the first file a recording to ``path`` writes (``path`` unless it splits)."""
    return split_path(path, 0) if max_size or max_duration else Path(path)


def describe(path: str | os.PathLike[str], *, max_size: int = 0,
             max_duration: float = 0.0) -> str:
    """Name the file(s) of a recording to ``path`` for a message."""
    if not (max_size or max_duration):
        return str(path)
    return f'{split_path(path, 0)}, {split_path(path, 1).name}, ...'


class SplitLog:
    """
    Writes a recording as :class:`McapLog` does, into files of bounded size or duration.

    The interface is McapLog's (channel ids stay the same from file to file);
    ``add_metadata(..., repeat=True)`` marks a record that every later file repeats (the
    last one of each name). A file ends at a chunk boundary between two log times, once
    it holds ``max_size`` bytes (so it may pass that by up to a chunk and its summary) or
    before the first message ``max_duration`` after its first one. Not thread-safe.

    Parameters
    ----------
    path
        ``record.path``: the file to write, or the name the files of the set derive from.
    overwrite
        Replace existing files; otherwise an existing one is refused.
    namespace
        Namespace relative topic names resolve in.
    max_size
        Bytes after which a file is closed and the next begun (0: no limit).
    max_duration
        Simulated time [s] a file covers at most (0: no limit).
    log_time_offset, chunk_size, flush_interval
        Of each file (:class:`McapLog`).

    Raises
    ------
    RecorderError
        If a limit is negative or not finite, or the first file exists (and
        ``overwrite`` is false) or cannot be created.

    """

    def __init__(self, path: str | os.PathLike[str], *, overwrite: bool = False,
                 namespace: str = '', log_time_offset: int = 0, max_size: int = 0,
                 max_duration: float = 0.0, chunk_size: int = CHUNK_SIZE,
                 flush_interval: float = FLUSH_INTERVAL) -> None:
        if not (max_size >= 0 and np.isfinite(max_duration) and max_duration >= 0):
            raise RecorderError(f'cannot split a recording at {max_size!r} bytes or '
                                f'{max_duration!r} s: a limit is >= 0 (0 = none)')
        self.base = Path(path)
        self.splitting = bool(max_size or max_duration)
        self._overwrite = overwrite
        self._namespace = namespace
        #: Added to every simulated time to make its log time (McapLog), in every file.
        self.log_time_offset = int(log_time_offset)
        self._chunk_size = chunk_size
        self._flush_interval = flush_interval
        self._max_size = int(max_size)
        self._max_ns = int(round(max_duration * NS_PER_S))
        self._set_id = uuid.uuid4().hex
        #: The number of the file being written (0 first).
        self.index = 0
        self._names: dict[str, int] = {}
        self._latched: dict[int, tuple[int, bytes]] = {}
        self._repeat: dict[str, dict[str, str]] = {}
        self._file_start: int | None = None
        self._done_messages = 0
        self._log = self._open()

    def _open(self) -> McapLog:
        path = split_path(self.base, self.index) if self.splitting else self.base
        log = McapLog(path, overwrite=self._overwrite, namespace=self._namespace,
                      chunk_size=self._chunk_size, flush_interval=self._flush_interval,
                      log_time_offset=self.log_time_offset)
        if self.splitting:
            log.add_metadata(SPLIT_METADATA, {'index': str(self.index), 'set': self._set_id,
                                              'first': split_path(self.base, 0).name})
        return log

    @property
    def path(self) -> Path:
        """Return the file being written."""
        return self._log.path

    @property
    def messages(self) -> int:
        """Messages written so far, over all files (the repeated ones included)."""
        return self._done_messages + self._log.messages

    @property
    def files(self) -> int:
        """Files begun so far."""
        return self.index + 1

    @property
    def closed(self) -> bool:
        """Tell whether :meth:`close` has run."""
        return self._log.closed

    def channel(self, name: str) -> int:
        """Return the channel id of topic ``name``, registering it (see McapLog.channel)."""
        cid = self._log.channel(name)
        self._names.setdefault(name, cid)
        return cid

    def write(self, name: str, data: bytes, t_ns: int) -> None:
        """Write one CDR payload on topic ``name`` at simulated time ``t_ns`` [ns]."""
        self.write_batch(np.array([t_ns], dtype=np.int64),
                         np.array([self.channel(name)], dtype=np.int64), [data])

    def write_batch(self, t_ns: npt.NDArray[np.int64], channels: npt.NDArray[np.int64],
                    payloads: Sequence[bytes]) -> None:
        """Write messages (as McapLog.write_batch), beginning new files where due."""
        n = len(payloads)
        start = 0
        while start < n:
            if self._file_start is not None and self._full(int(t_ns[start])):
                self._next(int(t_ns[start]))
            if self._file_start is None:
                self._file_start = int(t_ns[start])
            stop = n
            if self._max_ns:
                stop = start + int(np.searchsorted(t_ns[start:], self._file_start + self._max_ns,
                                                   side='left'))
            if self._max_size:
                stop = self._piece_end(t_ns, payloads, start, stop)
            self._log.write_batch(t_ns[start:stop], channels[start:stop], payloads[start:stop])
            self._keep_latched(t_ns[start:stop], channels[start:stop], payloads, start)
            start = stop

    def _full(self, t_ns: int) -> bool:
        assert self._file_start is not None
        return bool((self._max_ns and t_ns >= self._file_start + self._max_ns)
                    or (self._max_size and self._log.size >= self._max_size))

    def _piece_end(self, t_ns: npt.NDArray[np.int64], payloads: Sequence[bytes],
                   start: int, stop: int) -> int:
        # About a chunk's worth, ending at a change of time: the size is looked at
        # between pieces, so a file passes max_size by at most about a chunk.
        total = 0
        end = start
        while end < stop and total < self._chunk_size:
            total += len(payloads[end])
            end += 1
        if end >= stop:
            return stop
        back = start + int(np.searchsorted(t_ns[start:end], t_ns[end], side='left'))
        if back > start:
            return back
        return start + int(np.searchsorted(t_ns[start:stop], t_ns[start], side='right'))

    def _keep_latched(self, t_ns: npt.NDArray[np.int64], channels: npt.NDArray[np.int64],
                      payloads: Sequence[bytes], offset: int) -> None:
        if not self.splitting:
            return
        for name, cid in self._names.items():
            if TOPICS[name].latched:
                where = np.flatnonzero(channels == cid)
                if len(where):
                    i = int(where[-1])
                    self._latched[cid] = (int(t_ns[i]), payloads[offset + i])

    def _next(self, t_ns: int) -> None:
        """Close the file and begin the next, with what each file repeats at ``t_ns``."""
        self._done_messages += self._log.messages
        self._log.close()
        self.index += 1
        self._log = self._open()
        for name in self._names:
            self._log.channel(name)
        for name, values in self._repeat.items():
            self._log.add_metadata(name, values)
        self._file_start = t_ns
        for cid, (_, payload) in sorted(self._latched.items()):
            self._log.write_batch(np.array([t_ns], dtype=np.int64),
                                  np.array([cid], dtype=np.int64), [payload])

    def add_metadata(self, name: str, values: Mapping[str, str], *,
                     repeat: bool = False) -> None:
        """Write a metadata record; with ``repeat``, every later file repeats the last one."""
        self._log.add_metadata(name, values)
        if repeat and self.splitting:
            self._repeat[name] = dict(values)

    def flush_if_due(self) -> None:
        """Write out buffered data if the flush interval has passed (McapLog.flush_if_due)."""
        self._log.flush_if_due()

    def flush(self) -> None:
        """Close the open chunk and hand everything written so far to the OS."""
        self._log.flush()

    def seconds_to_flush(self) -> float:
        """Return the wall time [s] until the next flush is due (0 if overdue)."""
        return self._log.seconds_to_flush()

    def close(self) -> None:
        """Write the summary of the last file and close it; calling it again does nothing."""
        self._log.close()

    def abandon(self) -> None:
        """Close the file being written as it is, without a summary (after a failed write)."""
        self._log.abandon()


def split_set(path: str | os.PathLike[str]) -> list[Path]:
    """
    Return the files of the recording at ``path``, in order.

    ``path`` may be one file (a file of a split set other than the first stands alone),
    the first file of a set (``NAME_0.mcap``: the files after it that belong to the same
    recording follow), the ``record.path`` a set was recorded with (``NAME.mcap``, which
    does not exist), or a folder holding one recording.

    Raises
    ------
    RecorderError
        If there is no such file, or a folder holds none or several recordings.

    """
    given = Path(path)
    if given.is_dir():
        given = _the_one_in(given)
    elif not given.exists() and split_path(given, 0).is_file():
        given = split_path(given, 0)
    if not given.is_file():
        raise RecorderError(f'cannot read {path}: no such file (nor a split set '
                            f'{split_path(path, 0).name}, ...)')
    place = split_record(given)
    if place is None or place.get('index') != '0':
        return [given]
    files = [given]
    base = given.with_name(given.stem[:-2] + given.suffix)
    while True:
        following = split_path(base, len(files))
        if not following.is_file():
            break
        their = split_record(following)
        if their is None or their.get('set') != place.get('set') \
                or their.get('index') != str(len(files)):
            break
        files.append(following)
    return files


def _the_one_in(folder: Path) -> Path:
    logs = sorted(p for p in folder.iterdir() if p.suffix == '.mcap' and p.is_file())
    firsts = [p for p in logs if p.stem.endswith('_0')]
    bases = {p.stem[:-2] for p in firsts}
    alone = [p for p in logs
             if not (re.fullmatch(r'(.*)_[0-9]+', p.stem) and p.stem.rsplit('_', 1)[0] in bases)]
    candidates = firsts + alone
    if len(candidates) != 1:
        found = ', '.join(p.name for p in candidates[:5]) or 'none'
        raise RecorderError(f'cannot read {folder}: a folder is read if it holds one '
                            f'recording (one .mcap file or one split set); found {found}')
    return candidates[0]


def split_record(path: str | os.PathLike[str]) -> dict[str, str] | None:
    """
    Return the ``pendimpact.split`` record of the file at ``path``, or None.

    The record follows the header (:class:`SplitLog` writes it first), so it is read
    from the start of the file: a file cut short by a crash gives it too.
    """
    from mcap.exceptions import McapError
    from mcap.records import Metadata
    from mcap.stream_reader import StreamReader

    try:
        with open(path, 'rb') as stream:
            records = StreamReader(stream, emit_chunks=True, record_size_limit=1 << 24).records
            for n, record in enumerate(records):
                if isinstance(record, Metadata) and record.name == SPLIT_METADATA:
                    return dict(record.metadata)
                if n >= 2:
                    return None
    except (McapError, OSError, ValueError, KeyError, EOFError):
        return None
    return None
