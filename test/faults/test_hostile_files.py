"""
Malformed and hostile files: every reader refuses each in one line, fast, and ROS agrees.

The corpus is made here, in tmp_path: files that are not YAML, that ROS 2's parameter
parser refuses, and that would take the machine (an alias bomb, a 2 MB list, a 10 MB
string, a sweep of 10^8 runs). Each is given to every reader of the package in process,
to ROS's own parser (rclpy.init in a private context), and, one file per class, to the
installed ``sim``, ``simulate`` and ``sweep``.
"""

from __future__ import annotations

import concurrent.futures
import dataclasses
import os
from pathlib import Path
import signal
import subprocess
import sys
import threading
import time
from typing import Callable

from helpers.installed import program
from pendimpact_ros.core import param_files, yaml_files
from pendimpact_ros.core.errors import ConfigError
from pendimpact_ros.core.params import load
from pendimpact_ros.sweep.schema import load_sweep
import pytest
import rclpy
from rclpy.context import Context

pytestmark = pytest.mark.faults

#: What a reader may take for a refusal, on a machine shared with other work [s].
READ_LIMIT = 1.0
#: What an installed program may take to start and refuse a file [s]: it starts Python,
#: numpy and (sim) rclpy first. The programs used to take 20 to 35 s on these files.
PROGRAM_LIMIT = 20.0
#: Largest resident memory a refusing program may reach [bytes]; one took 2.6 GB. `sim`
#: alone (rclpy, the DDS libraries, numpy) takes 100 to 700 MB to start, by load.
PROGRAM_MEMORY = 1.2e9
#: Address space a program is given, so that a regression cannot take the machine [bytes].
ADDRESS_SPACE = 4 * 1024 ** 3
#: Longest error message, beyond the file's name [characters].
MESSAGE_CHARS = 320

PARAMS = 'pendimpact_sim:\n  ros__parameters:\n    absorber:\n      type: single\n'
SWEEP = 'duration: 10\nvary:\n  absorber.restitution: [0.5, 0.6]\n'

# 400 bytes that stand for 9^9 strings, in a list a parameter's check looks at: the
# check's message used to spell it all out (2.6 GB in 35 s).
BOMB = 'initial:\n  state: [&l0 [lol, lol, lol, lol, lol, lol, lol, lol, lol], ' + ', '.join(
    f'&l{i} [' + ', '.join([f'*l{i - 1}'] * 9) + ']' for i in range(1, 9)) + ']\n'


@dataclasses.dataclass(frozen=True)
class Bad:
    """
    One malformed file.

    ``entries`` are mapping entries put under ``ros__parameters`` of a parameter file and
    under ``set:`` of a sweep file; ``document`` is the whole file (for ``flavour``s
    'params' or 'sweep' only, or both if ``flavour`` is 'any').
    """

    name: str
    words: str                       # what the message says, in part
    entries: bytes | None = None
    document: bytes | None = None
    flavour: str = 'any'             # 'any', 'params' (ROS's rules) or 'sweep'
    ros_parser_accepts: bool = False  # a value ROS reads, that a parameter check refuses
    params_words: str | None = None  # what the message says for a parameter file

    def says(self, flavour: str) -> str:
        return self.params_words if flavour == 'params' and self.params_words else self.words

    def make(self, folder: Path, flavour: str) -> Path:
        path = folder / f'{self.name}.{flavour}.yaml'
        if self.name == 'folder':
            path.mkdir()
        elif self.name != 'missing':
            path.write_bytes(self.text(flavour))
        return path

    def text(self, flavour: str) -> bytes:
        if self.document is not None:
            return self.document
        assert self.entries is not None
        indent, head = (b'    ', PARAMS) if flavour == 'params' else (b'  ', SWEEP + 'set:\n')
        lines = self.entries.split(b'\n')
        return head.encode() + b'\n'.join(indent + line if line else line for line in lines)


NO_ALIASES = 'aliases are not supported in a parameter file'


