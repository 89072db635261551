"""
The node's ``/tf`` and ``/tf_static``: the mechanism's frames, live, for RViz and tf2.

The transforms are those robot_state_publisher would compute from ``joint_states`` and
the URDF on ``robot_description`` (:func:`pendimpact_ros.core.geometry.joint_pose`, which
the MCAP recorder's ``/tf`` uses too): the moving joints (the main mass's prismatic
joint, the pendulum's revolute or the ball's prismatic one) on ``/tf``, the fixed ones
(the pendulum's bob) once on ``/tf_static``, latched. Every frame name has
``tf.frame_prefix`` in front, as robot_state_publisher's own ``frame_prefix`` does, so
that two rigs in one tf tree do not collide; the URDF keeps the bare link names.

``/tf`` carries the first sample at or after each multiple of 1 / ``tf.rate`` of
simulated time (:func:`due_rows`), stamped with its own simulated time: a viewer needs
far fewer transforms than a controller needs joint states, and a tf buffer interpolates
between them. ``tf.rate`` 0 publishes none (then robot_state_publisher can, from
``joint_states``: one source per frame).

tf2_msgs, the type of both topics, has no wheel on PyPI: where it cannot be imported (a
pip install without a ROS 2 installation) the node says so once in its log (info), if
``tf.rate`` asks for ``/tf``, and publishes the rest as usual.
"""

from __future__ import annotations

import importlib
import math
from typing import Any, Callable

from geometry_msgs.msg import TransformStamped
import numpy as np
import numpy.typing as npt
from pendimpact_ros.core import geometry
from pendimpact_ros.core import records as R
from pendimpact_ros.core.params import Params
from pendimpact_ros.core.records import Samples
from pendimpact_ros.core.topics import JOINT_STATE_COLUMNS
from pendimpact_ros.node import messages as rm
from pendimpact_ros.node import qos

FloatArray = npt.NDArray[np.float64]

#: Tolerance [in periods of tf.rate] for a sample time that should be a multiple of the
#: period but is a rounding error below it (k / publish_rate is not exact in binary).
_GRID_TOLERANCE = 1e-9

MISSING_TF2 = ('tf.rate = {rate:g} asks for /tf, but tf2_msgs is not installed (it has no '
               'PyPI wheel; a ROS 2 installation has it): no /tf from the node. '
               'robot_state_publisher can publish it from joint_states '
               '(sim.launch.py robot_state_publisher:=true)')


def due_rows(t: FloatArray, rate: float, last: float) -> tuple[npt.NDArray[np.intp], float]:
    """
    Return the rows of sample times ``t`` [s] due on ``/tf``, and the new ``last``.

    A row is due when it is the first at or after a multiple of 1 / ``rate`` [Hz] of
    simulated time that no earlier row reached; ``last`` is the index of the newest
    multiple reached so far (-inf at the start). ``rate`` 0: none is due.
    """
    if rate <= 0.0 or len(t) == 0:
        return np.zeros(0, dtype=np.intp), last
    bins = np.floor(np.asarray(t) * rate + _GRID_TOLERANCE)
    before = np.concatenate([[last], np.maximum.accumulate(bins)[:-1]])
    due = np.flatnonzero(bins > before)
    return due, max(last, float(bins.max()))


