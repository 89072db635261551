"""
The mechanism's geometry: its kinematic tree as data, and the URDF made from it.

:func:`joints` is the one description of the joints (names, parents, origins, axes,
limits): the URDF published on ``robot_description`` is written from it, and the node
and the MCAP recorder compute ``/tf`` from it (:func:`joint_pose`); the Rerun drawing
takes the same proportions.

Kinematic tree (joint names are those of ``joint_states``)::

    world --main_mass_joint (prismatic, x)--> main_mass
      single, double: main_mass --pendulum_joint (revolute)--> pendulum --fixed--> bob
      classical:      main_mass --ball_joint (prismatic, x)--> ball

The motion is in the x-z plane, z up. The pendulum hangs from the centre of the main
mass; its angle phi is measured from the downward vertical and positive towards +x,
so the bob is at (l sin phi, -l cos phi): that is a rotation about -y. The stops are
bars fixed to main_mass (:func:`stops`), which the URDF and the Rerun drawing both draw:
the single stop hangs from the main mass at the vertical, its face where the bob's
surface touches it at phi = 0 (the pendulum swings on one side of it, 0 <= phi <= 2 pi);
the double stops are arms from the pivot that the bob touches at +-alpha; the cavity
walls stand on the main mass where the ball touches them at +-c.
The URDF also carries a ``<ros2_control>`` block for ``main_mass_joint`` (an effort
command interface; position, velocity and effort state interfaces) that names ros-controls'
topic-based hardware interface and the node's topics, so that a controller manager given
this URDF drives the rig as it is (docs/ros2_control.md).

Sizes are drawn in proportion to the pendulum length l = g / omega^2 (17 m with the
paper's values) or to the cavity half-width c, so that any parameter set looks right.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Mapping
from xml.etree import ElementTree as ET

import numpy as np
import numpy.typing as npt
from pendimpact_ros.core.params import Params
from pendimpact_ros.core.topics import resolve

ROBOT_NAME = 'pendimpact'
# Joints whose positions joint_states carries, and the fixed one of the pendulum's bob.
MAIN_MASS_JOINT = 'main_mass_joint'
PENDULUM_JOINT = 'pendulum_joint'
BALL_JOINT = 'ball_joint'
BOB_JOINT = 'bob_joint'
#: The fixed frame, and the main mass's link (the frame of the virtual accelerometer).
WORLD_LINK = 'world'
MAIN_MASS_LINK = 'main_mass'
# Travel of the main mass in the URDF's joint limit [m]; the model has no such limit,
# but URDF requires one for a prismatic joint.
MAIN_MASS_TRAVEL = 1e3
# Effort and velocity limits are required attributes; the model imposes none.
_UNLIMITED = 1e9
#: The ros2_control hardware plugin the URDF names: ros-controls' topic_based_hardware_
#: interfaces, JointStateTopicSystem (sensor_msgs/JointState commands out, states in).
ROS2_CONTROL_PLUGIN = 'joint_state_topic_hardware_interface/JointStateTopicSystem'
#: The plugin publishes a command only when the commanded positions differ from the
#: states by more than its threshold (1e-5 by default): with an effort-only joint that
#: is |x| > 1e-5 m, so none would go out at rest, and a lockstep rig would wait for
#: ever. Not a positive value: it always publishes.
ROS2_CONTROL_THRESHOLD = '-1'

# Proportions of the drawing, shared by the URDF and the Rerun view: the main mass is a
# box BODY_WIDTH x BODY_HEIGHT pendulum lengths, the bob a ball of BOB_RADIUS lengths,
# the classical impactor a ball of BALL_RADIUS times the gap c.
BODY_WIDTH = 0.3
BODY_HEIGHT = 0.15
BOB_RADIUS = 0.05
BALL_RADIUS = 0.25

#: Thickness of a stop's bar in the plane of motion, in bob (or ball) radii.
STOP_THICKNESS = 0.3

Vector = tuple[float, float, float]
FloatArray = npt.NDArray[np.float64]


@dataclasses.dataclass(frozen=True)
class Joint:
    """
    One joint of the kinematic tree, as URDF has it.

    The child's frame is the parent's moved by ``xyz`` [m] (no rotation: every origin of
    this mechanism is unrotated), then by the joint's motion q: a translation q * axis
    for a prismatic joint [m], a rotation by q about the axis for a revolute one [rad].

    Attributes
    ----------
    name, kind, parent, child
        Joint name, ``'prismatic'``, ``'revolute'`` or ``'fixed'``, and the two links.
    xyz
        Origin of the child in the parent's frame [m].
    axis
        Unit axis of the motion in the parent's frame (None for a fixed joint).
    limits
        Lower and upper position limit [m or rad] (None for a fixed joint).

    """

    name: str
    kind: str
    parent: str
    child: str
    xyz: Vector = (0.0, 0.0, 0.0)
    axis: Vector | None = None
    limits: tuple[float, float] | None = None


def joint_pose(joint: Joint, q: FloatArray) -> tuple[FloatArray, FloatArray]:
    """
    Return the child frame's pose in the parent's for joint positions ``q``, shape (n,).

    As robot_state_publisher computes it: the origin ``xyz``, then the motion, a
    translation q * axis (prismatic) or a rotation by q about the axis (revolute); a
    fixed joint gives its origin. Returns the translation, shape (n, 3) [m], and the
    rotation as a unit quaternion (x, y, z, w), shape (n, 4).
    """
    q = np.asarray(q, dtype=np.float64)
    n = len(q)
    xyz = np.tile(np.array(joint.xyz, dtype=np.float64), (n, 1))
    quat = np.tile(np.array([0.0, 0.0, 0.0, 1.0]), (n, 1))
    if joint.kind == 'fixed' or joint.axis is None:
        return xyz, quat
    axis = np.array(joint.axis, dtype=np.float64)
    axis /= np.linalg.norm(axis)
    if joint.kind == 'prismatic':
        xyz += q[:, None] * axis[None, :]
    elif joint.kind == 'revolute':
        quat[:, :3] = np.sin(0.5 * q)[:, None] * axis[None, :]
        quat[:, 3] = np.cos(0.5 * q)
    else:
        raise ValueError(f'joint {joint.name} is {joint.kind}: only prismatic, revolute and '
                         'fixed joints are supported')
    return xyz, quat


@dataclasses.dataclass(frozen=True)
class Bar:
    """
    A stop: a straight bar fixed to the main mass, a box in the URDF, a thick line in Rerun.

    Attributes
    ----------
    name
        The URDF visual's name (``stop_0``, ``stop_1``).
    start, end
        Its two ends in the main mass's x-z plane [m] (z up, the pivot at the origin).
    thickness
        Its width in the plane of motion [m].
    depth
        Its width across the plane of motion (along y) [m].

    """

    name: str
    start: tuple[float, float]
    end: tuple[float, float]
    thickness: float
    depth: float

    @property
    def length(self) -> float:
        """Return the distance between the ends [m]."""
        return math.hypot(self.end[0] - self.start[0], self.end[1] - self.start[1])

    @property
    def pitch(self) -> float:
        """Return the rotation about +y that turns a box's z axis along the bar [rad]."""
        return math.atan2(self.end[0] - self.start[0], self.end[1] - self.start[1])


