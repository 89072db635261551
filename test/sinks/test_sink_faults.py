"""
The sinks' children under faults, driven from this process as the node drives them.

A child frozen with SIGSTOP must never hold up the caller (the node's tick): the live
view drops its oldest batches and counts them, the recorder is stopped with one error
and its file ends complete, and a child that never resumes is killed at close. A full
disk (ENOSPC on a small tmpfs, when this user may mount one) or a file size limit
(EFBIG) ends the recording with one line that names the partial file, which
``mcap-recover`` rebuilds.
"""

from __future__ import annotations

import contextlib
import errno
import os
from pathlib import Path
import re
import resource
import signal
import subprocess
import time
from typing import Callable, Iterator

from helpers import mcap_readers
from helpers.processes import alive, children, wait_gone
import numpy as np
from pendimpact_ros.core.errors import RecorderError
from pendimpact_ros.core.params import Params
from pendimpact_ros.core.records import Output
from pendimpact_ros.core.simulator import Simulator
from pendimpact_ros.recording.recorder import Recorder
from pendimpact_ros.sinks.factory import RemoteVisualiser
import pytest

pytestmark = pytest.mark.faults

RATE = 1000.0
TICK = 0.02
# Far above what a call that only queues takes (well under 1 ms), far below a stall.
TICK_BUDGET = 0.1
# The size of the full disk [bytes]: a few chunks of the log.
DISK = 256 << 10


def _feed(sim: Simulator, give: Callable[[Output], None], until: Callable[[], bool],
          limit: float, given: list[float] | None = None) -> float:
    """
    Hand ``give`` the output of each 20 ms tick until ``until()``; return its longest call.

    The sample times handed over are appended to ``given``.
    """
    longest = 0.0
    end = time.monotonic() + limit
    while not until() and time.monotonic() < end:
        output = sim.advance_to(sim.t + TICK)
        start = time.monotonic()
        give(output)
        longest = max(longest, time.monotonic() - start)
        if given is not None:
            given.extend(output.samples.t.tolist())
        time.sleep(TICK)
    return longest


@contextlib.contextmanager
def _frozen(pid: int) -> Iterator[None]:
    os.kill(pid, signal.SIGSTOP)
    try:
        yield
    finally:
        os.kill(pid, signal.SIGCONT)


def test_a_frozen_view_drops_its_oldest_batches_and_never_holds_up_the_tick(
        tmp_path: Path) -> None:
    path = tmp_path / 'view.rrd'
    params = Params({'rerun.mode': 'save', 'rerun.path': str(path)})
    sim = Simulator(params, sample_rate=RATE)
    view = RemoteVisualiser(params, queue_bytes=32 << 10)

    def give(output: Output) -> None:
        view.on_output(output, params, 0)

    given: list[float] = []
    longest = _feed(sim, give, lambda: False, 0.3, given)
    with _frozen(view.pid):
        frozen_at = sim.t
        longest = max(longest, _feed(sim, give, lambda: False, 2.0, given))
        behind = view.status()
    resumed_at = sim.t
    longest = max(longest, _feed(sim, give, lambda: False, 0.3, given))
    view.close()
    assert longest < TICK_BUDGET, f'a call took {longest:.3f} s'
    assert behind.alive and behind.level == 'warn' and behind.behind > 1.0, behind
    assert behind.queued_bytes <= 32 << 10 and behind.dropped_batches > 0, behind
    times, _ = mcap_readers.rrd_column(path, '/structure/x', 'Scalars:scalars')
    t = np.array(times) / 1e9
    # What came before the freeze and after it is there; the oldest of what waited is not.
    assert t[0] == pytest.approx(given[0]) and t[-1] == pytest.approx(given[-1])
    assert len(t) < len(given)
    gaps = np.diff(t)
    hole = int(np.argmax(gaps))
    assert frozen_at - 0.2 < t[hole] < t[hole + 1] < resumed_at, (t[hole], t[hole + 1])
    assert np.allclose(np.delete(gaps, hole), 1 / RATE)


def test_a_frozen_recorder_is_stopped_and_its_file_ends_complete(tmp_path: Path) -> None:
    path = tmp_path / 'run.mcap'
    params = Params()
    sim = Simulator(params, sample_rate=RATE)
    recorder = Recorder(path, params, sample_rate=RATE, background=True,
                        queue_bytes=64 << 10)
    assert recorder.worker_pid is not None
    errors: list[RecorderError] = []

    def give(output: Output) -> None:
        try:
            recorder.record_output(output)
        except RecorderError as exc:
            errors.append(exc)

    given: list[float] = []
    longest = _feed(sim, give, lambda: False, 0.3, given)
    with _frozen(recorder.worker_pid):
        longest = max(longest, _feed(sim, give, lambda: bool(errors), 10.0, given))
        stopped_at = sim.t
        status = recorder.status()
    recorder.close()        # what was queued goes in; the error was raised already
    assert longest < TICK_BUDGET, f'a call took {longest:.3f} s'
    assert len(errors) == 1, errors
    message = str(errors[0])
    assert 'stopped it rather than lose data' in message and str(path) in message, message
    assert not status.alive and status.problem == message, status
    content = mcap_readers.read_rosbags(path)
    t = np.array(content.times['/joint_states']) / 1e9
    # No hole: every sample from the first to where it stopped, then nothing.
    assert t[0] == pytest.approx(given[0]) and t[-1] < stopped_at
    assert np.allclose(np.diff(t), 1 / RATE)
    _, metadata, _ = mcap_readers.read_mcap(path)
    assert 'stopped it rather than lose data' in metadata['pendimpact.stopped']['reason']


