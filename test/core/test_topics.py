"""The table of the node's topics: names, types and QoS as data, without ROS."""

from __future__ import annotations

import re

from pendimpact_ros.core.topics import resolve, TOPICS
import pytest


@pytest.mark.parametrize('name, namespace, absolute', [
    ('joint_states', '', '/joint_states'),
    ('joint_states', '/rig1', '/rig1/joint_states'),
    ('main_mass/accel', 'rig1/', '/rig1/main_mass/accel'),
    ('main_mass/accel', '/a/b', '/a/b/main_mass/accel'),
    ('/clock', '/rig1', '/clock'),
    ('~/reset/_service_event', '/rig1', '/rig1/pendimpact_sim/reset/_service_event'),
    ('~/step', '', '/pendimpact_sim/step'),
])
def test_relative_names_resolve_in_the_namespace(name: str, namespace: str,
                                                 absolute: str) -> None:
    assert resolve(name, namespace) == absolute


def test_every_topic_names_a_full_type_and_a_positive_depth() -> None:
    for name, topic in TOPICS.items():
        # A message, or the event of a service (rosidl's pkg/srv/Name_Event).
        assert re.fullmatch(r'[a-z0-9_]+/msg/[A-Z][A-Za-z0-9]*', topic.typename) or (
            name.endswith('/_service_event')
            and re.fullmatch(r'[a-z0-9_]+/srv/[A-Z][A-Za-z0-9]*_Event', topic.typename)), name
        assert topic.depth >= 1, name


def test_only_the_logs_own_topics_are_not_the_nodes() -> None:
    # /tf and /tf_static are the node's too (where tf2_msgs is installed: node/tf_publisher.py).
    assert {name for name, topic in TOPICS.items() if not topic.node} == {'replay/advance_times'}
    assert TOPICS['/tf_static'].latched and not TOPICS['/tf'].latched
    # What is sent once is latched, with nothing to keep but the last.
    for name, topic in TOPICS.items():
        if topic.latched:
            assert topic.depth == 1, name