def stops(params: Params) -> tuple[Bar, ...]:
    """
    Return the stops of the mechanism ``params`` describe, in the main mass's frame.

    Each bar's face is where the bob's (or the ball's) surface is at the impact, and
    each is fixed to the main mass: hanging from its body, as an arm from the pivot or
    standing on its top.
    """
    kind = params.absorber_type
    if kind in ('single', 'double'):
        length = params.pendulum_length
        bob_r = BOB_RADIUS * length
        thickness = STOP_THICKNESS * bob_r
        reach = length + 1.5 * bob_r
        if kind == 'single':
            # On the side the bob comes from towards phi = 0 (it swings at phi >= 0).
            x = -(bob_r + 0.5 * thickness)
            return (Bar('stop_0', (x, -0.5 * BODY_HEIGHT * length), (x, -reach),
                        thickness, 2.0 * bob_r),)
        alpha = float(params['absorber.clearance_angle'])
        bars = []
        for index, side in enumerate((-1.0, 1.0)):
            # The arm's line passes bob_r + thickness / 2 from the bob's centre at the
            # stop angle, outside the range the pendulum swings in.
            angle = side * (alpha + math.asin(min(1.0, (bob_r + 0.5 * thickness) / length)))
            bars.append(Bar(f'stop_{index}', (0.0, 0.0),
                            (reach * math.sin(angle), -reach * math.cos(angle)),
                            thickness, 2.0 * bob_r))
        return tuple(bars)
    if kind == 'classical':
        gap = float(params['absorber.gap'])
        ball_r = BALL_RADIUS * gap
        wall = 0.1 * gap
        # The ball's centre reaches +-c at an impact; its surface then touches the wall.
        x = gap + ball_r + 0.5 * wall
        return tuple(Bar(f'stop_{index}', (side * x, 0.0), (side * x, 2.0 * ball_r), wall, gap)
                     for index, side in enumerate((-1.0, 1.0)))
    return ()