def test_a_writer_that_never_resumes_is_killed_at_close(tmp_path: Path) -> None:
    path, fixed = tmp_path / 'run.mcap', tmp_path / 'fixed.mcap'
    params = Params()
    sim = Simulator(params, sample_rate=RATE)
    recorder = Recorder(path, params, sample_rate=RATE, background=True, close_timeout=1.0)
    pid = recorder.worker_pid
    assert pid is not None
    _feed(sim, recorder.record_output, lambda: False, 0.3)
    os.kill(pid, signal.SIGSTOP)
    _feed(sim, recorder.record_output, lambda: False, 0.2)
    start = time.monotonic()
    with pytest.raises(RecorderError) as raised:
        recorder.close()
    assert time.monotonic() - start < 10.0
    message = str(raised.value)
    assert 'made no progress for 1 s' in message and 'killed it' in message, message
    assert f'mcap-recover {path} FIXED.mcap' in message, message
    assert not alive(pid)
    done = mcap_readers.run_program('mcap-recover', str(path), str(fixed))
    assert done.returncode == 0, done.stderr
    mcap_readers.read_rosbags(fixed)


@contextlib.contextmanager
def _small_disk(tmp_path: Path) -> Iterator[tuple[Path, str]]:
    """
    Yield a folder whose disk fills after :data:`DISK` bytes, and the error it gives.

    A tmpfs of that size where this user may mount one (ENOSPC); elsewhere a file size
    limit that the recorder's process inherits (EFBIG), which fails the same writes.
    """
    where = tmp_path / 'disk'
    where.mkdir()
    mounted = subprocess.run(['mount', '-t', 'tmpfs', '-o', f'size={DISK}', 'tmpfs', str(where)],
                             capture_output=True, check=False)
    if mounted.returncode == 0:
        try:
            yield where, os.strerror(errno.ENOSPC)
        finally:
            subprocess.run(['umount', str(where)], check=False)
    else:
        yield where, os.strerror(errno.EFBIG)


@contextlib.contextmanager
def _file_size_limit(size: int | None) -> Iterator[None]:
    """Limit the size of the files this process (and a child started now) may write."""
    if size is None:
        yield
        return
    soft, hard = resource.getrlimit(resource.RLIMIT_FSIZE)
    resource.setrlimit(resource.RLIMIT_FSIZE, (size, hard))
    try:
        yield
    finally:
        resource.setrlimit(resource.RLIMIT_FSIZE, (soft, hard))


def test_a_full_disk_ends_in_one_line_that_names_the_partial_file(
        tmp_path: Path, capfd: pytest.CaptureFixture[str]) -> None:
    fixed = tmp_path / 'fixed.mcap'
    params = Params()
    sim = Simulator(params, sample_rate=RATE)
    sim.advance_to(0.01)
    with _small_disk(tmp_path) as (where, strerror):
        path = where / 'run.mcap'
        limit = DISK if strerror == os.strerror(errno.EFBIG) else None
        with _file_size_limit(limit):
            recorder = Recorder(path, params, sample_rate=RATE, background=True)
        errors: list[RecorderError] = []
        deadline = time.monotonic() + 60.0
        while not errors and time.monotonic() < deadline:
            try:
                recorder.record_output(sim.advance_to(sim.t + 1.0))
                recorder.flush()
            except RecorderError as exc:
                errors.append(exc)
            time.sleep(0.01)
        recorder.close()        # quiet: the error was raised already
        assert [str(e) for e in errors] == [
            f'the recorder process ended: cannot write {path}: {strerror}; {path} is left '
            f'without its summary: `mcap-recover {path} FIXED.mcap` rebuilds what was written']
        # The writer's process said nothing else (its stderr is ours): no traceback.
        assert capfd.readouterr().err == ''
        recovered = mcap_readers.run_program('mcap-recover', str(path), str(fixed))
    assert recovered.returncode == 0, recovered.stderr
    saved = int(re.search(r'saved (\d+) messages', recovered.stdout).group(1))  # type: ignore
    content = mcap_readers.read_rosbags(fixed)
    assert sum(content.counts().values()) == saved
    t = np.array(content.times['/joint_states']) / 1e9
    assert len(t) >= 100 and np.allclose(np.diff(t), 1 / RATE)


class _Interrupted(Exception):
    """What the alarm raises in the middle of a start (as Ctrl-C would)."""


def test_a_start_interrupted_leaves_a_child_that_finishes_quietly(
        tmp_path: Path, capfd: pytest.CaptureFixture[str]) -> None:
    path = tmp_path / 'run.mcap'

    def interrupt(signum: int, frame: object) -> None:
        raise _Interrupted()

    previous = signal.signal(signal.SIGALRM, interrupt)
    before = set(children(os.getpid()))
    try:
        # Raised while waiting for the child's 'ready' (it takes far longer than 50 ms).
        signal.setitimer(signal.ITIMER_REAL, 0.05)
        with pytest.raises(_Interrupted):
            Recorder(path, Params(), background=True)
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0.0)
        signal.signal(signal.SIGALRM, previous)
    (child,) = set(children(os.getpid())) - before
    wait_gone([child], timeout=30.0)
    # It built its sink, was told to close it in order, and did, without a word.
    assert capfd.readouterr().err == ''
    assert mcap_readers.read_rosbags(path).counts()['/robot_description'] == 1
