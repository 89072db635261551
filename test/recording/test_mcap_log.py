"""The MCAP batch writer: chunks that hold whole samples, and every message back in order."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from pendimpact_ros.recording.mcap_log import McapLog
import pytest

mcap_records = pytest.importorskip('mcap.records')
stream_reader = pytest.importorskip('mcap.stream_reader')


def _chunks(path: Path) -> list[list[tuple[int, int, bytes]]]:
    """Return each chunk's messages as (log time, channel id, payload), in file order."""
    with open(path, 'rb') as stream:
        return [[(r.log_time, r.channel_id, r.data) for r in stream_reader.breakup_chunk(c)
                 if isinstance(r, mcap_records.Message)]
                for c in stream_reader.StreamReader(stream, emit_chunks=True).records
                if isinstance(c, mcap_records.Chunk)]


def _write(path: Path, batches: list[list[tuple[int, str, bytes]]], chunk_size: int) -> None:
    log = McapLog(path, chunk_size=chunk_size)
    for batch in batches:
        log.write_batch(np.array([t for t, _, _ in batch], dtype=np.int64),
                        np.array([log.channel(name) for _, name, _ in batch], dtype=np.int64),
                        [data for _, _, data in batch])
    log.close()


def test_a_full_chunk_ends_between_samples(tmp_path: Path) -> None:
    rng = np.random.default_rng(3)
    topics = ('joint_states', 'main_mass/accel', '/tf', '/clock')
    written: list[tuple[int, str, bytes]] = []
    batches = []
    t = 0
    for _ in range(30):
        batch = []
        for _ in range(int(rng.integers(1, 40))):
            t += 1_000_000
            for topic in topics:
                batch.append((t, topic, rng.bytes(int(rng.integers(4, 300)))))
        batches.append(batch)
        written += batch
    path = tmp_path / 'run.mcap'
    _write(path, batches, chunk_size=2048)
    chunks = _chunks(path)
    assert len(chunks) > 20
    for chunk in chunks:
        # Four messages a time, all in the same chunk.
        times = [m[0] for m in chunk]
        assert all(times.count(v) == 4 for v in set(times)), times
    back = [m for chunk in chunks for m in chunk]
    names = {1: 'joint_states', 2: 'main_mass/accel', 3: '/tf', 4: '/clock'}
    assert [(t, names[c], d) for t, c, d in back] == written


def test_one_time_larger_than_a_chunk_is_still_written(tmp_path: Path) -> None:
    batch = [(5, 'joint_states', bytes([i]) * 700) for i in range(6)]
    path = tmp_path / 'run.mcap'
    _write(path, [batch[:1], batch[1:]], chunk_size=1024)
    chunks = _chunks(path)
    assert [d for chunk in chunks for _, _, d in chunk] == [d for _, _, d in batch]
    assert len(chunks) >= 4


def test_a_log_never_closed_starts_with_its_header_on_disk(tmp_path: Path) -> None:
    # As a writer killed before its first flush leaves it: mcap-recover needs the header.
    path = tmp_path / 'run.mcap'
    log = McapLog(path)
    with open(path, 'rb') as stream:
        first = next(iter(stream_reader.StreamReader(stream, skip_magic=False).records))
    assert isinstance(first, mcap_records.Header) and first.profile == 'ros2'
    log.close()
