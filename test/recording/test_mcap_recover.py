"""mcap-recover: a log whose writer was killed becomes a file every reader opens."""

from __future__ import annotations

from pathlib import Path
import re
import signal
import subprocess
import sys
import textwrap
import time

from helpers import mcap_readers
from pendimpact_ros.core.errors import RecorderError
from pendimpact_ros.core.params import Params
from pendimpact_ros.core.simulator import Simulator
from pendimpact_ros.recording.recorder import Recorder
from pendimpact_ros.recording.recover import recover
import pytest

# A writer that records for ever, in small pieces, as a node does; it is killed.
WRITER = textwrap.dedent("""
    import sys, time
    from pendimpact_ros.core.params import Params
    from pendimpact_ros.recording.recorder import Recorder
    from pendimpact_ros.core.simulator import Simulator
    sim = Simulator(Params(), sample_rate=1000.0)
    recorder = Recorder(sys.argv[1], Params(), sample_rate=1000.0)
    print('recording', flush=True)
    t = 0.0
    while True:
        t += 0.02
        recorder.record_output(sim.advance_to(t))
        time.sleep(0.01)
""")


def test_sigkilled_writer_is_recovered(tmp_path: Path) -> None:
    broken, fixed = tmp_path / 'broken.mcap', tmp_path / 'fixed.mcap'
    writer = subprocess.Popen([sys.executable, '-c', WRITER, str(broken)],
                              stdout=subprocess.PIPE, text=True)
    try:
        assert writer.stdout is not None and writer.stdout.readline() == 'recording\n'
        time.sleep(3.0)
    finally:
        writer.send_signal(signal.SIGKILL)
        writer.wait(30)
    assert writer.returncode == -signal.SIGKILL
    with pytest.raises(Exception):
        mcap_readers.read_rosbags(broken)  # no footer: rosbags refuses it
    done = mcap_readers.run_program('mcap-recover', str(broken), str(fixed))
    assert done.returncode == 0, done.stderr
    saved = int(re.search(r'saved (\d+) messages', done.stdout).group(1))  # type: ignore
    content = mcap_readers.read_rosbags(fixed)
    counts = content.counts()
    assert sum(counts.values()) == saved, (done.stdout, counts)
    # The writer flushes every second: at most about a second of the 3 s is lost.
    assert len(content.times['/joint_states']) >= 1000, counts
    assert counts['/joint_states'] == counts['/main_mass/accel'] == counts['/tf']
    _, metadata, _ = mcap_readers.read_mcap(fixed)
    assert 'pendimpact' in metadata
    mcap_readers.check_with_rerun(fixed, tmp_path)


def _messages(path: Path) -> list[tuple[str, int, bytes]]:
    from mcap.reader import make_reader

    with open(path, 'rb') as stream:
        return [(channel.topic, message.log_time, message.data) for _, channel, message in
                make_reader(stream).iter_messages(log_time_order=False)]


def _messages_per_chunk(path: Path) -> list[int]:
    from mcap.records import Chunk, Message
    from mcap.stream_reader import breakup_chunk, StreamReader

    with open(path, 'rb') as stream:
        return [sum(isinstance(r, Message) for r in breakup_chunk(record))
                for record in StreamReader(stream, emit_chunks=True).records
                if isinstance(record, Chunk)]


def test_keeps_exactly_the_complete_chunks(tmp_path: Path) -> None:
    from mcap.reader import make_reader

    whole = tmp_path / 'whole.mcap'
    params = Params()
    with Recorder(whole, params, sample_rate=500.0) as recorder:
        recorder.record_output(Simulator(params, sample_rate=500.0).advance_to(20.0))
    data = whole.read_bytes()
    with open(whole, 'rb') as stream:
        summary = make_reader(stream).get_summary()
    chunks = sorted(summary.chunk_indexes, key=lambda c: c.chunk_start_offset)
    assert len(chunks) >= 5
    original = _messages(whole)
    per_chunk = _messages_per_chunk(whole)
    assert sum(per_chunk) == len(original) and len(per_chunk) == len(chunks)
    # Cut inside the first chunk, at chunk ends, one byte later, inside the message
    # indexes, in the summary.
    ends = [c.chunk_start_offset + c.chunk_length for c in chunks]
    cuts = [chunks[0].chunk_start_offset + 10, ends[0], ends[1] + 1, ends[2] + 7,
            (ends[3] + chunks[4].chunk_start_offset) // 2, ends[-1] + 3, len(data) - 5]
    for i, cut in enumerate(cuts):
        broken, fixed = tmp_path / f'cut{i}.mcap', tmp_path / f'fixed{i}.mcap'
        broken.write_bytes(data[:cut])
        result = recover(broken, fixed)
        complete = sum(1 for c in chunks if c.chunk_start_offset + c.chunk_length <= cut)
        expected = sum(per_chunk[:complete])
        # The messages of the complete chunks, all of them, in the order written.
        assert _messages(fixed) == original[:expected], cut
        assert result.messages == expected and result.chunks == complete, cut
        if i == 3:
            assert sum(mcap_readers.read_rosbags(fixed).counts().values()) == expected


def test_a_complete_file_comes_out_whole(tmp_path: Path) -> None:
    whole, fixed = tmp_path / 'whole.mcap', tmp_path / 'fixed.mcap'
    params = Params()
    with Recorder(whole, params, sample_rate=100.0) as recorder:
        recorder.record_output(Simulator(params, sample_rate=100.0).advance_to(5.0))
    result = recover(whole, fixed)
    assert result.complete and not result.stopped
    assert _messages(fixed) == _messages(whole)


def test_refuses_what_it_cannot_do(tmp_path: Path) -> None:
    junk, fixed = tmp_path / 'junk.mcap', tmp_path / 'fixed.mcap'
    junk.write_bytes(b'not an mcap file at all')
    with pytest.raises(RecorderError, match='no MCAP header'):
        recover(junk, fixed)
    assert not fixed.exists()
    fixed.write_bytes(b'precious')
    done = mcap_readers.run_program('mcap-recover', str(junk), str(fixed))
    assert done.returncode == 2
    assert 'refusing to overwrite' in done.stderr and len(done.stderr.splitlines()) == 1
    assert fixed.read_bytes() == b'precious'
    with pytest.raises(RecorderError, match='must not be the broken one'):
        recover(junk, junk)
