"""
The installed ``sim`` stopped by signals: a second one while it stops changes nothing.

``ros2 launch`` sends SIGINT to the node when the terminal has already sent it one
(Ctrl-C goes to the whole process group), so two arrive some tens of milliseconds
apart, during the node's shutdown. The exit code must stay 0 and a log being written
must still be closed whole, every time.
"""

from __future__ import annotations

import os
from pathlib import Path
import random
import signal
import subprocess
import time
from typing import Callable

from helpers.installed import program
import pytest

# (first signal, second signal, record a log)
STOPS = [
    (signal.SIGINT, signal.SIGINT, False),
    (signal.SIGINT, signal.SIGINT, False),
    (signal.SIGINT, signal.SIGINT, False),
    (signal.SIGINT, signal.SIGINT, True),
    (signal.SIGTERM, signal.SIGINT, True),
]


def start(tmp_path: Path, *ros_args: str) -> tuple[subprocess.Popen[bytes], Path]:
    """Start the installed sim on a domain of its own; return it and its output file."""
    out = tmp_path / 'sim.out'
    env = dict(os.environ, ROS_DOMAIN_ID=str(random.SystemRandom().randrange(1, 102)),
               ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST', CI='1')
    with open(out, 'wb') as sink:
        process = subprocess.Popen([str(program('sim')), '--ros-args', *ros_args],
                                   stdout=sink, stderr=subprocess.STDOUT, env=env)
    return process, out


def wait_for(condition: Callable[[], bool], timeout: float = 60.0) -> None:
    end = time.monotonic() + timeout
    while not condition():
        assert time.monotonic() < end, 'the node did not start'
        time.sleep(0.05)


@pytest.mark.parametrize('first, second, record', STOPS)
def test_a_second_signal_while_stopping_changes_nothing(
        tmp_path: Path, first: signal.Signals, second: signal.Signals, record: bool) -> None:
    log = tmp_path / 'run.mcap'
    process, out = start(tmp_path, *(['-p', f'record.path:={log}'] if record else []))
    try:
        # Up: the start logged, the log's writer running (it creates the file when ready).
        wait_for(lambda: b'absorber' in out.read_bytes() and (not record or log.exists()))
        time.sleep(0.5)
        process.send_signal(first)
        time.sleep(0.05)
        process.send_signal(second)
        code = process.wait(timeout=60)
    finally:
        if process.poll() is None:
            process.kill()
            process.wait()
    text = out.read_text(errors='replace')
    assert code == 0, text
    assert 'Traceback' not in text and 'interrupted' not in text, text
    if record:
        from mcap.reader import make_reader

        with open(log, 'rb') as f:
            summary = make_reader(f).get_summary()
        # Closed whole: a summary, and the samples in it.
        assert summary is not None and summary.statistics is not None
        assert summary.statistics.message_count > 0
