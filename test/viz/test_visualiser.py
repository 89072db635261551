"""The Rerun views: what a saved recording holds, the sinks, loopback by default."""

from __future__ import annotations

import math
import os
from pathlib import Path
import signal
import socket
import subprocess
import time
from types import SimpleNamespace

from helpers import mcap_readers
import numpy as np
from pendimpact_ros.core import records as R
from pendimpact_ros.core.errors import ConfigError, RecorderError
from pendimpact_ros.core.params import Params
from pendimpact_ros.core.records import ImpactEvents, Output, Samples
from pendimpact_ros.core.simulator import Simulator
import pytest

rr = pytest.importorskip('rerun')
# Our own module after rerun, an optional package: a broken visualiser fails, never skips.
from pendimpact_ros.viz import visualiser  # noqa: E402, I100

RATE = 250.0
SERIES = {'/structure/x', '/structure/xd', '/structure/xdd', '/structure/force',
          '/absorber/s', '/absorber/sd'}
EXPECTED = (SERIES | {f'{s}/impacts' for s in SERIES}
            | {'/events', '/phase/map', '/phase/map/trajectory', '/phase/map/impacts',
               '/phase/map/axes', '/phase/map/ticks', '/phase/map/grid', '/phase/map/frame',
               '/phase/map/titles', '/mechanism/scene', '/mechanism/scene/mass',
               '/mechanism/scene/spring', '/mechanism/scene/damper', '/mechanism/scene/wall',
               '/mechanism/scene/rail', '/mechanism/scene/bob', '/mechanism/scene/stops'})


@pytest.fixture(autouse=True)
def strict() -> object:
    # rr.log only warns about bad input unless told otherwise.
    rr.set_strict_mode(True)
    yield
    rr.set_strict_mode(False)


def pieces(output: Output, step: int) -> list[Output]:
    """Cut an output in pieces of ``step`` samples, impacts with the piece they fall in."""
    s, e = output.samples, output.impacts
    cuts = list(range(0, len(s), step)) + [len(s)]
    out = []
    for a, b in zip(cuts[:-1], cuts[1:]):
        end = s.t[b] if b < len(s) else math.inf
        mine = (e.t >= s.t[a]) & (e.t < end) if a else e.t < end
        out.append(Output(Samples(s.data[a:b]), ImpactEvents(e.data[mine])))
    return out


def record(path: Path, params: Params, duration: float, step: int = 97) -> Output:
    output = Simulator(params, sample_rate=RATE).advance_to(duration)
    view = visualiser.Visualiser(params, mode='save', path=str(path))
    for piece in pieces(output, step):
        view.on_output(piece, params, 0)
    view.close()
    view.close()
    return output


def test_saved_views_hold_the_run(tmp_path: Path) -> None:
    params = Params({'absorber.type': 'single'})
    path = tmp_path / 'run.rrd'
    output = record(path, params, 20.0)
    assert len(output.impacts) > 0
    done = mcap_readers.rerun('rrd', 'verify', str(path))
    assert done.returncode == 0, done.stdout + done.stderr
    entities, timelines, rows = mcap_readers.rrd_entities(path)
    assert EXPECTED | {'/mechanism/scene/rod'} <= set(entities)
    assert 'sim_time' in timelines
    n, m = len(output.samples), len(output.impacts)
    for path_ in SERIES:
        assert rows[path_] == n and rows[f'{path_}/impacts'] == m, path_
    times, values = mcap_readers.rrd_column(path, '/structure/x', 'Scalars:scalars')
    assert times == [round(t * 1e9) for t in output.samples.t]
    np.testing.assert_array_equal([v[0] for v in values], output.samples.x)
    # Impacts: on the x and s series at the impact's own values; one log line each.
    times, values = mcap_readers.rrd_column(path, '/structure/x/impacts', 'Scalars:scalars')
    assert times == [round(t * 1e9) for t in output.impacts.t]
    np.testing.assert_array_equal([v[0] for v in values], output.impacts.data[:, R.E_X])
    _, texts = mcap_readers.rrd_column(path, '/events', 'TextLog:text')
    lines = [text for batch in texts for text in batch]
    # One line each, short enough for the view to show whole, the impact's own numbers in it.
    impact_lines = [line for line in lines if '  stop: v ' in line]
    assert len(impact_lines) == m
    for line, impact in zip(impact_lines, output.impacts):
        assert line.startswith(f'{impact.t:.4f} s  stop: v {impact.v_before:+.4g} → '
                               f'{impact.v_after:+.4g} m/s, '), line
        assert len(line) < 60 and 'deep' not in line, line
    # The drawing: at most FRAME_RATE frames per simulated second, the bob where the
    # pendulum puts it.
    times, bobs = mcap_readers.rrd_column(path, '/mechanism/scene/bob', 'Points2D:positions')
    assert len(times) <= 20.0 * visualiser.FRAME_RATE + 1
    assert len(times) >= 20.0 * visualiser.FRAME_RATE - 1
    by_time = {round(t * 1e9): row for t, row in zip(output.samples.t, output.samples.data)}
    length = params.pendulum_length
    for t_ns, (bob,) in zip(times, bobs):
        row = by_time[t_ns]
        x, s = row[R.S_X], row[R.S_S]
        assert bob == pytest.approx([x + length * math.sin(s), -length * math.cos(s)],
                                    rel=1e-6, abs=1e-5)
    # The phase map: one strip per frame, each starting where the one before ended.
    _, strips = mcap_readers.rrd_column(path, '/phase/map/trajectory', 'LineStrips2D:strips')
    assert len(strips) == len(times) - 1
    for before, after in zip(strips, strips[1:]):
        assert before[0][-1] == after[0][0]
    reader = rr.chunk.RrdReader(str(path))
    assert reader.blueprints(), 'no blueprint in the file'