def joint_names(absorber_type: str) -> list[str]:
    """Return the names of the moving joints, in joint_states order, for an ``absorber.type``."""
    if absorber_type in ('single', 'double'):
        return [MAIN_MASS_JOINT, PENDULUM_JOINT]
    if absorber_type == 'classical':
        return [MAIN_MASS_JOINT, BALL_JOINT]
    return [MAIN_MASS_JOINT]


def joints(params: Params) -> tuple[Joint, ...]:
    """
    Return the joints of the mechanism ``params`` describe, parents before children.

    The main mass slides along x; the pendulum turns about -y (phi from the downward
    vertical, positive towards +x) with its bob fixed at l below the pivot; the
    classical impactor slides along x at its radius above the main mass's origin.
    """
    kind = params.absorber_type
    main = Joint(MAIN_MASS_JOINT, 'prismatic', WORLD_LINK, MAIN_MASS_LINK,
                 axis=(1.0, 0.0, 0.0), limits=(-MAIN_MASS_TRAVEL, MAIN_MASS_TRAVEL))
    if kind in ('single', 'double'):
        length = params.pendulum_length
        if kind == 'single':
            # The pendulum swings on one side of the stop at the vertical; one that goes
            # over the top comes down on its other face, at phi = 2 pi.
            limits = (0.0, 2.0 * math.pi)
        else:
            alpha = float(params['absorber.clearance_angle'])
            limits = (-alpha, alpha)
        return (main,
                Joint(PENDULUM_JOINT, 'revolute', MAIN_MASS_LINK, 'pendulum',
                      axis=(0.0, -1.0, 0.0), limits=limits),
                Joint(BOB_JOINT, 'fixed', 'pendulum', 'bob', xyz=(0.0, 0.0, -length)))
    if kind == 'classical':
        gap = float(params['absorber.gap'])
        return (main,
                Joint(BALL_JOINT, 'prismatic', MAIN_MASS_LINK, 'ball',
                      xyz=(0.0, 0.0, BALL_RADIUS * gap), axis=(1.0, 0.0, 0.0),
                      limits=(-gap, gap)))
    return (main,)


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


def _joint(robot: ET.Element, joint: Joint) -> None:
    element = ET.SubElement(robot, 'joint', name=joint.name, type=joint.kind)
    ET.SubElement(element, 'parent', link=joint.parent)
    ET.SubElement(element, 'child', link=joint.child)
    ET.SubElement(element, 'origin', xyz=_xyz(*joint.xyz), rpy='0 0 0')
    if joint.axis is not None:
        ET.SubElement(element, 'axis', xyz=_xyz(*joint.axis))
    if joint.limits is not None:
        ET.SubElement(element, 'limit', lower=_num(joint.limits[0]),
                      upper=_num(joint.limits[1]), effort=_num(_UNLIMITED),
                      velocity=_num(_UNLIMITED))


def _box(x: float, y: float, z: float) -> tuple[str, dict[str, str]]:
    return 'box', {'size': _xyz(x, y, z)}


def _sphere(radius: float) -> tuple[str, dict[str, str]]:
    return 'sphere', {'radius': _num(radius)}


def _cylinder(radius: float, length: float) -> tuple[str, dict[str, str]]:
    return 'cylinder', {'radius': _num(radius), 'length': _num(length)}


