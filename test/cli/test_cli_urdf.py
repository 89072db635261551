"""urdf: the installed program prints what the node publishes on robot_description."""

from __future__ import annotations

import os
from pathlib import Path
import random
import subprocess
from xml.etree import ElementTree

from helpers.installed import installed, program
import pytest

DOMAIN = random.SystemRandom().randrange(1, 102)
os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')


def urdf(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([str(program('urdf')), *args], capture_output=True, text=True,
                          timeout=120, check=False)


def test_the_urdf_of_a_file_and_overrides_is_the_nodes(tmp_path: Path) -> None:
    import rclpy
    from rclpy.context import Context
    from rclpy.parameter import Parameter
    from pendimpact_ros.node.sim_node import SimNode

    config = installed('share', 'pendimpact_ros', 'config', 'paper_double.yaml')
    more = tmp_path / 'more.yaml'
    more.write_text('pendimpact_sim:\n  ros__parameters:\n    absorber:\n'
                    '      pendulum_frequency: 0.5\n')
    done = urdf('--params-file', str(config), '--params-file', str(more),
                '--set', 'absorber.clearance_angle=0.2')
    assert done.returncode == 0 and not done.stderr, done.stderr
    robot = ElementTree.fromstring(done.stdout)
    joints = {j.get('name'): j for j in robot.iter('joint')}
    limit = joints['pendulum_joint'].find('limit')
    assert limit is not None
    assert (float(limit.get('lower', 'nan')), float(limit.get('upper', 'nan'))) == (-0.2, 0.2)
    # The bob hangs l = g / omega^2 below the pivot: the second file's frequency won.
    origin = joints['bob_joint'].find('origin')
    assert origin is not None
    assert float(origin.get('xyz', '').split()[2]) == pytest.approx(-9.81 / 0.5 ** 2)
    # Bare link names: the rig's prefix goes in front of the frames, not in the URDF.
    assert {link.get('name') for link in robot.iter('link')} == {
        'world', 'main_mass', 'pendulum', 'bob'}

    context = Context()
    rclpy.init(context=context, domain_id=DOMAIN)
    try:
        node = SimNode(context=context, param_files=[str(config), str(more)],
                       parameter_overrides=[Parameter('absorber.clearance_angle', value=0.2),
                                            Parameter('tf.frame_prefix', value='rig1/')])
        try:
            assert node.description == done.stdout
        finally:
            node.destroy_node()
    finally:
        rclpy.try_shutdown(context=context)


def test_without_a_file_the_built_in_values() -> None:
    done = urdf()
    assert done.returncode == 0
    lengths = [float(j.find('origin').get('xyz').split()[2])  # type: ignore[union-attr]
               for j in ElementTree.fromstring(done.stdout).iter('joint')
               if j.get('name') == 'bob_joint']
    assert lengths == [pytest.approx(-9.81 / 0.75 ** 2)]


@pytest.mark.parametrize('args, words', [
    (('--params-file', 'missing.yaml'), 'missing.yaml: cannot read the parameter file'),
    (('--set', 'absorber.typ=double'), "did you mean 'absorber.type'"),
    (('--set', 'absorber.type=triple'), 'absorber.type'),
])
def test_bad_input_is_one_line(args: tuple[str, ...], words: str) -> None:
    done = urdf(*args)
    assert done.returncode == 2 and not done.stdout
    assert len(done.stderr.splitlines()) == 1 and words in done.stderr, done.stderr
