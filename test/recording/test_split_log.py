"""Split recordings: each file complete alone, a set read whole, the writer's memory bounded."""

from __future__ import annotations

import gc
import json
import os
from pathlib import Path
import tracemalloc
from typing import Any

from helpers import mcap_readers
import numpy as np
from pendimpact_ros.core import records as R
from pendimpact_ros.core.errors import OutputExistsError, RecorderError
from pendimpact_ros.core.params import Params
from pendimpact_ros.core.records import ImpactEvents, Output, Samples
from pendimpact_ros.recording import reader
from pendimpact_ros.recording.recorder import Recorder
from pendimpact_ros.recording.split_log import (
    existing_member, split_path, split_record, split_set, SplitLog)
import pytest

RATE = 100.0
LATCHED = ('/robot_description', '/impacts/fields', '/tf_static')


def synthetic(t0: float, t1: float, rate: float = RATE, impacts: int = 1) -> Output:
    """Return an output with samples at ``rate`` in [t0, t1) and ``impacts`` impacts in it."""
    t = np.arange(round(t0 * rate), round(t1 * rate)) / rate
    samples = np.zeros((len(t), R.NS))
    samples[:, R.S_T] = t
    samples[:, R.S_X] = 1e-3 * np.sin(t)
    events = np.zeros((impacts, R.NE))
    events[:, R.E_T] = np.linspace(t0, t1, impacts, endpoint=False) + 0.5 / rate
    return Output(Samples(samples), ImpactEvents(events))


def record(path: Path, params: Params, pieces: list[tuple[float, float]],
           **options: Any) -> None:
    with Recorder(path, params, sample_rate=RATE, **options) as recorder:
        for t0, t1 in pieces:
            recorder.on_output(synthetic(t0, t1), params, 0)


def test_a_duration_split_gives_files_each_complete_alone(tmp_path: Path) -> None:
    params = Params({'absorber.type': 'single'})
    record(tmp_path / 'run.mcap', params, [(t, t + 1.0) for t in range(35)], max_duration=10.0)
    files = sorted(tmp_path.iterdir())
    assert [f.name for f in files] == [f'run_{i}.mcap' for i in range(4)]
    assert not (tmp_path / 'run.mcap').exists()
    sample_times: list[int] = []
    for i, file in enumerate(files):
        # rosbags refuses a file without its summary or with a channel it cannot decode.
        content = mcap_readers.read_rosbags(file)
        _, metadata, summary = mcap_readers.read_mcap(file)
        assert json.loads(metadata['pendimpact']['parameters']) == params.to_flat()
        assert metadata['pendimpact.split']['index'] == str(i)
        # The latched topics' last values open every file, at its first log time.
        times = content.times['/joint_states']
        for topic in LATCHED:
            assert content.times[topic] == [times[0]], (file.name, topic)
        assert times[-1] - times[0] < 10.0 * 1e9
        assert summary.statistics.message_end_time - summary.statistics.message_start_time \
            < 10.0 * 1e9
        assert len(content.times['/clock']) == len(times) == len(content.times['/tf'])
        sample_times += times
    # Every sample once, in order, across the files.
    assert sample_times == sorted(set(sample_times))
    assert len(sample_times) == 35 * RATE


def test_the_set_reads_back_as_the_unsplit_log(tmp_path: Path) -> None:
    params = Params({'absorber.type': 'single'})
    changed = params.with_overrides({'excitation.amplitude': 0.5 * params['excitation.amplitude']})
    whole, split = tmp_path / 'whole.mcap', tmp_path / 'split' / 'run.mcap'
    split.parent.mkdir()
    for path, limits in ((whole, {}), (split, {'max_duration': 7.0})):
        with Recorder(path, params, sample_rate=RATE, **limits) as recorder:  # type: ignore
            for t0 in range(30):
                recorder.on_output(synthetic(t0, t0 + 1.0), changed if t0 >= 12 else params, 0)
    one = reader.read(whole)
    assert len(one.changes) == 1 and one.changes[0][0] == pytest.approx(12.0)
    # By the record.path, by the first file and by the folder: the whole set in order.
    for given in (split, split_path(split, 0), split.parent):
        run = reader.read(given)
        assert run.files == [str(split_path(split, i)) for i in range(5)]
        np.testing.assert_array_equal(run.samples, one.samples)
        np.testing.assert_array_equal(run.impacts, one.impacts)
        # The set in force is repeated in each later file; it changed once.
        assert [(t, p.to_flat()) for t, p in run.changes] == \
            [(t, p.to_flat()) for t, p in one.changes]
        assert run.params == one.params
    # A later file alone: complete, with the parameters in force at its start.
    third = reader.read(split_path(split, 2))
    assert third.files == [str(split_path(split, 2))]
    assert third.samples[0, R.S_T] == pytest.approx(14.0)
    assert [p for _, p in third.changes] == [changed]