def _b(text: str) -> bytes:
    return text.encode('utf-8')


CORPUS = (
    # Not YAML, or YAML that no reader here takes.
    Bad('unclosed_flow', 'not valid YAML', _b('absorber: {type: single\n')),
    Bad('unclosed_quote', 'not valid YAML', _b("a: 'abc\n")),
    Bad('bad_indent', 'not valid YAML', _b('a:\n  b: 1\n c: 2\n')),
    Bad('tab_indent', 'not valid YAML', _b('a:\n\tb: 1\n')),
    Bad('colon_in_value', 'not valid YAML', _b('a: b: c\n')),
    Bad('nul_byte', 'control characters', _b('a: b\x00c\n')),
    Bad('control_character', 'control characters', _b('a: b\x07c\n')),
    Bad('not_utf8', 'UTF-8', b'a: caf\xe9\n'),
    Bad('merge_key', 'ROS 2 refuses them', _b('a: &x {b: 1}\nc:\n  <<: *x\n')),
    Bad('list_as_key', 'a key must be a plain name', _b('? [a, b]\n: 1\n')),
    Bad('mapping_as_key', 'a key must be a plain name', _b('? {a: 1}\n: 1\n')),
    Bad('deep_flow_nesting', 'nest', _b('a: ' + '[' * 5000 + ']' * 5000 + '\n')),
    Bad('deep_block_nesting', 'nested more than', _b(''.join(
        '  ' * i + f'k{i}:\n' for i in range(60)) + '  ' * 60 + 'v: 1\n')),
    Bad('key_twice', 'given twice', _b('a: 1\na: 2\n')),
    Bad('python_tag', 'constructor for the tag', _b('a: !!python/object/apply:os.system [x]\n')),
    Bad('unknown_tag', 'constructor for the tag', _b('a: !secret x\n')),
    Bad('integer_of_5000_digits', 'too many digits', _b('a: 1' + '0' * 5000 + '\n')),
    Bad('two_documents', 'single document', document=_b(PARAMS + '---\n' + PARAMS)),
    Bad('list_at_the_top', 'expected',
        document=_b('- pendimpact_sim:\n    ros__parameters: {}\n')),
    Bad('folder', 'cannot read'),
    Bad('missing', 'cannot read'),
    # Files that would take the machine.
    Bad('alias_bomb', 'limits', _b(BOMB), params_words=NO_ALIASES),
    Bad('alias_in_its_anchor', 'own anchor', _b('a: &a [*a]\n'), params_words=NO_ALIASES),
    Bad('alias_string_bomb', 'limits', _b('a: &a ' + 'x' * 100_000 + '\nb: [' + ', '.join(
        ['*a'] * 20) + ']\n'), params_words=NO_ALIASES),
    Bad('list_of_20000', 'list of more than', _b('a: [' + ', '.join(['0'] * 20_000) + ']\n')),
    Bad('25000_keys', 'more than', _b(''.join(f'k{i}: 0\n' for i in range(25_000)))),
    Bad('list_of_2_MB', 'larger than', _b('a: [' + '0, ' * 700_000 + '0]\n')),
    Bad('string_of_10_MB', 'larger than', _b('a: ' + 'x' * 10_000_000 + '\n')),
    # ROS 2's rules for parameter files (parameter files only).
    Bad('empty_file', 'empty', document=b'', flavour='params'),
    Bad('comments_only', 'empty', document=b'# nothing here\n', flavour='params'),
    Bad('scalar_at_the_top', 'expected', document=b'hello\n', flavour='params'),
    Bad('no_ros_parameters', 'ros__parameters',
        document=_b('pendimpact_sim:\n  absorber: {type: single}\n'), flavour='params'),
    Bad('ros_parameters_empty', 'ros__parameters',
        document=_b('pendimpact_sim:\n  ros__parameters:\n'), flavour='params'),
    Bad('ros_parameters_a_list', 'ros__parameters',
        document=_b('pendimpact_sim:\n  ros__parameters: [1, 2]\n'), flavour='params'),
    Bad('no_value', 'has no value', _b('record:\n  path:\n'), flavour='params'),
    Bad('empty_name', 'name is empty', _b("'': 1\n"), flavour='params'),
    Bad('mixed_list', 'mixes integer and double', _b('initial:\n  state: [0, 0, 0.1, 0]\n'),
        flavour='params'),
    Bad('list_of_lists', 'plain values only', _b('initial:\n  state: [[0, 1], [0, 1]]\n'),
        flavour='params'),
    Bad('use_sim_time_a_number', 'use_sim_time', _b('use_sim_time: 1\n'), flavour='params'),
    Bad('rerun_mode_off_unquoted', 'quote the word', _b('rerun:\n  mode: off\n'),
        flavour='params', ros_parser_accepts=True),
    # A sweep's sizes (sweep files only).
    Bad('range_of_10_8', 'beyond the limit', flavour='sweep', document=_b(
        'vary:\n  excitation.frequency: {start: 0.5, stop: 2.5, num: 100000000}\n')),
    Bad('10_6_runs', 'more than 100,000 runs', flavour='sweep', document=_b(
        'vary:\n  excitation.frequency: {start: 0.5, stop: 2.5, num: 1000}\n'
        '  absorber.restitution: {start: 0.1, stop: 0.9, num: 1000}\n')),
)