class TransformFrames:
    """
    The transforms of one mechanism, as geometry_msgs/TransformStamped, refilled per sample.

    Parameters
    ----------
    params
        The mechanism (``absorber.type`` and its geometry) and ``tf.frame_prefix``.

    """

    def __init__(self, params: Params) -> None:
        prefix = str(params['tf.frame_prefix'])
        joints = geometry.joints(params)
        names = geometry.joint_names(params.absorber_type)
        column = {name: columns[0] for name, columns in zip(names, JOINT_STATE_COLUMNS)}
        self.moving = [j for j in joints if j.kind != 'fixed']
        self.fixed = [j for j in joints if j.kind == 'fixed']
        self._columns = [column[j.name] for j in self.moving]
        self.transforms = [self._frame(j, prefix) for j in self.moving]
        self.static = [self._frame(j, prefix) for j in self.fixed]
        for joint, frame in zip(self.fixed, self.static):
            xyz, quat = geometry.joint_pose(joint, np.zeros(1))
            self._set(frame, xyz[0], quat[0])

    @staticmethod
    def _frame(joint: geometry.Joint, prefix: str) -> TransformStamped:
        frame = TransformStamped()
        frame.header.frame_id = prefix + joint.parent
        frame.child_frame_id = prefix + joint.child
        return frame

    @staticmethod
    def _set(frame: TransformStamped, xyz: FloatArray, quat: FloatArray) -> None:
        t, r = frame.transform.translation, frame.transform.rotation
        t.x, t.y, t.z = (float(v) for v in xyz)
        r.x, r.y, r.z, r.w = (float(v) for v in quat)

    def fill(self, rows: FloatArray) -> list[list[TransformStamped]]:
        """
        Return the moving joints' transforms of each sample row (columns ``records.S_*``).

        Each row's list holds new messages, stamped with the row's simulated time.
        """
        poses = [geometry.joint_pose(j, rows[:, c]) for j, c in zip(self.moving, self._columns)]
        out = []
        for i, row in enumerate(rows):
            frames = []
            for template, (xyz, quat) in zip(self.transforms, poses):
                frame = TransformStamped()
                frame.header.frame_id = template.header.frame_id
                frame.child_frame_id = template.child_frame_id
                rm.set_stamp(frame.header.stamp, float(row[R.S_T]))
                self._set(frame, xyz[i], quat[i])
                frames.append(frame)
            out.append(frames)
        return out

    def static_frames(self, t: float) -> list[TransformStamped]:
        """Return the fixed joints' transforms, stamped ``t`` [s]."""
        for frame in self.static:
            rm.set_stamp(frame.header.stamp, t)
        return self.static


def tf_message_type() -> Any | None:
    """Return tf2_msgs/TFMessage, or None where tf2_msgs is not installed."""
    try:
        # By name: there is nothing for a type checker to find where it is not installed.
        return importlib.import_module('tf2_msgs.msg').TFMessage
    except ImportError:
        return None


class TfPublisher:
    """
    ``/tf`` at ``tf.rate`` and ``/tf_static`` once, for a node (see the module's notes).

    Parameters
    ----------
    node
        The rclpy node that publishes (its namespace does not apply: /tf is global).
    params
        The parameters in force at the start.
    warn
        Where the one note about a missing tf2_msgs goes.
    t
        Simulated time [s] of the start, the stamp of the static transforms.

    """

    def __init__(self, node: Any, params: Params, warn: Callable[[str], None], *,
                 t: float = 0.0) -> None:
        self._type: Any = tf_message_type()
        self._frames = TransformFrames(params)
        self._last = -math.inf
        self._warned = False
        self._warn = warn
        self.published = 0
        self._pub: Any = None
        self._static_pub: Any = None
        if self._type is None:
            self._check_missing(params)
            return
        self._pub = node.create_publisher(self._type, '/tf', qos.TF)
        self._static_pub = node.create_publisher(self._type, '/tf_static', qos.TF_STATIC)
        self._publish_static(t)

    @property
    def available(self) -> bool:
        """Tell whether tf2_msgs is there, so that /tf can be published."""
        return self._type is not None

    def _check_missing(self, params: Params) -> None:
        rate = float(params['tf.rate'])
        if rate > 0.0 and not self._warned:
            self._warned = True
            self._warn(MISSING_TF2.format(rate=rate))

    def publish(self, samples: Samples, params: Params) -> None:
        """Publish the transforms of the samples due at ``params['tf.rate']``."""
        rate = float(params['tf.rate'])
        if self._pub is None:
            self._check_missing(params)
            return
        rows, self._last = due_rows(samples.t, rate, self._last)
        if not len(rows):
            return
        publish, make = self._pub.publish, self._type
        for frames in self._frames.fill(samples.data[rows]):
            publish(make(transforms=frames))
        self.published += len(rows)

    def geometry_changed(self, params: Params, t: float) -> None:
        """Take a new geometry (a pendulum length set while running) from time ``t`` [s]."""
        self._frames = TransformFrames(params)
        self._publish_static(t)

    def _publish_static(self, t: float) -> None:
        if self._static_pub is not None and self._frames.static:
            self._static_pub.publish(self._type(transforms=self._frames.static_frames(t)))
