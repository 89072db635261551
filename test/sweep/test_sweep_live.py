"""``sweep --live`` against a real ``sim`` node process, both observed over DDS."""

from __future__ import annotations

import os
from pathlib import Path
import random
import signal
import subprocess
import textwrap
import time
from typing import Iterator

from helpers.files import rows
from helpers.installed import installed
from pendimpact_ros.core.metrics import CONTACT_METRIC_NAMES, METRIC_NAMES
import pytest
from rcl_interfaces.srv import GetParameters
import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node


DOMAIN = random.SystemRandom().randrange(1, 102)
NAMESPACE = f'/test_sweep_live_{os.getpid()}'
NODE = f'{NAMESPACE}/pendimpact_sim'


def environment() -> dict[str, str]:
    """Return this environment on the test's own ROS domain, on loopback."""
    return dict(os.environ, ROS_DOMAIN_ID=str(DOMAIN), ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')


@pytest.fixture(scope='module')
def sim(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Path]:
    """Start the installed ``sim`` on paper_single.yaml, as fast as it goes."""
    yield from _start_sim(tmp_path_factory, NAMESPACE)


def _start_sim(tmp_path_factory: pytest.TempPathFactory, namespace: str,
               *settings: str) -> Iterator[Path]:
    log = tmp_path_factory.mktemp('sim') / 'sim.log'
    config = installed('share', 'pendimpact_ros', 'config', 'paper_single.yaml')
    extra = [arg for setting in settings for arg in ('-p', setting)]
    with open(log, 'wb') as out:
        process = subprocess.Popen(
            [str(installed('lib', 'pendimpact_ros', 'sim')), '--ros-args', '--params-file',
             str(config), '-r', f'__ns:={namespace}', '-p', 'sim.real_time_factor:=0.0',
             *extra], stdout=out, stderr=subprocess.STDOUT, env=environment())
    try:
        yield log
    finally:
        process.send_signal(signal.SIGINT)
        try:
            process.wait(timeout=20)
        except subprocess.TimeoutExpired:
            process.kill()
            process.wait()


def sweep(*args: str | Path, timeout: float = 300) -> subprocess.CompletedProcess[str]:
    """Run the installed ``sweep`` on the test's domain."""
    return subprocess.run([str(installed('lib', 'pendimpact_ros', 'sweep')),
                           *map(str, args)], capture_output=True, text=True,
                          timeout=timeout, env=environment(), check=False)


def node_parameter(name: str) -> float:
    """Ask the node for a double parameter, from a private context."""
    context = Context()
    rclpy.init(context=context, domain_id=DOMAIN)
    node = Node('test_sweep_live_observer', context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    try:
        client = node.create_client(GetParameters, f'{NODE}/get_parameters')
        end = time.monotonic() + 10
        while not client.service_is_ready():
            assert time.monotonic() < end
            executor.spin_once(timeout_sec=0.05)
        future = client.call_async(GetParameters.Request(names=[name]))
        while not future.done():
            assert time.monotonic() < end
            executor.spin_once(timeout_sec=0.05)
        return float(future.result().values[0].double_value)
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown(context=context)


SWEEP = f"""\
    base: {Path(__file__).resolve().parents[2] / 'config' / 'paper_single.yaml'}
    duration: 20
    steady_periods: 5
    vary:
      excitation.frequency: [1.4, 1.55]
      absorber.clearance_angle: [0.05]
    sets:
      - {{absorber.restitution: 0.5}}
      - {{absorber.restitution: 0.7, absorber.mass_ratio: 0.06}}
    """


def test_live_sweep_matches_the_offline_one(sim: Path, tmp_path: Path) -> None:
    path = tmp_path / 'sweep.yaml'
    path.write_text(textwrap.dedent(SWEEP))
    # As fast as possible the node publishes faster than the sweep reads: 10 times real
    # time for the sweep (at 50 a loaded 2-core machine loses samples, which the sweep
    # then reports as an incomplete run).
    live = sweep(path, '--out', tmp_path / 'live', '--live', '--node', NODE,
                 '--live-real-time-factor', '10')
    assert live.returncode == 0, live.stderr + sim.read_text()
    assert f'live on {NODE}' in live.stderr
    offline = sweep(path, '--out', tmp_path / 'offline', '--no-plots')
    assert offline.returncode == 0, offline.stderr
    live_rows = rows(tmp_path / 'live' / 'results.csv')
    offline_rows = rows(tmp_path / 'offline' / 'results.csv')
    assert live_rows[0] == offline_rows[0]
    assert len(live_rows) == 5
    width = len(live_rows[0]) - len(METRIC_NAMES) - 1
    for got, want in zip(live_rows[1:], offline_rows[1:]):
        assert got[:width] == want[:width]
        assert got[-1] == 'ok', got
        metrics = dict(zip(METRIC_NAMES, map(float, got[width:-1])))
        exact = dict(zip(METRIC_NAMES, map(float, want[width:-1])))
        # Extremes of 100 Hz samples against the located ones: (Omega dt)^2 / 8 ~ 3e-5.
        for name in ('a_max', 'a_ss', 'suppression'):
            assert metrics[name] == pytest.approx(exact[name], rel=1e-3), (got[:width], name)
        # The same impacts in the window; its length in periods may differ in the last bit.
        assert metrics['impacts_per_period'] == pytest.approx(exact['impacts_per_period'],
                                                              rel=1e-12)
        # The node's integrator stops at every tick, the offline one does not: they agree
        # to the tolerance.
        assert metrics['impact_speed_max'] == pytest.approx(exact['impact_speed_max'],
                                                            rel=1e-6)
        for name in ('damping_loss_per_period', 'impact_loss_per_period'):
            assert metrics[name] == pytest.approx(exact[name], rel=2e-2, abs=1e-6), name
    for metric in METRIC_NAMES:
        # Rigid stops: no contacts, and no empty plots of their metrics.
        drawn = metric not in CONTACT_METRIC_NAMES
        assert (tmp_path / 'live' / f'{metric}.png').is_file() == drawn, metric
    # The node keeps the last set, and gets its own real-time factor back.
    assert node_parameter('excitation.frequency') == 1.55
    assert node_parameter('absorber.mass_ratio') == 0.06
    assert node_parameter('sim.real_time_factor') == 0.0


def test_live_refuses_what_the_node_cannot_change(sim: Path, tmp_path: Path) -> None:
    path = tmp_path / 'sweep.yaml'
    path.write_text('vary: {absorber.type: [single, double]}\nduration: 10\n')
    done = sweep(path, '--out', tmp_path / 'out', '--live', '--node', NODE)
    assert done.returncode == 2
    assert 'absorber.type: read-only on a running node' in done.stderr
    assert not (tmp_path / 'out').exists()
    path.write_text('set: {absorber.type: double}\nvary: {absorber.restitution: [0.5]}\n'
                    'duration: 10\n')
    done = sweep(path, '--out', tmp_path / 'out', '--live', '--node', NODE)
    assert done.returncode == 2
    assert "needs absorber.type = 'double'" in done.stderr and "has 'single'" in done.stderr
    assert not (tmp_path / 'out').exists()


def test_live_without_a_node_is_one_line(tmp_path: Path) -> None:
    path = tmp_path / 'sweep.yaml'
    path.write_text('vary: {absorber.restitution: [0.5]}\nduration: 10\n')
    done = sweep(path, '--out', tmp_path / 'out', '--live', '--node', '/nobody/here',
                 '--live-timeout', '2')
    assert done.returncode == 2
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and 'no node /nobody/here answers' in lines[0], done.stderr


CONTACT_NAMESPACE = f'{NAMESPACE}_contact'
CONTACT_SWEEP = f"""\
    base: {Path(__file__).resolve().parents[2] / 'config' / 'paper_single.yaml'}
    duration: 20
    steady_periods: 2
    set: {{model.contact: hunt_crossley, contact.stiffness: 1.0e5}}
    vary:
      excitation.frequency: [1.5]
    """


@pytest.fixture()
def contact_sim(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Path]:
    """Start a second ``sim`` with compliant (soft, Hunt-Crossley) stops."""
    yield from _start_sim(tmp_path_factory, CONTACT_NAMESPACE, 'model.contact:=hunt_crossley',
                          'contact.stiffness:=100000.0')


def test_live_contact_metrics_are_the_offline_ones(contact_sim: Path, tmp_path: Path) -> None:
    path = tmp_path / 'sweep.yaml'
    path.write_text(textwrap.dedent(CONTACT_SWEEP))
    live = sweep(path, '--out', tmp_path / 'live', '--live', '--node',
                 f'{CONTACT_NAMESPACE}/pendimpact_sim', '--live-real-time-factor', '10',
                 '--no-plots')
    assert live.returncode == 0, live.stderr + contact_sim.read_text()
    offline = sweep(path, '--out', tmp_path / 'offline', '--no-plots')
    assert offline.returncode == 0, offline.stderr
    (got,) = rows(tmp_path / 'live' / 'results.csv')[1:]
    (want,) = rows(tmp_path / 'offline' / 'results.csv')[1:]
    width = len(got) - len(METRIC_NAMES) - 1
    assert got[-1] == 'ok', got
    metrics = dict(zip(METRIC_NAMES, map(float, got[width:-1])))
    exact = dict(zip(METRIC_NAMES, map(float, want[width:-1])))
    # From the impacts messages, which carry the located contact's own numbers; the node
    # stops its integrator at every tick, the offline run does not.
    for name in ('contact_force_max', 'penetration_max'):
        assert exact[name] > 0.0
        assert metrics[name] == pytest.approx(exact[name], rel=1e-5), name
    # The shortest contact: every one counts live, only those that separate offline.
    assert 0.0 < metrics['contact_duration_min'] <= exact['contact_duration_min'] * (1 + 1e-5)
