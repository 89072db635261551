"""
Output paths that cannot work are refused before anything is opened, in one line.

A folder as ``record.path`` or ``rerun.path`` is called a folder (not a file that
exists); the same file for the log and the view is refused and leaves no file behind.
"""

from __future__ import annotations

from pathlib import Path

from pendimpact_ros.core.errors import ConfigError, RecorderError
from pendimpact_ros.core.params import Params
from pendimpact_ros.recording.mcap_log import McapLog
from pendimpact_ros.sinks.factory import open_sinks
import pytest

pytestmark = pytest.mark.faults


def test_a_folder_as_record_path_is_called_a_folder(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match=r"record.path = '.*' is a folder: it names the file"):
        open_sinks(Params({'record.path': str(tmp_path)}))
    with pytest.raises(ConfigError, match=r"rerun.path = '.*' is a folder"):
        open_sinks(Params({'rerun.mode': 'save', 'rerun.path': str(tmp_path)}))
    # The log on its own (simulate --record, a library user) says the same.
    with pytest.raises(RecorderError, match='it is a folder; name the .mcap file'):
        McapLog(tmp_path)
    with pytest.raises(RecorderError, match=f'the folder {tmp_path / "none"} does not exist'):
        McapLog(tmp_path / 'none' / 'run.mcap')
    assert list(tmp_path.iterdir()) == []


def test_the_same_file_for_the_log_and_the_view_is_refused_up_front(tmp_path: Path) -> None:
    path = tmp_path / 'run.mcap'
    same = Params({'record.path': str(path), 'rerun.mode': 'save',
                   'rerun.path': str(tmp_path / '.' / 'run.mcap')})
    with pytest.raises(ConfigError, match='record.path and rerun.path are the same file'):
        open_sinks(same)
    assert list(tmp_path.iterdir()) == []


def test_simulate_refuses_them_too(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from pendimpact_ros.cli import simulate

    path = str(tmp_path / 'run.mcap')
    assert simulate.main(['--record', path, '--rerun', path, '--duration', '1']) == 2
    err = capsys.readouterr().err
    assert err.count('\n') == 1 and '--record and --rerun are the same file' in err, err
    assert simulate.main(['--record', str(tmp_path), '--duration', '1']) == 2
    err = capsys.readouterr().err
    assert err.count('\n') == 1 and f"--record = '{tmp_path}' is a folder" in err, err
    assert list(tmp_path.iterdir()) == []
