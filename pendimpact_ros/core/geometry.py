"""
The URDF of the mechanism, published on ``robot_description``.

Kinematic tree (joint names are those of ``joint_states``)::

    world --main_mass_joint (prismatic, x)--> main_mass
      single, double: main_mass --pendulum_joint (revolute)--> pendulum --fixed--> bob
      classical:      main_mass --ball_joint (prismatic, x)--> ball

The motion is in the x-z plane, z up. The pendulum hangs from the centre of the main
mass; its angle phi is measured from the downward vertical and positive towards +x,
so the bob is at (l sin phi, -l cos phi): that is a rotation about -y. The stops are
drawn as fixed visuals of main_mass: the single stop as the bar at the vertical (the
pendulum swings on one side of it, 0 <= phi <= 2 pi), the double stops and the cavity
walls where the bob (or the ball) touches them.
Sizes are drawn in proportion to the pendulum length l = g / omega^2 (17 m with the
paper's values) or to the cavity half-width c, so that any parameter set looks right.
"""

from __future__ import annotations

import math
from xml.etree import ElementTree as ET

from pendimpact_ros.core.params import Params

ROBOT_NAME = 'pendimpact'
# Travel of the main mass in the URDF's joint limit [m]; the model has no such limit,
# but URDF requires one for a prismatic joint.
MAIN_MASS_TRAVEL = 1e3
# Effort and velocity limits are required attributes; the model imposes none.
_UNLIMITED = 1e9

# Proportions of the drawing, shared by the URDF and the Rerun view: the main mass is a
# box BODY_WIDTH x BODY_HEIGHT pendulum lengths, the bob a ball of BOB_RADIUS lengths,
# the classical impactor a ball of BALL_RADIUS times the gap c.
BODY_WIDTH = 0.3
BODY_HEIGHT = 0.15
BOB_RADIUS = 0.05
BALL_RADIUS = 0.25

_COLOURS = {
    'structure': '0.35 0.45 0.6 1',
    'absorber': '0.85 0.45 0.15 1',
    'stop': '0.2 0.2 0.2 1',
}


def _num(value: float) -> str:
    return f'{value:.9g}'


def _xyz(*values: float) -> str:
    return ' '.join(_num(v) for v in values)


def _visual(link: ET.Element, name: str, colour: str, geometry: tuple[str, dict[str, str]],
            xyz: tuple[float, float, float] = (0.0, 0.0, 0.0),
            rpy: tuple[float, float, float] = (0.0, 0.0, 0.0)) -> None:
    visual = ET.SubElement(link, 'visual', name=name)
    ET.SubElement(visual, 'origin', xyz=_xyz(*xyz), rpy=_xyz(*rpy))
    shape, attributes = geometry
    ET.SubElement(ET.SubElement(visual, 'geometry'), shape, attributes)
    ET.SubElement(visual, 'material', name=colour)


def _inertial(link: ET.Element, mass: float, radius: float,
              xyz: tuple[float, float, float] = (0.0, 0.0, 0.0)) -> None:
    # A solid sphere of the link's mass: the model treats both bodies as point masses,
    # and a viewer needs only something positive.
    inertial = ET.SubElement(link, 'inertial')
    ET.SubElement(inertial, 'origin', xyz=_xyz(*xyz), rpy='0 0 0')
    ET.SubElement(inertial, 'mass', value=_num(mass))
    moment = _num(0.4 * mass * radius * radius)
    ET.SubElement(inertial, 'inertia', ixx=moment, ixy='0', ixz='0', iyy=moment, iyz='0',
                  izz=moment)


def _joint(robot: ET.Element, name: str, kind: str, parent: str, child: str, *,
           xyz: tuple[float, float, float] = (0.0, 0.0, 0.0),
           axis: tuple[float, float, float] | None = None,
           limits: tuple[float, float] | None = None) -> None:
    joint = ET.SubElement(robot, 'joint', name=name, type=kind)
    ET.SubElement(joint, 'parent', link=parent)
    ET.SubElement(joint, 'child', link=child)
    ET.SubElement(joint, 'origin', xyz=_xyz(*xyz), rpy='0 0 0')
    if axis is not None:
        ET.SubElement(joint, 'axis', xyz=_xyz(*axis))
    if limits is not None:
        ET.SubElement(joint, 'limit', lower=_num(limits[0]), upper=_num(limits[1]),
                      effort=_num(_UNLIMITED), velocity=_num(_UNLIMITED))


def _box(x: float, y: float, z: float) -> tuple[str, dict[str, str]]:
    return 'box', {'size': _xyz(x, y, z)}


def _sphere(radius: float) -> tuple[str, dict[str, str]]:
    return 'sphere', {'radius': _num(radius)}


def _cylinder(radius: float, length: float) -> tuple[str, dict[str, str]]:
    return 'cylinder', {'radius': _num(radius), 'length': _num(length)}


