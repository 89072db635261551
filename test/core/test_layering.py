"""What each folder of the package may import, checked by importing it with the rest blocked."""

from __future__ import annotations

import dataclasses
from pathlib import Path
import re

from helpers.layering import BLOCKING_IMPORTER, import_with, modules, WATCHING_IMPORTER
import numpy as np
from pendimpact_ros.core import records
import pytest

# An import of the integrator's modules, in either spelling.
INTEGRATOR_IMPORT = r'core\.integrator\b|core import .*\bintegrator\b'


def test_core_imports_no_ros_rerun_mcap_or_rosbags() -> None:
    names = modules('core')
    assert 'pendimpact_ros.core.simulator' in names and len(names) >= 10
    result = import_with(BLOCKING_IMPORTER, ('rclpy', 'rerun', 'mcap', 'mcap_ros2', 'rosbags',
                                             'matplotlib', 'std_msgs', 'sensor_msgs',
                                             'builtin_interfaces'), names)
    assert result.returncode == 0, result.stderr


@pytest.mark.parametrize('folder', ['recording', 'viz', 'sinks'])
def test_readers_of_records_load_without_numba(folder: str) -> None:
    names = modules(folder)
    assert names
    result = import_with(WATCHING_IMPORTER, ('numba', 'rclpy'), names)
    assert result.returncode == 0, result.stderr


def test_the_node_pacing_and_commands_load_without_ros() -> None:
    # They live in node/ but are pure, so that they are tested without DDS (and can
    # run in a timing thread of the node's own).
    names = ['pendimpact_ros.node.pacing', 'pendimpact_ros.node.commands']
    result = import_with(BLOCKING_IMPORTER, ('rclpy', 'rcl_interfaces', 'std_msgs', 'std_srvs',
                                             'sensor_msgs', 'geometry_msgs', 'diagnostic_msgs',
                                             'builtin_interfaces', 'rosgraph_msgs'), names)
    assert result.returncode == 0, result.stderr


def test_the_checks_can_fail() -> None:
    # The checks above are worth something only if they catch an import.
    blocked = import_with(BLOCKING_IMPORTER, ('numpy',), ['pendimpact_ros.core.records'])
    assert blocked.returncode != 0 and 'numpy is blocked' in blocked.stderr
    watched = import_with(WATCHING_IMPORTER, ('numba',), ['pendimpact_ros.core.simulator'])
    assert watched.returncode != 0 and "loaded: ['numba']" in watched.stderr


def test_sample_fields_name_every_column_and_accessor() -> None:
    assert len(records.SAMPLE_FIELDS) == records.NS
    samples = records.Samples(np.arange(2.0 * records.NS).reshape(2, records.NS))
    for index, field in enumerate(records.SAMPLE_FIELDS):
        assert list(getattr(samples, field.name)) == [index, records.NS + index], field


def test_impact_fields_are_the_event_attributes_in_order() -> None:
    names = [f.name for f in dataclasses.fields(records.ImpactEvent)]
    assert names == [f.name for f in records.IMPACT_FIELDS]
    assert len(records.IMPACT_FIELDS) == records.NE
    assert records.ImpactEvent.FIELDS == tuple(
        (f.name, f.unit) for f in records.IMPACT_FIELDS[:records.MESSAGE_FIELDS])


def test_stamps_round_alike_for_one_time_and_many() -> None:
    t = np.arange(0, 1000) / 300.0
    assert [records.to_nanoseconds(v) for v in t] == list(records.to_nanoseconds_array(t))


def test_no_module_outside_core_indexes_the_kernel(repo_root: Path) -> None:
    # The buffer layout belongs to records; adapters reach the integrator's modules only
    # through the simulator.
    package = repo_root / 'pendimpact_ros'
    offenders = [str(p.relative_to(repo_root)) for p in package.rglob('*.py')
                 if 'core' not in p.parts and re.search(INTEGRATOR_IMPORT, p.read_text())]
    assert offenders == []
    # The pattern catches both spellings of an import of the integrator.
    assert re.search(INTEGRATOR_IMPORT, 'from pendimpact_ros.core.integrator import roots')
    assert re.search(INTEGRATOR_IMPORT, 'from pendimpact_ros.core import integrator')