def test_a_size_split_keeps_files_near_the_limit(tmp_path: Path) -> None:
    params = Params({'absorber.type': 'double'})
    limit = 300_000
    record(tmp_path / 'run.mcap', params, [(t, t + 2.0) for t in range(0, 200, 2)],
           max_size=limit)
    files = split_set(tmp_path / 'run.mcap')
    assert len(files) >= 3 and len(files) == len(list(tmp_path.iterdir()))
    for file in files:
        # A file ends at the first chunk boundary past the limit: at most a chunk more
        # (256 KiB before compression) and its summary.
        assert os.path.getsize(file) <= limit + 256 * 1024 + 20_000, file
    assert all(os.path.getsize(f) >= limit for f in files[:-1])
    counts = [len(mcap_readers.read_rosbags(f).times['/joint_states']) for f in files]
    assert sum(counts) == 200 * RATE


@pytest.mark.faults
def test_the_writers_index_does_not_grow_with_the_number_of_files(tmp_path: Path) -> None:
    """Object counts and traced memory over a long recording, split and not."""
    from mcap.records import ChunkIndex

    rng = np.random.default_rng(7)
    # Incompressible payloads, so that files fill at a known pace; small chunks, so that
    # an unsplit file's index grows fast. A batch: 64 messages, 10 ms apart.
    payloads = [rng.bytes(200) for _ in range(64)]

    def write(log: SplitLog, batch: int) -> None:
        times = np.arange(batch * 64, (batch + 1) * 64, dtype=np.int64) * 10_000_000
        log.write_batch(times, np.full(64, log.channel('joint_states'), dtype=np.int64),
                        payloads)

    def measure() -> tuple[int, int]:
        gc.collect()
        alive = sum(isinstance(o, ChunkIndex) for o in gc.get_objects())
        return alive, tracemalloc.get_traced_memory()[0]

    tracemalloc.start()
    try:
        split = SplitLog(tmp_path / 'split.mcap', max_size=100_000, chunk_size=4096)
        split.write('robot_description', b'\0\1\0\0' + bytes(4000), 0)
        seen: list[tuple[int, int, int]] = []    # (files begun, ChunkIndex objects, bytes)
        batches = 0
        while split.files <= 120:
            write(split, batches)
            batches += 1
            if batches % 50 == 0:
                seen.append((split.files, *measure()))
        split.close()
        # The same data in one file.
        single = SplitLog(tmp_path / 'single.mcap', chunk_size=4096)
        _, before = measure()
        for batch in range(batches):
            write(single, batch)
        indexes, after = measure()
        single.close()
    finally:
        tracemalloc.stop()
    # A file of 100 kB holds about 25 chunks of 4 KiB: never more indexes than that.
    assert max(alive for _, alive, _ in seen) <= 40, seen
    # Traced memory from the tenth file to the last: flat (what it keeps is per file).
    early = next(traced for files, _, traced in seen if files >= 10)
    assert seen[-1][2] - early < 100_000, seen
    # Unsplit: an index entry per chunk, kept to the end.
    assert indexes > 2000 and after - before > 500_000, (indexes, after - before)


