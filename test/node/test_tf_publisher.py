"""
The node's /tf (pendimpact_ros.node.tf_publisher): which samples, which frames, where.

tf2_msgs has no wheel here, so the publishing itself is checked only where it is
installed (the last test says which case ran); the samples due, the frames and their
poses are geometry_msgs messages and run everywhere.
"""

from __future__ import annotations

import itertools
import math
import os
import random

import numpy as np
from pendimpact_ros.core import records as R
from pendimpact_ros.core.params import Params
from pendimpact_ros.core.records import Samples
from pendimpact_ros.core.simulator import Simulator
from pendimpact_ros.node.tf_publisher import due_rows, tf_message_type, TransformFrames
import pytest

DOMAIN = random.SystemRandom().randrange(1, 102)
os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')


@pytest.mark.parametrize('rate, tf_rate', [(100.0, 30.0), (100.0, 50.0), (1000.0, 7.0),
                                           (100.0, 100.0), (100.0, 250.0)])
def test_the_first_sample_at_or_after_each_multiple_of_the_period_is_due(
        rate: float, tf_rate: float) -> None:
    t = np.arange(0, int(10 * rate) + 1) / rate
    rows, last = due_rows(t, tf_rate, -math.inf)
    if tf_rate >= rate:
        np.testing.assert_array_equal(rows, np.arange(len(t)))
    else:
        # One per multiple k / tf_rate in [0, 10], and it is the first sample at or
        # after it: the sample before it is earlier than the multiple.
        assert len(rows) == math.floor(10 * tf_rate + 1e-9) + 1
        for k, row in enumerate(rows):
            assert t[row] >= k / tf_rate - 1e-12
            assert row == 0 or t[row - 1] < k / tf_rate - 1e-12
    # Fed in pieces, as the node's ticks do, the same rows.
    pieces, mark, start = [], -math.inf, 0
    sizes = itertools.cycle([1, 7, 3, 50, 13])
    while start < len(t):
        size = next(sizes)
        got, mark = due_rows(t[start:start + size], tf_rate, mark)
        pieces.extend((got + start).tolist())
        start += size
    assert pieces == rows.tolist() and mark == last


def test_rate_zero_publishes_nothing() -> None:
    rows, last = due_rows(np.arange(10) / 10.0, 0.0, -math.inf)
    assert len(rows) == 0 and last == -math.inf


def _compose(frames: list) -> dict[str, np.ndarray]:
    """Return each frame's origin in the root frame, composing the transforms."""
    def rotate(q: tuple[float, ...], v: np.ndarray) -> np.ndarray:
        x, y, z, w = q
        u = np.array([x, y, z])
        return v + 2.0 * np.cross(u, np.cross(u, v) + w * v)

    def mul(a: tuple[float, ...], b: tuple[float, ...]) -> tuple[float, ...]:
        ax, ay, az, aw = a
        bx, by, bz, bw = b
        return (aw * bx + ax * bw + ay * bz - az * by, aw * by - ax * bz + ay * bw + az * bx,
                aw * bz + ax * by - ay * bx + az * bw, aw * bw - ax * bx - ay * by - az * bz)

    parents = {f.child_frame_id: f.header.frame_id for f in frames}
    (root,) = set(parents.values()) - set(parents)
    pose = {root: (np.zeros(3), (0.0, 0.0, 0.0, 1.0))}
    pending = list(frames)
    while pending:
        for frame in list(pending):
            if frame.header.frame_id in pose:
                p, q = pose[frame.header.frame_id]
                t, r = frame.transform.translation, frame.transform.rotation
                pose[frame.child_frame_id] = (p + rotate(q, np.array([t.x, t.y, t.z])),
                                              mul(q, (r.x, r.y, r.z, r.w)))
                pending.remove(frame)
    return {name: p for name, (p, _) in pose.items()}


