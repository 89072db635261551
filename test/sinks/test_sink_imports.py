"""A sink's child imports the installed package, not one in the directory it started in."""

from __future__ import annotations

from pathlib import Path

from helpers import mcap_readers
from pendimpact_ros.core.params import Params
from pendimpact_ros.core.simulator import Simulator
from pendimpact_ros.recording.recorder import Recorder
import pytest

pytestmark = pytest.mark.faults

RATE = 1000.0


def test_children_import_the_installed_package_not_one_in_the_cwd(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    decoy = tmp_path / 'pendimpact_ros'
    decoy.mkdir()
    (decoy / '__init__.py').write_text(
        "raise ImportError('the pendimpact_ros in the current directory was imported')\n")
    monkeypatch.chdir(tmp_path)
    # As a user's shell has it (the test environment sets it for pytest itself).
    monkeypatch.delenv('PYTHONSAFEPATH', raising=False)
    params = Params()
    sim = Simulator(params, sample_rate=RATE)
    output = sim.advance_to(0.5)
    with Recorder(tmp_path / 'run.mcap', params, sample_rate=RATE, background=True) as rec:
        rec.record_output(output)
    counts = mcap_readers.read_rosbags(tmp_path / 'run.mcap').counts()
    assert counts['/joint_states'] == len(output.samples) > 0