def test_a_file_of_an_earlier_set_is_refused_and_a_stale_one_not_read(tmp_path: Path) -> None:
    path = tmp_path / 'run.mcap'
    params = Params()
    record(path, params, [(t, t + 1.0) for t in range(8)], max_duration=2.0)
    assert existing_member(path) == split_path(path, 0)
    with pytest.raises(OutputExistsError, match='run_0.mcap exists'):
        Recorder(path, params, max_duration=2.0)
    # Overwritten by a shorter set: the files of the earlier one that remain are another
    # recording's, which the reader leaves out.
    record(path, params, [(0.0, 3.0)], max_duration=2.0, overwrite=True)
    assert len(list(tmp_path.iterdir())) == 4
    first, stale = split_record(split_path(path, 0)), split_record(split_path(path, 2))
    assert first is not None and stale is not None and stale['set'] != first['set']
    assert split_set(path) == [split_path(path, 0), split_path(path, 1)]


def test_a_folder_with_several_logs_is_refused(tmp_path: Path) -> None:
    record(tmp_path / 'a.mcap', Params(), [(0.0, 1.0)])
    record(tmp_path / 'b.mcap', Params(), [(0.0, 3.0)], max_duration=1.0)
    with pytest.raises(RecorderError, match='holds one recording .* found b_0.mcap, a.mcap'):
        split_set(tmp_path)
    (tmp_path / 'a.mcap').unlink()
    assert split_set(tmp_path) == [split_path(tmp_path / 'b.mcap', i) for i in range(3)]
    with pytest.raises(RecorderError, match='no such file'):
        split_set(tmp_path / 'c.mcap')


def test_limits_must_be_non_negative(tmp_path: Path) -> None:
    with pytest.raises(RecorderError, match='a limit is >= 0'):
        SplitLog(tmp_path / 'run.mcap', max_duration=-1.0)
    assert not list(tmp_path.iterdir())


@pytest.mark.faults
def test_a_broken_last_file_is_named_and_recovered_alone(tmp_path: Path) -> None:
    path = tmp_path / 'run.mcap'
    record(path, Params(), [(t, t + 1.0) for t in range(6)], max_duration=2.0)
    last = split_path(path, 2)
    # A writer killed in its last file: that file lacks its summary, the others are whole.
    last.write_bytes(last.read_bytes()[:-3000])
    with pytest.raises(RecorderError, match=f'cannot read {last}: .*mcap-recover {last}'):
        reader.read(path)
    fixed = tmp_path / 'fixed.mcap'
    done = mcap_readers.run_program('mcap-recover', str(last), str(fixed))
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip().endswith(
        f'; {last} is file 2 of a split recording: `mv {fixed} {last}` puts it back in the set')
    fixed.replace(last)
    run = reader.read(path)
    assert len(run.files) == 3 and run.samples[0, R.S_T] == 0.0
    assert 5.0 < run.samples[-1, R.S_T] < 6.0


def test_the_view_may_not_write_a_file_of_the_set() -> None:
    from pendimpact_ros.core.errors import ConfigError
    from pendimpact_ros.sinks.factory import check_output_paths

    check_output_paths('run.mcap', 'run_0.mcap')     # unsplit: the log is run.mcap
    with pytest.raises(ConfigError, match="same file \\('run_3.mcap'\\)"):
        check_output_paths('run.mcap', 'run_3.mcap', split=(0, 60.0))
    check_output_paths('run.mcap', 'run_x.mcap', split=(10**6, 0.0))


def test_simulate_record_splits_as_the_node_does(tmp_path: Path) -> None:
    out = tmp_path / 'run.mcap'
    done = mcap_readers.run_program('simulate', '--duration', '25', '--record', str(out),
                                    '--set', 'record.max_duration=10')
    assert done.returncode == 0, done.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ['run_0.mcap', 'run_1.mcap',
                                                          'run_2.mcap']
    done = mcap_readers.run_program('review', str(out), '--save', str(tmp_path / 'v.rrd'))
    assert done.returncode == 0, done.stderr
    assert done.stdout.startswith(f'{out} (3 files, {split_path(out, 0)} to '
                                  f'{split_path(out, 2)}): 2501 samples over 25 s')
