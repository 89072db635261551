"""
The URDF of robot_description (pendimpact_ros.core.geometry), checked as a kinematic tree.

Forward kinematics is done here from the URDF's own joints (origin, axis, rotation by
Rodrigues' formula), independently of how urdf.py builds them, and compared with the
model's geometry: the bob at (x + l sin phi, -l cos phi), the ball at x + y.
"""

from __future__ import annotations

import math
from xml.etree import ElementTree

import numpy as np
from pendimpact_ros.core.geometry import robot_description
from pendimpact_ros.core.params import Params
import pytest


def parse(params: Params) -> ElementTree.Element:
    return ElementTree.fromstring(robot_description(params))


def numbers(text: str | None) -> np.ndarray:
    assert text is not None
    return np.array([float(v) for v in text.split()])


def rotation(axis: np.ndarray, angle: float) -> np.ndarray:
    k = axis / np.linalg.norm(axis)
    cross = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
    return np.eye(3) + math.sin(angle) * cross + (1.0 - math.cos(angle)) * cross @ cross


def position(robot: ElementTree.Element, link: str, joints: dict[str, float]) -> np.ndarray:
    """Return the origin of ``link`` in world, for the given joint values."""
    by_child = {j.find('child').get('link'): j for j in robot.findall('joint')}
    chain = []
    while link != 'world':
        joint = by_child[link]
        chain.append(joint)
        link = joint.find('parent').get('link')
    point, frame = np.zeros(3), np.eye(3)
    for joint in reversed(chain):
        origin = joint.find('origin')
        assert numbers(origin.get('rpy')).tolist() == [0.0, 0.0, 0.0]
        point = point + frame @ numbers(origin.get('xyz'))
        value = joints.get(joint.get('name'), 0.0)
        kind = joint.get('type')
        if kind == 'prismatic':
            point = point + frame @ numbers(joint.find('axis').get('xyz')) * value
        elif kind == 'revolute':
            frame = frame @ rotation(numbers(joint.find('axis').get('xyz')), value)
        else:
            assert kind == 'fixed'
    return point


def test_every_joint_connects_declared_links_into_one_tree() -> None:
    for kind in ('none', 'single', 'double', 'classical'):
        robot = parse(Params({'absorber.type': kind}))
        links = {link.get('name') for link in robot.iter('link')}
        children = [j.find('child').get('link') for j in robot.findall('joint')]
        parents = {j.find('parent').get('link') for j in robot.findall('joint')}
        assert len(children) == len(set(children)) == len(links) - 1
        assert parents | set(children) <= links and 'world' not in children
        for visual in robot.iter('visual'):
            assert visual.find('material').get('name') in {
                m.get('name') for m in robot.findall('material')}


@pytest.mark.parametrize('kind, joints', [
    ('none', {'main_mass_joint': 'prismatic'}),
    ('single', {'main_mass_joint': 'prismatic', 'pendulum_joint': 'revolute',
                'bob_joint': 'fixed'}),
    ('double', {'main_mass_joint': 'prismatic', 'pendulum_joint': 'revolute',
                'bob_joint': 'fixed'}),
    ('classical', {'main_mass_joint': 'prismatic', 'ball_joint': 'prismatic'}),
])
def test_joints_are_the_joint_states_names(kind: str, joints: dict[str, str]) -> None:
    robot = parse(Params({'absorber.type': kind}))
    assert {j.get('name'): j.get('type') for j in robot.findall('joint')} == joints


@pytest.mark.parametrize('kind', ['single', 'double'])
def test_the_bob_moves_as_the_model_says(kind: str) -> None:
    params = Params({'absorber.type': kind, 'absorber.pendulum_frequency': 0.75})
    robot = parse(params)
    length = 9.81 / 0.75 ** 2
    for x, phi in ((0.0, 0.0), (0.3, 0.05), (-1.2, -0.08)):
        if kind == 'single':
            phi = abs(phi)
        bob = position(robot, 'bob', {'main_mass_joint': x, 'pendulum_joint': phi})
        assert np.allclose(bob, [x + length * math.sin(phi), 0.0, -length * math.cos(phi)])