def robot_description(params: Params) -> str:
    """
    Return the URDF of the mechanism ``params`` describe, as an XML string.

    The geometry depends on ``absorber.type``, the pendulum length (from
    ``absorber.pendulum_frequency`` and ``model.gravity``), ``absorber.clearance_angle``
    and ``absorber.gap``; the inertial masses on ``structure.mass`` and
    ``absorber.mass_ratio``.
    """
    kind = params.absorber_type
    m1 = float(params['structure.mass'])
    m2 = float(params['absorber.mass_ratio']) * m1
    robot = ET.Element('robot', name=ROBOT_NAME)
    for name, rgba in _COLOURS.items():
        ET.SubElement(ET.SubElement(robot, 'material', name=name), 'color', rgba=rgba)
    ET.SubElement(robot, 'link', name='world')
    main = ET.SubElement(robot, 'link', name='main_mass')
    _joint(robot, 'main_mass_joint', 'prismatic', 'world', 'main_mass', axis=(1.0, 0.0, 0.0),
           limits=(-MAIN_MASS_TRAVEL, MAIN_MASS_TRAVEL))
    if kind in ('single', 'double'):
        _pendulum(robot, main, params, m1, m2)
    elif kind == 'classical':
        _classical(robot, main, params, m1, m2)
    else:
        size = 1.0
        _visual(main, 'body', 'structure', _box(size, 0.5 * size, 0.5 * size))
        _inertial(main, m1, 0.5 * size)
    ET.indent(robot)
    return '<?xml version="1.0"?>\n' + ET.tostring(robot, encoding='unicode') + '\n'


def _pendulum(robot: ET.Element, main: ET.Element, params: Params, m1: float,
              m2: float) -> None:
    length = params.pendulum_length
    bob_r = BOB_RADIUS * length
    _visual(main, 'body', 'structure', _box(BODY_WIDTH * length, BODY_HEIGHT * length,
                                            BODY_HEIGHT * length))
    _inertial(main, m1, BODY_HEIGHT * length)
    thickness = 0.2 * bob_r
    if params.absorber_type == 'single':
        # A bar at the vertical below the pivot. The pendulum swings on its +x face
        # (phi >= 0); one that goes over the top comes down on its other face, at
        # phi = 2 pi. The rod rests against it, so it is drawn just behind the plane of
        # motion, where it does not hide the rod.
        limits = (0.0, 2.0 * math.pi)
        _visual(main, 'stop_0', 'stop', _box(thickness, thickness, length + bob_r),
                xyz=(0.0, -(bob_r + thickness), -0.5 * (length + bob_r)))
    else:
        alpha = float(params['absorber.clearance_angle'])
        limits = (-alpha, alpha)
        for index, angle in enumerate((-alpha, alpha)):
            # A block that touches the bob at the stop angle, on the side the bob comes
            # from: beyond +alpha for the upper stop, before -alpha for the lower.
            offset = math.copysign(bob_r + 0.5 * thickness, angle)
            x = length * math.sin(angle) + offset * math.cos(angle)
            z = -length * math.cos(angle) + offset * math.sin(angle)
            # rpy pitch -angle turns the block's thin x side along the path's tangent.
            _visual(main, f'stop_{index}', 'stop',
                    _box(thickness, 2.0 * bob_r, 2.0 * bob_r),
                    xyz=(x, 0.0, z), rpy=(0.0, -angle, 0.0))
    pendulum = ET.SubElement(robot, 'link', name='pendulum')
    _visual(pendulum, 'rod', 'absorber', _cylinder(0.1 * bob_r, length),
            xyz=(0.0, 0.0, -0.5 * length))
    _joint(robot, 'pendulum_joint', 'revolute', 'main_mass', 'pendulum',
           axis=(0.0, -1.0, 0.0), limits=limits)
    bob = ET.SubElement(robot, 'link', name='bob')
    _visual(bob, 'bob', 'absorber', _sphere(bob_r))
    _inertial(bob, m2, bob_r)
    _joint(robot, 'bob_joint', 'fixed', 'pendulum', 'bob', xyz=(0.0, 0.0, -length))


def _classical(robot: ET.Element, main: ET.Element, params: Params, m1: float,
               m2: float) -> None:
    gap = float(params['absorber.gap'])
    ball_r = BALL_RADIUS * gap
    wall = 0.1 * gap
    # The cavity sits on top of the main mass; the ball's centre moves on z = ball_r.
    _visual(main, 'body', 'structure', _box(2.0 * (gap + ball_r + wall), gap, gap),
            xyz=(0.0, 0.0, -0.5 * gap))
    _inertial(main, m1, 0.5 * gap, xyz=(0.0, 0.0, -0.5 * gap))
    for index, side in enumerate((-1.0, 1.0)):
        # The ball's centre reaches +-c at an impact, its surface then touches the wall.
        _visual(main, f'stop_{index}', 'stop', _box(wall, gap, 2.0 * ball_r),
                xyz=(side * (gap + ball_r + 0.5 * wall), 0.0, ball_r))
    ball = ET.SubElement(robot, 'link', name='ball')
    _visual(ball, 'ball', 'absorber', _sphere(ball_r))
    _inertial(ball, m2, ball_r)
    _joint(robot, 'ball_joint', 'prismatic', 'main_mass', 'ball', xyz=(0.0, 0.0, ball_r),
           axis=(1.0, 0.0, 0.0), limits=(-gap, gap))
