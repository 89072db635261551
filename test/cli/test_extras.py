"""
A missing extra: every program says which one to install, in one line, before any work.

The programs run as installed, in an environment where the optional packages named are
made unimportable, as if the extra had not been installed: a ``sitecustomize`` module
on PYTHONPATH puts None in their place in sys.modules, which makes every import of them
fail (in the sinks' child processes too, which inherit the environment). The other way
round, each feature runs to the end with the optional packages of the other extras
blocked: a feature that came to need a package its extra does not name fails there.
"""

from __future__ import annotations

import importlib.metadata
import os
from pathlib import Path
import re
import subprocess
import sys

from helpers.files import write
from helpers.installed import installed, program
from pendimpact_ros.cli import extras
import pytest

BLOCKER = """
import os
import sys

for name in os.environ.get('PENDIMPACT_TEST_BLOCKED', '').split(','):
    if name:
        sys.modules[name] = None
"""
# The optional top-level packages, any of which a feature may not need.
OPTIONAL = ('rclpy', 'mcap', 'zstandard', 'rerun', 'mcap_ros2', 'matplotlib', 'scipy',
            'distributed', 'rosbags', 'foxglove')
SWEEP = """
duration: 5
steady_periods: 1
{extra}vary:
  absorber.restitution: [0.3, 0.6]
"""
# The one line: PROG: error: WHAT needs the 'EXTRA' extra, and MODULES cannot be
# imported here: ... pip install '.[EXTRA]' ...
MESSAGE = re.compile(r"^[\w-]+( \w+)?: error: .* needs the '(?P<extra>\w+)' extra, and "
                     r'(?P<missing>[\w, ]+) cannot be imported here: .*'
                     r"pip install '\.\[(?P=extra)\]'")