def test_joint_limits_are_the_stops() -> None:
    def limits(robot: ElementTree.Element, name: str) -> tuple[float, float]:
        (joint,) = [j for j in robot.findall('joint') if j.get('name') == name]
        limit = joint.find('limit')
        return float(limit.get('lower')), float(limit.get('upper'))

    # The single stop is a bar at the vertical with two faces: 0 <= phi <= 2 pi.
    single = parse(Params({'absorber.type': 'single'}))
    assert limits(single, 'pendulum_joint') == pytest.approx((0.0, 2.0 * math.pi))
    double = parse(Params({'absorber.type': 'double', 'absorber.clearance_angle': 0.05}))
    assert limits(double, 'pendulum_joint') == (-0.05, 0.05)
    classical = parse(Params({'absorber.type': 'classical', 'absorber.gap': 0.4}))
    assert limits(classical, 'ball_joint') == (-0.4, 0.4)


def _bar(visual: ElementTree.Element) -> tuple[np.ndarray, np.ndarray, float]:
    """Return a stop box's two ends [m] and its thickness in the plane of motion [m]."""
    centre = np.array(numbers(visual.find('origin').get('xyz')))
    pitch = numbers(visual.find('origin').get('rpy'))[1]
    thickness, _, length = numbers(visual.find('geometry/box').get('size'))
    # rpy's pitch turns the box's z axis to (sin, 0, cos).
    along = np.array([math.sin(pitch), 0.0, math.cos(pitch)])
    return centre - 0.5 * length * along, centre + 0.5 * length * along, thickness


def _distance(point: np.ndarray, a: np.ndarray, b: np.ndarray) -> float:
    d = (b - a) / np.linalg.norm(b - a)
    return float(np.linalg.norm((point - a) - np.dot(point - a, d) * d))


def _stop_visuals(robot: ElementTree.Element) -> list[ElementTree.Element]:
    return [v for v in robot.find("link[@name='main_mass']").iter('visual')
            if v.get('name', '').startswith('stop')]


def test_the_double_stops_are_arms_from_the_pivot_where_the_bob_meets_them() -> None:
    alpha = 0.1
    params = Params({'absorber.type': 'double', 'absorber.clearance_angle': alpha})
    robot = parse(params)
    bob_radius = float(robot.find("link[@name='bob']/visual/geometry/sphere").get('radius'))
    length = params.pendulum_length
    stops = _stop_visuals(robot)
    assert len(stops) == 2
    for visual, angle in zip(stops, (-alpha, alpha)):
        start, end, thickness = _bar(visual)
        # Fixed to the main mass: one end at the pivot, the other beyond the bob.
        # The URDF writes 9 significant digits.
        assert np.allclose(start, 0.0, atol=1e-6) or np.allclose(end, 0.0, atol=1e-6)
        bob = np.array([length * math.sin(angle), 0.0, -length * math.cos(angle)])
        # The bob's surface on the bar's face at the stop angle, from inside the range.
        assert _distance(bob, start, end) == pytest.approx(bob_radius + thickness / 2)
        tip = end if np.linalg.norm(end) > np.linalg.norm(start) else start
        assert np.linalg.norm(tip) > length + bob_radius
        assert math.atan2(tip[0], -tip[2]) * angle > alpha * abs(angle)