def test_classical_ball_and_bare_structure(tmp_path: Path) -> None:
    params = Params({'absorber.type': 'classical'})
    path = tmp_path / 'classical.rrd'
    output = record(path, params, 6.0)
    times, balls = mcap_readers.rrd_column(path, '/mechanism/scene/bob', 'Points2D:positions')
    by_time = {round(t * 1e9): row for t, row in zip(output.samples.t, output.samples.data)}
    for t_ns, (ball,) in zip(times, balls):
        row = by_time[t_ns]
        assert ball[0] == pytest.approx(row[R.S_X] + row[R.S_S], abs=1e-5)
    bare = tmp_path / 'bare.rrd'
    record(bare, Params({'absorber.type': 'none'}), 3.0)
    entities, _, _ = mcap_readers.rrd_entities(bare)
    assert '/mechanism/scene/mass' in entities and '/mechanism/scene/bob' not in entities


def test_resets_and_commands_reach_the_event_log(tmp_path: Path) -> None:
    params = Params()
    path = tmp_path / 'run.rrd'
    sim = Simulator(params, sample_rate=RATE)
    view = visualiser.Visualiser(params, mode='save', path=str(path))
    view.on_output(sim.advance_to(1.0), params, 0)
    view.on_command('excitation', SimpleNamespace(data=[0.5, 1.2]), 1.0)
    sim.reset()
    view.on_output(sim.advance_to(2.0), params, 1)
    view.close()
    _, texts = mcap_readers.rrd_column(path, '/events', 'TextLog:text')
    lines = [text for batch in texts for text in batch]
    assert '1.0000 s  excitation: [0.5, 1.2]' in lines
    assert any(line.endswith('s  reset: episode 1') for line in lines), lines


def test_refusals(tmp_path: Path) -> None:
    params = Params()
    existing = tmp_path / 'run.rrd'
    existing.write_bytes(b'precious')
    with pytest.raises(RecorderError, match='refusing to overwrite'):
        visualiser.Visualiser(params, mode='save', path=str(existing))
    assert existing.read_bytes() == b'precious'
    with pytest.raises(ConfigError, match='rerun.path'):
        visualiser.Visualiser(params, mode='save')
    with pytest.raises(ConfigError, match='rerun.mode'):
        visualiser.Visualiser(params, mode='off')
    assert visualiser.from_params(params) is None
    with pytest.raises(ConfigError):
        visualiser.parse_serve_address('127.0.0.1:99999')


def test_serve_address() -> None:
    parse = visualiser.parse_serve_address
    assert parse('') == ('127.0.0.1', visualiser.SERVE_PORT)
    assert parse('0.0.0.0') == ('0.0.0.0', visualiser.SERVE_PORT)
    assert parse('192.168.1.5:9000') == ('192.168.1.5', 9000)
    assert parse('rerun+http://127.0.0.1:9100/proxy') == ('127.0.0.1', 9100)
    assert parse('[::1]:9001') == ('::1', 9001)


def _free_port() -> int:
    with socket.socket() as probe:
        probe.bind(('127.0.0.1', 0))
        return int(probe.getsockname()[1])