#: The corpus of each flavour of file.
PARAMS_FILES = [bad for bad in CORPUS if bad.flavour in ('any', 'params')]
SWEEP_FILES = [bad for bad in CORPUS if bad.flavour in ('any', 'sweep')]
#: Files under the limits, for ROS's parser (which took over 20 s on a list of 200,000).
UNDER_LIMITS = [bad for bad in PARAMS_FILES if bad.words not in (
    'limits', 'list of more than', 'more than', 'larger than', 'own anchor')]


def assert_one_line(message: str, path: Path, words: str) -> None:
    """Check a refusal: one line, naming the file, saying why, quoting little."""
    assert '\n' not in message and '\r' not in message, message
    assert message.startswith(f'{path}: '), message
    assert words in message, message
    assert len(message) <= len(str(path)) + MESSAGE_CHARS, message[:500]


def timed(read: Callable[[], object]) -> tuple[str, float]:
    """Call ``read``, which must raise ConfigError; return the message and the time taken."""
    start = time.perf_counter()
    with pytest.raises(ConfigError) as caught:
        read()
    return str(caught.value), time.perf_counter() - start


@pytest.mark.parametrize('bad', PARAMS_FILES, ids=lambda b: b.name)
def test_every_parameter_file_reader_refuses_it_in_one_line_fast(
        bad: Bad, tmp_path: Path) -> None:
    path = bad.make(tmp_path, 'params')
    readers: dict[str, Callable[[], object]] = {'simulate': lambda: load(path)}
    if not bad.ros_parser_accepts:
        readers['sim'] = lambda: param_files.check_param_files(
            ['sim', '--ros-args', '--params-file', str(path)])
        readers['any'] = lambda: param_files.read_sections(path)
    for reader, read in readers.items():
        message, seconds = timed(read)
        assert_one_line(message, path, bad.says('params'))
        assert seconds < READ_LIMIT, f'{reader}: {seconds:.2f} s'
    # A sweep's base file is read as a parameter file, and says so.
    sweep = tmp_path / 'base.sweep.yaml'
    sweep.write_text(f'base: {path.name}\n' + SWEEP, encoding='utf-8')
    message, seconds = timed(lambda: load_sweep(sweep))
    words = 'no parameter file' if bad.name in ('folder', 'missing') else bad.says('params')
    assert '\n' not in message and words in message and seconds < READ_LIMIT, message


@pytest.mark.parametrize('bad', SWEEP_FILES, ids=lambda b: b.name)
def test_the_sweep_file_reader_refuses_it_in_one_line_fast(bad: Bad, tmp_path: Path) -> None:
    path = bad.make(tmp_path, 'sweep')
    message, seconds = timed(lambda: load_sweep(path))
    assert_one_line(message, path, bad.says('sweep'))
    assert seconds < READ_LIMIT, f'{seconds:.2f} s'


