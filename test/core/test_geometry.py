"""The kinematic tree as data: the joints the URDF is written from, and joint_states' names."""

from __future__ import annotations

from xml.etree import ElementTree

from pendimpact_ros.core import geometry
from pendimpact_ros.core.params import Params
import pytest

KINDS = ('none', 'single', 'double', 'classical')


def _attr(element: ElementTree.Element | None, name: str) -> str:
    assert element is not None
    value = element.get(name)
    assert value is not None, name
    return value


def _numbers(text: str) -> tuple[float, ...]:
    return tuple(float(v) for v in text.split())


@pytest.mark.parametrize('kind', KINDS)
def test_moving_joints_are_joint_states_names_in_order(kind: str) -> None:
    joints = geometry.joints(Params({'absorber.type': kind}))
    moving = [j.name for j in joints if j.kind != 'fixed']
    assert moving == geometry.joint_names(kind)


@pytest.mark.parametrize('kind', KINDS)
def test_parents_come_before_children_from_the_world(kind: str) -> None:
    known = {geometry.WORLD_LINK}
    for joint in geometry.joints(Params({'absorber.type': kind})):
        assert joint.parent in known and joint.child not in known, joint
        known.add(joint.child)
        assert (joint.axis is None) == (joint.kind == 'fixed') == (joint.limits is None)


@pytest.mark.parametrize('kind', KINDS)
def test_the_urdf_has_exactly_these_joints(kind: str) -> None:
    params = Params({'absorber.type': kind, 'absorber.clearance_angle': 0.07,
                     'absorber.gap': 0.8})
    robot = ElementTree.fromstring(geometry.robot_description(params))
    written = []
    for element in robot.findall('joint'):
        axis, limit = element.find('axis'), element.find('limit')
        written.append((
            _attr(element, 'name'), _attr(element, 'type'),
            _attr(element.find('parent'), 'link'), _attr(element.find('child'), 'link'),
            _numbers(_attr(element.find('origin'), 'xyz')),
            None if axis is None else _numbers(_attr(axis, 'xyz')),
            None if limit is None else (float(_attr(limit, 'lower')),
                                        float(_attr(limit, 'upper')))))
    expected = [(j.name, j.kind, j.parent, j.child, j.xyz, j.axis, j.limits)
                for j in geometry.joints(params)]
    # The URDF writes 9 significant digits.
    assert [w[:4] for w in written] == [e[:4] for e in expected]
    for got, want in zip(written, expected):
        for got_values, want_values in zip(got[4:], want[4:]):
            assert (got_values is None) == (want_values is None), got[0]
            if want_values is not None:
                assert got_values == pytest.approx(want_values, rel=1e-8), got[0]


def test_the_joints_follow_the_parameters() -> None:
    double = geometry.joints(Params({'absorber.type': 'double',
                                     'absorber.clearance_angle': 0.05}))
    assert double[1].limits == (-0.05, 0.05)
    params = Params({'absorber.type': 'single'})
    bob = geometry.joints(params)[2]
    assert bob.kind == 'fixed' and bob.xyz == (0.0, 0.0, -params.pendulum_length)
    ball = geometry.joints(Params({'absorber.type': 'classical', 'absorber.gap': 2.0}))[1]
    assert ball.limits == (-2.0, 2.0) and ball.xyz[2] == geometry.BALL_RADIUS * 2.0