def _listening(port: int) -> set[str]:
    """Return the local addresses listening on TCP ``port`` (IPv4 and IPv6)."""
    found = set()
    for table in ('/proc/net/tcp', '/proc/net/tcp6'):
        try:
            lines = Path(table).read_text(encoding='ascii').splitlines()[1:]
        except FileNotFoundError:
            continue
        for line in lines:
            local, state = line.split()[1], line.split()[3]
            address, hex_port = local.split(':')
            if state == '0A' and int(hex_port, 16) == port:
                found.add(address)
    return found


def test_serve_binds_to_loopback() -> None:
    port = _free_port()
    params = Params({'rerun.mode': 'serve', 'rerun.url': f':{port}'})
    view = visualiser.from_params(params)
    assert view is not None
    try:
        view.on_output(Simulator(params, sample_rate=RATE).advance_to(0.5), params, 0)
        deadline = time.monotonic() + 10.0
        while not _listening(port) and time.monotonic() < deadline:
            time.sleep(0.05)
        # 127.0.0.1 in /proc/net/tcp's little-endian hex; nothing on all interfaces.
        assert _listening(port) == {'0100007F'}
        assert view.uri is not None and '127.0.0.1' in view.uri
    finally:
        view.close()


def test_connect_streams_to_a_viewer(tmp_path: Path) -> None:
    port = _free_port()
    received = tmp_path / 'received.rrd'
    # Rerun's server without a viewer: it listens and saves what arrives.
    server = subprocess.Popen(
        [mcap_readers.rerun_binary(), '--bind', '127.0.0.1', '--port', str(port), '--save',
         str(received)], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
        env=dict(os.environ, CI='1'), start_new_session=True)
    try:
        deadline = time.monotonic() + 20.0
        while not _listening(port) and time.monotonic() < deadline:
            time.sleep(0.05)
        params = Params()
        output = Simulator(params, sample_rate=RATE).advance_to(2.0)
        view = visualiser.Visualiser(params, mode='connect',
                                     url=f'rerun+http://127.0.0.1:{port}/proxy')
        view.on_output(output, params, 0)
        view.close()
        rows: dict[str, int] = {}
        while rows.get('/structure/x') != len(output.samples) and time.monotonic() < deadline:
            time.sleep(0.2)
            try:
                rows = mcap_readers.rrd_entities(received)[2]
            except Exception:  # noqa: B902 - the file is still being written
                rows = {}
        assert rows.get('/structure/x') == len(output.samples)
    finally:
        os.killpg(server.pid, signal.SIGTERM)
        server.wait(20)


def test_compliant_contacts_have_a_force_panel_and_full_event_lines(tmp_path: Path) -> None:
    params = Params({'absorber.type': 'single', 'model.contact': 'hunt_crossley',
                     'contact.stiffness': 1e5})
    path = tmp_path / 'contact.rrd'
    output = record(path, params, 15.0)
    m = len(output.impacts)
    assert m > 0
    entities, _, rows = mcap_readers.rrd_entities(path)
    assert rows['/contact/force'] == len(output.samples) and rows['/contact/force/peaks'] == m
    # The sample column is the torque on the pendulum: the force at the bob is it over l.
    _, forces = mcap_readers.rrd_column(path, '/contact/force', 'Scalars:scalars')
    np.testing.assert_allclose([f[0] for f in forces],
                               np.abs(output.samples.data[:, R.S_CONTACT])
                               / params.pendulum_length, rtol=1e-12)
    _, peaks = mcap_readers.rrd_column(path, '/contact/force/peaks', 'Scalars:scalars')
    np.testing.assert_array_equal([p[0] for p in peaks], output.impacts.force_max)
    # The sampled force never exceeds the located peak of its contact.
    assert max(f[0] for f in forces) <= max(output.impacts.force_max) * (1 + 1e-9)
    _, texts = mcap_readers.rrd_column(path, '/events', 'TextLog:text')
    lines = [text for batch in texts for text in batch if '  stop: v ' in text]
    assert len(lines) == m
    for line, impact in zip(lines, output.impacts):
        assert line.endswith(' deep') and ' ms, peak ' in line, line
        assert f'{impact.duration * 1e3:.3g} ms' in line, line


def test_a_rigid_run_has_no_contact_panel(tmp_path: Path) -> None:
    path = tmp_path / 'rigid.rrd'
    record(path, Params({'absorber.type': 'single'}), 2.0)
    entities, _, _ = mcap_readers.rrd_entities(path)
    assert not any(e.startswith('/contact') for e in entities)