def test_the_limits_are_where_the_docs_say(tmp_path: Path) -> None:
    # Right at each limit a document is read; one past it, it is refused.
    def zeros(n: int) -> str:
        return ', '.join(['0'] * n)

    def nested(depth: int) -> str:
        # The top mapping is one level, the key another; then depth - 1 lists.
        return 'a: ' + '[' * (depth - 1) + ']' * (depth - 1) + '\n'

    def aliased(nodes: int) -> str:
        # 4 nodes (top mapping, 2 keys, the list b) and 100 per alias of a, a included.
        return f'a: &a [{zeros(99)}]\nb: [' + ', '.join(['*a'] * ((nodes - 4) // 100 - 1)) + ']\n'

    limits = yaml_files.MAX_LIST_LENGTH, yaml_files.MAX_DEPTH, yaml_files.MAX_NODES
    for at, past in ((f'a: [{zeros(limits[0])}]', f'a: [{zeros(limits[0] + 1)}]'),
                     (nested(limits[1]), nested(limits[1] + 1)),
                     (aliased(limits[2]), aliased(limits[2] + 100))):
        yaml_files.parse(at)
        with pytest.raises(ConfigError, match='beyond the limits'):
            yaml_files.parse(past)
    big = tmp_path / 'big.yaml'
    big.write_bytes(b'# ' + b'x' * (yaml_files.MAX_FILE_BYTES - 3) + b'\n')
    assert yaml_files.read(big, 'sweep file') is None
    big.write_bytes(b'# ' + b'x' * (yaml_files.MAX_FILE_BYTES - 2) + b'\n')
    with pytest.raises(ConfigError, match='larger than 1,000,000 bytes'):
        yaml_files.read(big, 'sweep file')


def ros_refuses(path: Path) -> bool:
    """Return whether ROS 2's own parameter parser (in rclpy.init) refuses the file."""
    context = Context()
    try:
        rclpy.init(args=['x', '--ros-args', '--params-file', str(path)], context=context)
    except Exception:  # rclpy's RCLError, which it does not export
        return True
    rclpy.shutdown(context=context)
    return False


def test_every_file_ros_refuses_is_refused_before_ros_sees_it(tmp_path: Path) -> None:
    refused_by_ros = set()
    for bad in UNDER_LIMITS:
        path = bad.make(tmp_path, 'params')
        if ros_refuses(path):
            refused_by_ros.add(bad.name)
            with pytest.raises(ConfigError):
                param_files.check_param_files(['--ros-args', '--params-file', str(path)])
    # The classes of issue 9 that ROS itself refuses (two documents and deep nesting it
    # takes, in its own way; the programs here refuse them all the same).
    assert {'unclosed_flow', 'bad_indent', 'tab_indent', 'nul_byte', 'not_utf8',
            'merge_key', 'list_as_key', 'folder', 'missing', 'list_at_the_top',
            'no_ros_parameters', 'ros_parameters_empty', 'no_value', 'empty_name',
            'mixed_list', 'list_of_lists'} <= refused_by_ros
    assert 'rerun_mode_off_unquoted' not in refused_by_ros


#: One file per class for the installed programs (each run costs a second of start-up).
PROGRAM_CLASSES = ('unclosed_flow', 'list_at_the_top', 'two_documents', 'nul_byte',
                   'merge_key', 'folder', 'not_utf8', 'list_as_key', 'deep_flow_nesting',
                   'alias_bomb', 'list_of_2_MB', 'string_of_10_MB', 'missing')
PROGRAM_PARAMS_ONLY = ('empty_file', 'mixed_list', 'rerun_mode_off_unquoted')
PROGRAM_SWEEP_ONLY = ('range_of_10_8',)


# Forks and execs the command, writes the command's own peak resident memory [KiB] to
# the file argv[1], and ends as the command did. A process started straight from this
# one would not do: Linux counts in its peak the peak of the process it was spawned
# from (vfork, then exec), so every program "took" the memory of pytest at its largest.
PEAK_REPORTER = """
import os, signal, sys
pid = os.fork()
if pid == 0:
    os.execvp(sys.argv[2], sys.argv[2:])
_, status, usage = os.wait4(pid, 0)
with open(sys.argv[1], 'w') as out:
    out.write(str(usage.ru_maxrss))
if os.WIFSIGNALED(status):
    signal.signal(os.WTERMSIG(status), signal.SIG_DFL)
    os.kill(os.getpid(), os.WTERMSIG(status))
sys.exit(os.waitstatus_to_exitcode(status))
"""


def run(command: list[str], stderr: Path) -> tuple[int, list[str], float, int]:
    """Run ``command``; return its exit code, stderr lines, wall time and peak memory."""
    peak = stderr.with_suffix('.peak')
    with open(stderr, 'wb') as err:
        start = time.monotonic()
        # Within an address space of its own, should a file still take memory.
        limited = ['/bin/sh', '-c', f'ulimit -v {ADDRESS_SPACE // 1024} && exec "$@"', 'sh',
                   sys.executable, '-c', PEAK_REPORTER, str(peak)]
        process = subprocess.Popen(limited + command, stdin=subprocess.DEVNULL,
                                   stdout=subprocess.DEVNULL, stderr=err,
                                   start_new_session=True)
        watchdog = threading.Timer(PROGRAM_LIMIT * 2,
                                   lambda: os.killpg(process.pid, signal.SIGKILL))
        watchdog.start()
        try:
            process.wait()
        finally:
            watchdog.cancel()
        seconds = time.monotonic() - start
    lines = stderr.read_text(encoding='utf-8', errors='replace').splitlines()
    # Killed by the watchdog, it reported nothing: counted as too much.
    memory = int(peak.read_text()) * 1024 if peak.exists() else int(2 * PROGRAM_MEMORY)
    return process.returncode, lines, seconds, memory


def test_the_installed_programs_end_in_one_line_and_exit_code_2(tmp_path: Path) -> None:
    by_name = {bad.name: bad for bad in CORPUS}
    out = tmp_path / 'out'
    jobs: list[tuple[str, str, list[str]]] = []    # (file, what the message says, command)
    for name in PROGRAM_CLASSES + PROGRAM_PARAMS_ONLY:
        path, words = by_name[name].make(tmp_path, 'params'), by_name[name].says('params')
        jobs.append((path.name, words, [str(program('sim')), '--ros-args', '--params-file',
                                        str(path)]))
        jobs.append((path.name, words, [str(program('simulate')), str(path), '--duration',
                                        '1']))
    for name in PROGRAM_CLASSES + PROGRAM_SWEEP_ONLY:
        path, words = by_name[name].make(tmp_path, 'sweep'), by_name[name].says('sweep')
        jobs.append((path.name, words, [str(program('sweep')), str(path), '--out', str(out)]))
    logs = tmp_path / 'stderr'
    logs.mkdir()
    with concurrent.futures.ThreadPoolExecutor(max_workers=3) as pool:
        results = list(pool.map(lambda i: run(jobs[i][2], logs / f'{i}.txt'), range(len(jobs))))
    failures = []
    for (name, words, command), (code, lines, seconds, memory) in zip(jobs, results):
        prog = Path(command[0]).name
        if not (code == 2 and len(lines) == 1 and lines[0].startswith(f'{prog}: error: ')
                and words in lines[0] and len(lines[0]) < 600 and seconds < PROGRAM_LIMIT
                and memory < PROGRAM_MEMORY):
            failures.append(f'{prog} on {name}: exit {code}, {len(lines)} lines, '
                            f'{seconds:.1f} s, {memory / 1e6:.0f} MB: {lines[:3]}')
    assert not failures, '\n'.join(failures)
    assert not out.exists()