def test_the_single_stop_hangs_from_the_main_mass_where_the_bob_meets_it() -> None:
    params = Params({'absorber.type': 'single'})
    robot = parse(params)
    bob_radius = float(robot.find("link[@name='bob']/visual/geometry/sphere").get('radius'))
    body = numbers(robot.find("link[@name='main_mass']/visual/geometry/box").get('size'))
    (visual,) = _stop_visuals(robot)
    start, end, thickness = _bar(visual)
    top, bottom = (start, end) if start[2] > end[2] else (end, start)
    assert top[2] == pytest.approx(-0.5 * body[2]) and abs(top[0]) < 0.5 * body[0]
    bob = np.array([0.0, 0.0, -params.pendulum_length])
    assert bottom[2] < bob[2] - bob_radius
    # At phi = 0 the bob, which swings at phi >= 0, lies on the bar's face.
    assert top[0] == pytest.approx(-(bob_radius + thickness / 2))
    assert _distance(bob, top, bottom) == pytest.approx(bob_radius + thickness / 2)


def test_the_cavity_walls_stand_where_the_ball_meets_them() -> None:
    params = Params({'absorber.type': 'classical', 'absorber.gap': 0.4})
    robot = parse(params)
    ball_radius = float(robot.find("link[@name='ball']/visual/geometry/sphere").get('radius'))
    walls = [v for v in robot.find("link[@name='main_mass']").iter('visual')
             if v.get('name', '').startswith('stop')]
    assert len(walls) == 2
    for visual, side in zip(walls, (-1.0, 1.0)):
        centre = numbers(visual.find('origin').get('xyz'))
        thickness = numbers(visual.find('geometry/box').get('size'))[0]
        ball = position(robot, 'ball', {'ball_joint': side * 0.4})
        # At y = +-c the ball's surface touches the wall's inner face.
        assert abs(centre[0] - ball[0]) - thickness / 2 == pytest.approx(ball_radius)
        assert centre[2] == pytest.approx(ball[2])


def test_masses_are_the_parameters() -> None:
    robot = parse(Params({'absorber.type': 'single', 'structure.mass': 2.0,
                          'absorber.mass_ratio': 0.05}))
    masses = {link.get('name'): float(link.find('inertial/mass').get('value'))
              for link in robot.iter('link') if link.find('inertial') is not None}
    assert masses == pytest.approx({'main_mass': 2.0, 'bob': 0.1})


@pytest.mark.parametrize('kind', ['none', 'single', 'double', 'classical'])
def test_the_ros2_control_block_drives_main_mass_joint_through_the_topic_plugin(
        kind: str) -> None:
    robot = parse(Params({'absorber.type': kind}))
    (block,) = robot.findall('ros2_control')
    assert block.get('type') == 'system' and block.get('name')
    hardware = block.find('hardware')
    assert hardware is not None
    assert hardware.findtext('plugin') == \
        'joint_state_topic_hardware_interface/JointStateTopicSystem'
    params = {p.get('name'): p.text for p in hardware.findall('param')}
    assert params['joint_commands_topic'] == '/joint_commands'
    assert params['joint_states_topic'] == '/joint_states'
    # The plugin skips a command while |position state - command| <= its threshold.
    assert float(params['trigger_joint_command_threshold'] or 'nan') <= 0.0
    # One joint, force-driven, with the states joint_states carries; a real URDF joint.
    (joint,) = block.findall('joint')
    assert joint.get('name') == 'main_mass_joint'
    assert [c.get('name') for c in joint.findall('command_interface')] == ['effort']
    assert [s.get('name') for s in joint.findall('state_interface')] == \
        ['position', 'velocity', 'effort']
    assert 'main_mass_joint' in {j.get('name') for j in robot.findall('joint')}


def test_the_ros2_control_block_names_the_topics_it_is_given() -> None:
    params = Params({'joint_commands.topic': 'ros2_control/commands'})
    assert '<param name="joint_commands_topic">/ros2_control/commands</param>' in \
        robot_description(params)
    urdf = robot_description(params, topics={'joint_commands': '/rig1/cmd',
                                             'joint_states': '/rig1/joint_states'})
    hardware = ElementTree.fromstring(urdf).find('ros2_control/hardware')
    assert hardware is not None
    params_ = {p.get('name'): p.text for p in hardware.findall('param')}
    assert params_['joint_commands_topic'] == '/rig1/cmd'
    assert params_['joint_states_topic'] == '/rig1/joint_states'
