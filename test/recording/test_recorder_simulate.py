"""simulate --record and --rerun: the installed program writes the node's log and views."""

from __future__ import annotations

import json
from pathlib import Path

from helpers import mcap_readers
from pendimpact_ros.core.params import Params
import pytest

REPO = Path(__file__).resolve().parents[2]


def test_record_and_rerun(tmp_path: Path) -> None:
    config = str(REPO / 'config' / 'paper_single.yaml')
    log, views = tmp_path / 'run.mcap', tmp_path / 'run.rrd'
    plain = mcap_readers.run_program('simulate', config, '--duration', '30', '--json')
    assert plain.returncode == 0, plain.stderr
    done = mcap_readers.run_program('simulate', config, '--duration', '30', '--json',
                                    '--record', str(log), '--rerun', str(views),
                                    '--sample-rate', '50')
    assert done.returncode == 0, done.stderr
    report, reference = json.loads(done.stdout), json.loads(plain.stdout)
    # Sampling for the files does not change the simulation.
    for name in ('a_max', 'a_ss', 'impacts', 'steps', 'impact_speed_max'):
        assert report[name] == reference[name], name
    content = mcap_readers.read_rosbags(log)
    counts = content.counts()
    assert counts['/joint_states'] == counts['/tf'] == counts['/clock'] == 30 * 50 + 1
    assert counts['/impacts'] == report['impacts']
    _, metadata, _ = mcap_readers.read_mcap(log)
    assert json.loads(metadata['pendimpact']['parameters']) == Params.from_yaml(
        config).to_flat()
    mcap_readers.check_with_rerun(log, tmp_path)
    verified = mcap_readers.rerun('rrd', 'verify', str(views))
    assert verified.returncode == 0, verified.stdout + verified.stderr
    _, _, rows = mcap_readers.rrd_entities(views)
    assert rows['/structure/x'] == 30 * 50 + 1
    assert rows['/structure/x/impacts'] == report['impacts']


def test_refuses_to_overwrite_unless_asked(tmp_path: Path) -> None:
    log, views = tmp_path / 'run.mcap', tmp_path / 'run.rrd'
    log.write_bytes(b'precious')
    done = mcap_readers.run_program('simulate', '--duration', '5', '--record', str(log))
    assert done.returncode == 2 and 'refusing to overwrite' in done.stderr
    assert '(--overwrite replaces it)' in done.stderr
    assert len(done.stderr.splitlines()) == 1 and log.read_bytes() == b'precious'
    views.write_bytes(b'precious')
    done = mcap_readers.run_program('simulate', '--duration', '5', '--rerun', str(views))
    assert done.returncode == 2 and views.read_bytes() == b'precious'
    done = mcap_readers.run_program('simulate', '--duration', '5', '--record', str(log),
                                    '--rerun', str(views), '--overwrite')
    assert done.returncode == 0, done.stderr
    assert mcap_readers.read_rosbags(log).counts()['/joint_states'] == 5 * 100 + 1


@pytest.mark.parametrize('rate', ['0', '-1', 'nan', '1e9'])
def test_invalid_sample_rate(tmp_path: Path, rate: str) -> None:
    done = mcap_readers.run_program('simulate', '--duration', '5', '--record',
                                    str(tmp_path / 'run.mcap'), '--sample-rate', rate)
    assert done.returncode == 2 and '--sample-rate' in done.stderr
    assert not (tmp_path / 'run.mcap').exists()
