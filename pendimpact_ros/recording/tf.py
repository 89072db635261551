"""
``/tf`` and ``/tf_static`` from the state, as robot_state_publisher makes them.

The joints are those of :func:`pendimpact_ros.core.geometry.joints`, the description the
URDF on ``robot_description`` is written from, so a viewer that loads the URDF and
follows ``/tf`` draws the mechanism where the model has it. Each moving joint gives
parent -> child: its origin, then its motion q (a translation q * axis for a prismatic
joint, a rotation by q about the axis for a revolute one), q read from the sample
column joint_states carries for it (:func:`pendimpact_ros.core.geometry.joint_pose`, which
the node's ``/tf`` uses too); fixed joints go to ``/tf_static``, once. Every frame name
has ``tf.frame_prefix`` in front, as on the node's topics.
"""

from __future__ import annotations

from typing import Any, Mapping, Sequence

import numpy as np
import numpy.typing as npt

from pendimpact_ros.core import geometry
from pendimpact_ros.core.errors import RecorderError
from pendimpact_ros.core.params import Params
from pendimpact_ros.core.topics import JOINT_STATE_COLUMNS
from pendimpact_ros.recording import typestore
from pendimpact_ros.recording.bulk_cdr import FixedLayout

FloatArray = npt.NDArray[np.float64]

_IDENTITY = (0.0, 0.0, 0.0, 1.0)
# The fields of one transform in a FixedLayout, with the joint's index in front.
_FIELDS = ('tx', 'ty', 'tz', 'qx', 'qy', 'qz', 'qw')


def _transform(joint: geometry.Joint, t_ns: int, xyz: Sequence[float],
               quat: Sequence[float], prefix: str) -> Any:
    msg = typestore.types()
    translation = msg['geometry_msgs/msg/Vector3'](x=xyz[0], y=xyz[1], z=xyz[2])
    rotation = msg['geometry_msgs/msg/Quaternion'](x=quat[0], y=quat[1], z=quat[2], w=quat[3])
    return msg['geometry_msgs/msg/TransformStamped'](
        header=typestore.header(prefix + joint.parent, t_ns),
        child_frame_id=prefix + joint.child,
        transform=msg['geometry_msgs/msg/Transform'](translation=translation,
                                                     rotation=rotation))


def _tf_message(transforms: list[Any]) -> bytes:
    return typestore.encode(typestore.types()['tf2_msgs/msg/TFMessage'](transforms=transforms))


class TransformBuilder:
    """
    The ``/tf`` payloads of sample rows, and the ``/tf_static`` payload, of one mechanism.

    Parameters
    ----------
    params
        The parameters the mechanism's geometry comes from, and ``tf.frame_prefix``, which
        every frame name gets, as on the node's ``/tf``.

    Raises
    ------
    RecorderError
        If a moving joint is neither prismatic nor revolute.

    """

    def __init__(self, params: Params) -> None:
        joints = geometry.joints(params)
        names = geometry.joint_names(params.absorber_type)
        column = {name: columns[0] for name, columns in zip(names, JOINT_STATE_COLUMNS)}
        self.fixed = [j for j in joints if j.kind == 'fixed']
        self.moving = [j for j in joints if j.kind != 'fixed']
        for joint in self.moving:
            if joint.kind not in ('prismatic', 'revolute') or joint.axis is None:
                raise RecorderError(f'joint {joint.name} is {joint.kind}: only prismatic, '
                                    'revolute and fixed joints are supported')
        self._columns = [column[j.name] for j in self.moving]
        self.prefix = str(params['tf.frame_prefix'])
        names = [f'{i}.{field}' for i in range(len(self.moving)) for field in _FIELDS]
        self.layout = FixedLayout(self.message, names) if self.moving else None

    def message(self, values: Mapping[str, float], t_ns: int) -> bytes:
        """Return one ``/tf`` payload of transform values (the keys of :meth:`columns`)."""
        transforms = []
        for i, joint in enumerate(self.moving):
            xyz = [values[f'{i}.{field}'] for field in _FIELDS[:3]]
            quat = [values[f'{i}.{field}'] for field in _FIELDS[3:]]
            transforms.append(_transform(joint, t_ns, xyz, quat, self.prefix))
        return _tf_message(transforms)

    def static_message(self, t_ns: int) -> bytes | None:
        """Return the ``/tf_static`` payload of the fixed joints, or None if there are none."""
        if not self.fixed:
            return None
        return _tf_message([_transform(j, t_ns, j.xyz, _IDENTITY, self.prefix)
                            for j in self.fixed])

    def columns(self, samples: FloatArray) -> dict[str, FloatArray]:
        """Return the transform values of every row, ``'<joint>.<field>'`` -> column."""
        columns: dict[str, FloatArray] = {}
        for i, (joint, col) in enumerate(zip(self.moving, self._columns)):
            xyz, quat = geometry.joint_pose(joint, samples[:, col])
            for k, field in enumerate(_FIELDS):
                columns[f'{i}.{field}'] = (xyz[:, k] if k < 3 else quat[:, k - 3])
        return columns

    def encode(self, samples: FloatArray, t_ns: npt.NDArray[np.int64]) -> list[bytes]:
        """Return the ``/tf`` payload of every sample row (columns ``records.S_*``)."""
        if self.layout is None:
            return []
        return self.layout.encode(self.columns(samples), t_ns)