def robot_description(params: Params, *, topics: Mapping[str, str] | None = None) -> str:
    """
    Return the URDF of the mechanism ``params`` describe, as an XML string.

    ``topics`` gives the absolute names of ``joint_commands`` and ``joint_states`` for
    the ``<ros2_control>`` block (the node's, after namespace and remapping); by default
    ``joint_commands.topic`` and ``joint_states`` in the root namespace.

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
    ET.SubElement(robot, 'link', name=WORLD_LINK)
    main = ET.SubElement(robot, 'link', name=MAIN_MASS_LINK)
    if kind in ('single', 'double'):
        _pendulum(robot, main, params, m1, m2)
    elif kind == 'classical':
        _classical(robot, main, params, m1, m2)
    else:
        size = 1.0
        _visual(main, 'body', 'structure', _box(size, 0.5 * size, 0.5 * size))
        _inertial(main, m1, 0.5 * size)
    for joint in joints(params):
        _joint(robot, joint)
    names = {'joint_commands': resolve(str(params['joint_commands.topic'])),
             'joint_states': resolve('joint_states'), **(topics or {})}
    _ros2_control(robot, names['joint_commands'], names['joint_states'])
    ET.indent(robot)
    return '<?xml version="1.0"?>\n' + ET.tostring(robot, encoding='unicode') + '\n'


def _ros2_control(robot: ET.Element, commands: str, states: str) -> None:
    # The plugin's hardware parameters are the two topics (absolute, so that a controller
    # manager in any namespace finds the rig's) and its command threshold.
    block = ET.SubElement(robot, 'ros2_control', name=ROBOT_NAME, type='system')
    hardware = ET.SubElement(block, 'hardware')
    ET.SubElement(hardware, 'plugin').text = ROS2_CONTROL_PLUGIN
    for name, value in (('joint_commands_topic', commands), ('joint_states_topic', states),
                        ('trigger_joint_command_threshold', ROS2_CONTROL_THRESHOLD)):
        ET.SubElement(hardware, 'param', name=name).text = value
    joint = ET.SubElement(block, 'joint', name=MAIN_MASS_JOINT)
    # Force-driven: effort is the only command; the states are those joint_states carries.
    ET.SubElement(joint, 'command_interface', name='effort')
    for interface in ('position', 'velocity', 'effort'):
        ET.SubElement(joint, 'state_interface', name=interface)


def _pendulum(robot: ET.Element, main: ET.Element, params: Params, m1: float,
              m2: float) -> None:
    length = params.pendulum_length
    bob_r = BOB_RADIUS * length
    _visual(main, 'body', 'structure', _box(BODY_WIDTH * length, BODY_HEIGHT * length,
                                            BODY_HEIGHT * length))
    _stops(main, params)
    # After every visual: Rerun's URDF reader refuses a link whose visuals are not
    # together ("duplicate field `visual`").
    _inertial(main, m1, BODY_HEIGHT * length)
    pendulum = ET.SubElement(robot, 'link', name='pendulum')
    _visual(pendulum, 'rod', 'absorber', _cylinder(0.1 * bob_r, length),
            xyz=(0.0, 0.0, -0.5 * length))
    bob = ET.SubElement(robot, 'link', name='bob')
    _visual(bob, 'bob', 'absorber', _sphere(bob_r))
    _inertial(bob, m2, bob_r)


def _stops(main: ET.Element, params: Params) -> None:
    for bar in stops(params):
        # A box whose z axis the pitch turns along the bar, centred between its ends.
        centre = (0.5 * (bar.start[0] + bar.end[0]), 0.0, 0.5 * (bar.start[1] + bar.end[1]))
        _visual(main, bar.name, 'stop', _box(bar.thickness, bar.depth, bar.length),
                xyz=centre, rpy=(0.0, bar.pitch, 0.0))


def _classical(robot: ET.Element, main: ET.Element, params: Params, m1: float,
               m2: float) -> None:
    gap = float(params['absorber.gap'])
    ball_r = BALL_RADIUS * gap
    wall = 0.1 * gap
    # The cavity sits on top of the main mass; the ball's centre moves on z = ball_r
    # (the origin of its joint).
    _visual(main, 'body', 'structure', _box(2.0 * (gap + ball_r + wall), gap, gap),
            xyz=(0.0, 0.0, -0.5 * gap))
    _stops(main, params)
    _inertial(main, m1, 0.5 * gap, xyz=(0.0, 0.0, -0.5 * gap))
    ball = ET.SubElement(robot, 'link', name='ball')
    _visual(ball, 'ball', 'absorber', _sphere(ball_r))
    _inertial(ball, m2, ball_r)
