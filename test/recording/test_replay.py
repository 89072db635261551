"""
Replay in-process: logs the recorder writes from the engine, read back and replayed.

The node's own runs are in test_replay_node.py; here the run is driven directly, so that
the advance times and the parameter sets can be chosen, and the service event types are
checked against the std_srvs wheel (its type descriptions and its serializer).
"""

from __future__ import annotations

import json
from pathlib import Path
import random
import sys

import numpy as np
from pendimpact_ros.core.params import Params
from pendimpact_ros.core.replay import replay
from pendimpact_ros.core.replay_inputs import JointCommand, LogInputs
from pendimpact_ros.core.simulator import Simulator
from pendimpact_ros.recording import replay_log, typestore
from pendimpact_ros.recording.recorder import Recorder
import pytest

RATE = 100.0
# A fast pendulum started off its stop: impacts from the start.
PARAMS = Params({'absorber.pendulum_frequency': 5.0, 'initial.state': [0.0, 0.0, 0.1, 0.0],
                 'sim.publish_rate': RATE})


def _record(path: Path, seed: int) -> None:
    """Advance in uneven chunks, as the node's pacing does, with a parameter set at 2 s."""
    chunks = random.Random(seed)
    sim = Simulator(PARAMS, sample_rate=RATE)
    changed = PARAMS.with_overrides({'excitation.frequency': 1.3,
                                     'absorber.restitution': 0.5})
    with Recorder(path, PARAMS, sample_rate=RATE) as recorder:
        k = 0
        recorder.on_output(sim.advance_to(0.0), sim.params, 0)
        while k < 4 * RATE:
            k = min(k + chunks.randint(1, 25), int(4 * RATE))
            if k >= 2 * RATE and sim.params is PARAMS:
                sim.set_params(changed)
            recorder.on_output(sim.advance_to(k / RATE), sim.params, 0)


def test_a_run_in_uneven_chunks_replays_bit_for_bit(tmp_path: Path) -> None:
    log = tmp_path / 'run.mcap'
    _record(log, seed=1)
    read = replay_log.read(log)
    assert read.complete and len(read.inputs.parameter_sets) == 1
    result = replay(read.inputs, read.recorded, tolerance=0.0)
    assert result.parting is None, result.parting
    assert result.samples == 4 * RATE + 1 and result.impacts > 3
    assert all(v == 0.0 for joint in result.largest.values() for v in joint.values())


def test_without_the_advance_times_the_replay_parts(tmp_path: Path) -> None:
    # The integrator stops at every time it is advanced to: sample by sample is not the
    # same run, so the log must say when the engine was advanced.
    log = tmp_path / 'run.mcap'
    _record(log, seed=2)
    read = replay_log.read(log)
    by_sample = LogInputs(params=read.inputs.params, sample_rate=RATE,
                          advances=[k / RATE for k in range(int(4 * RATE) + 1)],
                          parameter_sets=read.inputs.parameter_sets)
    result = replay(by_sample, read.recorded, tolerance=0.0)
    assert result.parting is not None
    largest = max(v for joint in result.largest.values() for v in joint.values())
    assert 0.0 < largest < 1e-3


def test_a_parameter_set_is_replayed_at_its_exact_time(tmp_path: Path) -> None:
    log = tmp_path / 'run.mcap'
    _record(log, seed=3)
    read = replay_log.read(log)
    (applied,) = read.inputs.parameter_sets
    # Taken where the engine stood: the last time advanced to before the chunk past 2 s.
    advances = list(read.inputs.advances)
    i = advances.index(applied.applied)
    assert advances[i] < 2.0 <= advances[i + 1]
    assert applied.params['absorber.restitution'] == 0.5
    late = LogInputs(params=read.inputs.params, sample_rate=RATE,
                     advances=read.inputs.advances,
                     parameter_sets=[type(applied)(applied.applied + 1.0 / RATE,
                                                   applied.params)])
    result = replay(late, read.recorded, tolerance=1e-12)
    assert result.parting is not None and result.parting.t > applied.applied


def test_actuator_commands_are_checked_as_the_node_does() -> None:
    from pendimpact_ros.core.replay import _actuator_effort

    def command(names: tuple[str, ...], **values: tuple[float, ...]) -> JointCommand:
        return JointCommand(0, names, values.get('position', ()), values.get('velocity', ()),
                            values.get('effort', ()), 0.0)

    assert _actuator_effort(command(('main_mass_joint',), effort=(2.5,))) == 2.5
    assert _actuator_effort(command(('main_mass_joint',), effort=(float('nan'),))) == 0.0
    assert _actuator_effort(command(('main_mass_joint',))) == 0.0
    assert _actuator_effort(command(('pendulum_joint',), effort=(1.0,))) is None
    assert _actuator_effort(command(('main_mass_joint',), position=(0.1,))) is None
    assert _actuator_effort(command(('main_mass_joint',), position=(float('nan'),),
                                    effort=(1.0,))) == 1.0


def _wheel_type_hashes(srv: str) -> dict[str, str]:
    path = Path(sys.prefix, 'share', 'std_srvs', 'srv', f'{srv}.json')
    if not path.exists():
        pytest.skip(f'no {path}')
    return {h['type_name']: h['hash_string'] for h in json.loads(path.read_text())['type_hashes']}


@pytest.mark.parametrize('srv', ['Trigger', 'SetBool'])
def test_service_event_types_are_rosidls(srv: str) -> None:
    wanted = _wheel_type_hashes(srv)
    for name in (f'std_srvs/srv/{srv}_Event', f'std_srvs/srv/{srv}_Request',
                 f'std_srvs/srv/{srv}_Response', 'service_msgs/msg/ServiceEventInfo'):
        assert typestore.definition(name).type_hash == wanted[name], name


def test_service_events_serialize_as_rclpy_reads_them() -> None:
    pytest.importorskip('rclpy')
    from pendimpact_ros.node import messages
    from rclpy.serialization import deserialize_message
    from std_srvs.srv import SetBool

    request, response = SetBool.Request(data=True), SetBool.Response(success=True, message='x')
    for event in messages.service_events(SetBool, request, response, 1.25, 7):
        payload = typestore.serialize('std_srvs/srv/SetBool_Event', typestore.plain(event))
        back = deserialize_message(payload, SetBool.Event)
        assert back == event
        assert back.info.sequence_number == 7 and back.info.stamp.nanosec == 250_000_000
    assert [e.info.event_type for e in messages.service_events(
        SetBool, request, response, 0.0, 1)] == [1, 2]
    assert np.array_equal(back.info.client_gid, np.zeros(16, dtype=np.uint8))
