"""review: the live views from a log, offline, through the installed program."""

from __future__ import annotations

from pathlib import Path
from types import SimpleNamespace

from helpers import mcap_readers
import numpy as np
from pendimpact_ros.core import records as R
from pendimpact_ros.core.params import Params
from pendimpact_ros.core.records import ImpactEvents, Output, Samples
from pendimpact_ros.core.simulator import Simulator
from pendimpact_ros.recording import reader as review
from pendimpact_ros.recording.recorder import Recorder
from pendimpact_ros.viz import visualiser
import pytest

RATE = 200.0


def test_review_gives_the_live_views(tmp_path: Path) -> None:
    params = Params({'absorber.type': 'double'})
    output = Simulator(params, sample_rate=RATE).advance_to(15.0)
    log, live, replay = tmp_path / 'run.mcap', tmp_path / 'live.rrd', tmp_path / 'replay.rrd'
    with Recorder(log, params, sample_rate=RATE) as recorder:
        recorder.record_output(output)
    view = visualiser.Visualiser(params, mode='save', path=str(live))
    view.on_output(output, params, 0)
    view.close()
    done = mcap_readers.run_program('review', str(log), '--save', str(replay))
    assert done.returncode == 0, done.stderr
    assert f'{len(output.samples)} samples' in done.stdout
    assert f'{len(output.impacts)} impacts' in done.stdout
    verified = mcap_readers.rerun('rrd', 'verify', str(replay))
    assert verified.returncode == 0, verified.stdout + verified.stderr
    live_entities, _, live_rows = mcap_readers.rrd_entities(live)
    entities, timelines, rows = mcap_readers.rrd_entities(replay)
    assert set(entities) == set(live_entities) and 'sim_time' in timelines
    assert rows == live_rows
    for entity, component in (('/structure/x', 'Scalars:scalars'),
                              ('/structure/xdd', 'Scalars:scalars'),
                              ('/absorber/sd', 'Scalars:scalars'),
                              ('/absorber/s/impacts', 'Scalars:scalars'),
                              ('/mechanism/scene/bob', 'Points2D:positions'),
                              ('/events', 'TextLog:text')):
        assert (mcap_readers.rrd_column(replay, entity, component)
                == mcap_readers.rrd_column(live, entity, component)), entity


# Logs logged at the wall-clock start plus simulated time, and at simulated time alone
# (as every log was before record.log_time): read back in simulated time either way.
@pytest.mark.parametrize('log_time', ['wall', 'sim'])
def test_resets_parameter_sets_and_commands(tmp_path: Path, log_time: str) -> None:
    params = Params({'record.log_time': log_time})
    changed = params.with_overrides({'excitation.frequency': 1.2})
    log, out = tmp_path / 'run.mcap', tmp_path / 'run.rrd'
    sim = Simulator(params, sample_rate=RATE)
    with Recorder(log, params, sample_rate=RATE) as recorder:
        recorder.record_output(sim.advance_to(2.0))
        recorder.record_message('excitation', SimpleNamespace(
            layout=SimpleNamespace(dim=[], data_offset=0), data=[0.5, 1.2]), 2.0)
        recorder.record_parameters(changed, 2.0)
        sim.set_params(changed)
        before = sim.advance_to(3.0)
        recorder.record_output(before)
        sim.reset()
        # The node publishes the state at the reset time again, from the new episode.
        again = before.samples.data[-1:].copy()
        again[0, [R.S_X, R.S_XD, R.S_S, R.S_SD]] = 0.0
        recorder.record_output(Output(Samples(again), ImpactEvents(np.empty((0, R.NE)))))
        recorder.record_output(sim.advance_to(4.0))
    run = review.read(log)
    assert run.params == params and run.changes == [(2.0, changed)]
    assert list(np.unique(run.episodes)) == [0, 1]
    assert [(t, topic) for t, topic, _ in run.commands] == [(2.0, 'excitation')]
    pieces = list(review.outputs(run))
    assert [(p == changed, episode) for _, p, episode in pieces] == [
        (False, 0), (True, 0), (True, 1)]
    assert sum(len(o.samples) for o, _, _ in pieces) == len(run.samples)
    np.testing.assert_array_equal(run.samples[:, R.S_X],
                                  np.concatenate([o.samples.x for o, _, _ in pieces]))
    review.review(log, mode='save', out=str(out))
    _, texts = mcap_readers.rrd_column(out, '/events', 'TextLog:text')
    lines = [text for batch in texts for text in batch]
    assert '2.0000 s  excitation: [0.5, 1.2]' in lines
    assert any(line.endswith('s  reset: episode 1') for line in lines), lines
    # The parameter set is among the events, where it came into force, with its old value.
    (line,) = [line for line in lines if '  set ' in line]
    assert line.startswith('2.') and line.endswith(
        f"  set excitation.frequency {params['excitation.frequency']} → 1.2"), line


def test_refuses_logs_it_cannot_read(tmp_path: Path) -> None:
    from mcap.writer import Writer

    foreign = tmp_path / 'foreign.mcap'
    with open(foreign, 'wb') as stream:
        writer = Writer(stream)
        writer.start(profile='ros2', library='someone else')
        writer.finish()
    done = mcap_readers.run_program('review', str(foreign), '--save', str(tmp_path / 'x.rrd'))
    assert done.returncode == 1 and 'not a log this project wrote' in done.stderr
    assert len(done.stderr.splitlines()) == 1
    log = tmp_path / 'run.mcap'
    params = Params()
    with Recorder(log, params, sample_rate=RATE) as recorder:
        recorder.record_output(Simulator(params, sample_rate=RATE).advance_to(10.0))
    cut = tmp_path / 'cut.mcap'
    cut.write_bytes(log.read_bytes()[:-100])
    done = mcap_readers.run_program('review', str(cut), '--save', str(tmp_path / 'y.rrd'))
    assert done.returncode == 1 and 'mcap-recover' in done.stderr
    existing = tmp_path / 'existing.rrd'
    existing.write_bytes(b'precious')
    done = mcap_readers.run_program('review', str(log), '--save', str(existing))
    # Bad input, not a failure: nothing was written.
    assert done.returncode == 2 and existing.read_bytes() == b'precious'
    assert '(--overwrite replaces it)' in done.stderr
    done = mcap_readers.run_program('review', str(log))
    assert done.returncode == 2