def run_blocked(tmp_path: Path, blocked: tuple[str, ...], name: str,
                *args: str) -> subprocess.CompletedProcess[str]:
    """Run the installed program ``name`` with the packages ``blocked`` unimportable."""
    site = tmp_path / 'blocker'
    site.mkdir(exist_ok=True)
    (site / 'sitecustomize.py').write_text(BLOCKER)
    path = os.pathsep.join(p for p in (str(site), os.environ.get('PYTHONPATH', '')) if p)
    env = dict(os.environ, PYTHONPATH=path, PENDIMPACT_TEST_BLOCKED=','.join(blocked),
               CI='1', ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    return subprocess.run([str(program(name)), *args], capture_output=True, text=True,
                          timeout=300, check=False, env=env, cwd=tmp_path)


def test_the_blocker_blocks(tmp_path: Path) -> None:
    # Without this, a test below could pass because nothing was blocked at all.
    site = tmp_path / 'blocker'
    site.mkdir()
    (site / 'sitecustomize.py').write_text(BLOCKER)
    env = dict(os.environ, PYTHONPATH=str(site), PENDIMPACT_TEST_BLOCKED='zstandard')
    done = subprocess.run([sys.executable, '-c', 'import zstandard'], capture_output=True,
                          text=True, env=env, check=False)
    assert done.returncode == 1 and 'ModuleNotFoundError' in done.stderr


# (blocked, program and arguments, extra named, file that must not appear)
CASES = [
    (('matplotlib',), ('sweep', 'plain.yaml', '--out', 'out'), 'plot', 'out'),
    (('zstandard',), ('sweep', 'logged.yaml', '--out', 'out', '--no-plots'), 'record', 'out'),
    (('zstandard',), ('simulate', '--record', 'run.mcap'), 'record', 'run.mcap'),
    (('rosbags',), ('simulate', '--record', 'run.mcap'), 'record', 'run.mcap'),
    (('rerun',), ('simulate', '--rerun', 'run.rrd'), 'viz', 'run.rrd'),
    (('mcap_ros2',), ('review', 'run.mcap', '--save', 'run.rrd'), 'viz', 'run.rrd'),
    (('mcap',), ('mcap-recover', 'run.mcap', 'fixed.mcap'), 'record', 'fixed.mcap'),
    (('rclpy',), ('sim',), 'ros', None),
    (('zstandard',), ('sim', '--ros-args', '-p', 'record.path:=run.mcap'), 'record',
     'run.mcap'),
    (('foxglove',), ('sim', '--ros-args', '-p', 'foxglove.mode:=serve'), 'foxglove', None),
    (('scipy',), ('analyze', 'orbit'), 'analysis', None),
    (('scipy',), ('optimize', 'DESIGN', '--out', 'out'), 'optimize', 'out'),
]


@pytest.mark.parametrize('blocked, command, extra, output', CASES,
                         ids=[f'{c[1][0]}-{c[0][0]}' for c in CASES])
def test_a_missing_extra_is_one_line_and_exit_2(
        tmp_path: Path, blocked: tuple[str, ...], command: tuple[str, ...], extra: str,
        output: str | None) -> None:
    write(tmp_path, SWEEP.format(extra=''), 'plain.yaml')
    write(tmp_path, SWEEP.format(extra='record: true\n'), 'logged.yaml')
    design = installed('share', 'pendimpact_ros', 'config', 'designs',
                       'paper_single_speed_limit.yaml')
    command = tuple(str(design) if arg == 'DESIGN' else arg for arg in command)
    if command[0] in ('review', 'mcap-recover'):
        (tmp_path / 'run.mcap').write_bytes(b'')     # a log to read
    done = run_blocked(tmp_path, blocked, *command)
    assert done.returncode == 2, done.stderr
    lines = done.stderr.splitlines()
    # The node logs its start before it opens its sinks; the error is the last line.
    assert len(lines) == 1 or command[0] == 'sim', done.stderr
    found = MESSAGE.match(lines[-1])
    assert found, lines[-1]
    assert found['extra'] == extra and blocked[0] in found['missing'].split(', ')
    assert 'Traceback' not in done.stderr
    if output is not None:
        assert not (tmp_path / output).exists()


def test_each_feature_runs_with_only_its_extras(tmp_path: Path) -> None:
    def blocked_but(*extra_names: str) -> tuple[str, ...]:
        allowed = {m for e in extra_names for m in extras.EXTRAS[e]}
        return tuple(m for m in OPTIONAL if m not in allowed)

    log = tmp_path / 'run.mcap'
    runs = [
        (blocked_but('record'), ('simulate', '--duration', '5', '--record', str(log))),
        (blocked_but('viz'), ('simulate', '--duration', '5', '--rerun', 'run.rrd')),
        (blocked_but('viz'), ('review', str(log), '--save', 'review.rrd')),
        (blocked_but('record'), ('mcap-recover', str(log), 'fixed.mcap')),
        (blocked_but('plot'), ('sweep', str(write(tmp_path, SWEEP.format(extra=''))),
                               '--out', 'out', '--jobs', '1')),
    ]
    for blocked, command in runs:
        assert 'matplotlib' in blocked or 'rerun' in blocked
        done = run_blocked(tmp_path, blocked, *command)
        assert done.returncode == 0, f'{command} with {blocked} blocked: {done.stderr}'
    assert (tmp_path / 'review.rrd').exists() and (tmp_path / 'out' / 'a_max.png').exists()


def _distributions_of(extra: str) -> set[str]:
    """Return the distributions setup.py's ``extra`` installs, with their dependencies."""
    requirement = re.compile(r'^\s*([A-Za-z0-9][A-Za-z0-9._-]*)')

    def key(name: str) -> str:
        return re.sub(r'[-_.]+', '-', name).lower()

    meta = importlib.metadata.distribution('pendimpact_ros')
    todo = [requirement.match(r)[1] for r in meta.requires or ()
            if re.search(rf'extra == "{extra}"', r)]
    assert todo, f'setup.py has no extra {extra!r}'
    seen: set[str] = set()
    while todo:
        name = key(todo.pop())
        if name in seen:
            continue
        seen.add(name)
        try:
            todo.extend(requirement.match(r)[1] for r in
                        importlib.metadata.requires(name) or ())
        except importlib.metadata.PackageNotFoundError:
            pass
    return seen


@pytest.mark.parametrize('extra', sorted(extras.EXTRAS))
def test_each_module_named_comes_with_its_extra(extra: str) -> None:
    # The table in cli/extras.py against setup.py's extras (their installed metadata).
    assert installed('lib')
    brought = _distributions_of(extra)
    providers = importlib.metadata.packages_distributions()
    for module in extras.EXTRAS[extra]:
        names = {re.sub(r'[-_.]+', '-', d).lower() for d in providers.get(module, ())}
        assert names & brought, f'{module} ({names}) does not come with the {extra!r} extra'