@pytest.mark.parametrize('kind', ['single', 'double', 'classical', 'none'])
def test_the_frames_put_the_links_where_the_model_has_them(kind: str) -> None:
    params = Params({'absorber.type': kind, 'tf.frame_prefix': 'rig2/'})
    frames = TransformFrames(params)
    output = Simulator(params, sample_rate=50.0).advance_to(30.0)
    rows = output.samples.data
    length = params.pendulum_length
    for row, moving in zip(rows, frames.fill(rows)):
        stamp = moving[0].header.stamp
        assert stamp.sec * 1_000_000_000 + stamp.nanosec == R.to_nanoseconds(row[R.S_T])
        where = _compose(moving + frames.static_frames(row[R.S_T]))
        x, s = row[R.S_X], row[R.S_S]
        assert set(where) == {f'rig2/{link}' for link in {
            'single': ('world', 'main_mass', 'pendulum', 'bob'),
            'double': ('world', 'main_mass', 'pendulum', 'bob'),
            'classical': ('world', 'main_mass', 'ball'), 'none': ('world', 'main_mass')}[kind]}
        np.testing.assert_allclose(where['rig2/main_mass'], [x, 0.0, 0.0], atol=1e-12)
        if kind in ('single', 'double'):
            # The bob at (l sin phi, -l cos phi) from the pivot at the main mass's centre.
            np.testing.assert_allclose(
                where['rig2/bob'], [x + length * math.sin(s), 0.0, -length * math.cos(s)],
                atol=1e-9 * length)
        elif kind == 'classical':
            assert where['rig2/ball'][0] == pytest.approx(x + s, abs=1e-12)


def test_the_nodes_frames_are_the_logs() -> None:
    # The recorder's /tf (rosbags' encoding, at every sample) and the node's, at a sample.
    from pendimpact_ros.recording.tf import TransformBuilder
    from rosbags.typesys import get_typestore, Stores

    store = get_typestore(Stores.ROS2_JAZZY)
    params = Params({'absorber.type': 'single', 'tf.frame_prefix': 'a/'})
    rows = Simulator(params, sample_rate=20.0).advance_to(20.0).samples.data
    builder = TransformBuilder(params)
    payloads = builder.encode(rows, R.to_nanoseconds_array(rows[:, R.S_T]))
    for node_frames, payload in zip(TransformFrames(params).fill(rows), payloads):
        logged = store.deserialize_cdr(payload, 'tf2_msgs/msg/TFMessage').transforms
        assert len(logged) == len(node_frames)
        for ours, theirs in zip(node_frames, logged):
            assert (ours.header.frame_id, ours.child_frame_id) == (
                theirs.header.frame_id, theirs.child_frame_id)
            for part in ('translation', 'rotation'):
                a, b = getattr(ours.transform, part), getattr(theirs.transform, part)
                for axis in ('x', 'y', 'z') + (('w',) if part == 'rotation' else ()):
                    assert getattr(a, axis) == getattr(b, axis)


def test_the_node_publishes_tf_where_tf2_msgs_is_installed() -> None:
    import rclpy
    from rclpy.context import Context
    from pendimpact_ros.node.sim_node import SimNode

    context = Context()
    rclpy.init(context=context, domain_id=DOMAIN)
    try:
        node = SimNode(context=context)
        try:
            published = {name for name, _ in node.get_publisher_names_and_types_by_node(
                node.get_name(), node.get_namespace())}
            assert {'/joint_states', '/robot_description'} <= published
            if tf_message_type() is None:
                # Here: no /tf, and the rest as usual (the node warned once; see the docs).
                assert not node._tf.available
                assert not {'/tf', '/tf_static'} & published
                node._tf.publish(Samples(np.zeros((3, R.NS))), node.params)
            else:
                assert node._tf.available and {'/tf', '/tf_static'} <= published
        finally:
            node.destroy_node()
    finally:
        rclpy.try_shutdown(context=context)
