"""
The compiled code's disk cache: loaded when nothing changed, renewed when a module did.

numba keys a cached function on the source of its own file only; the integrator's
functions call each other across modules, so core/_jit.py keys them on all of core/.
The check runs a copy of _jit.py in a throwaway package, whose caller and callee live
in two modules, each run in a fresh process as a program start would.
"""

from __future__ import annotations

import os
from pathlib import Path
import shutil
import subprocess
import sys

from pendimpact_ros.core import _jit
import pytest

CALLEE = """
from pendimpact_ros.core._jit import njit


@njit
def shifted(x):
    return x + {shift}
"""
CALLER = """
from pendimpact_ros.core._jit import njit
from pendimpact_ros.core.callee import shifted


@njit
def doubled(x):
    return 2.0 * shifted(x)
"""
# Prints the caller's result and how many of its signatures came from the cache.
RUN = """
from pendimpact_ros.core.caller import doubled
print(doubled(1.0), sum(doubled.stats.cache_hits.values()))
"""


def _package(tmp_path: Path) -> tuple[Path, dict[str, str]]:
    """Write a package whose core/ has _jit and a caller of a callee in another module."""
    core = tmp_path / 'src' / 'pendimpact_ros' / 'core'
    core.mkdir(parents=True)
    (core.parent / '__init__.py').write_text('')
    (core / '__init__.py').write_text('')
    shutil.copy(_jit.__file__, core / '_jit.py')
    (core / 'callee.py').write_text(CALLEE.format(shift=1.0))
    (core / 'caller.py').write_text(CALLER)
    return core, dict(os.environ, PYTHONPATH=str(tmp_path / 'src'),
                      NUMBA_CACHE_DIR=str(tmp_path / 'cache'))


@pytest.mark.skipif(not _jit.COMPILED, reason='numba is not installed or is disabled')
def test_an_edit_of_a_callee_recompiles_its_caller_in_another_module(tmp_path: Path) -> None:
    core, env = _package(tmp_path)

    def run() -> tuple[float, int]:
        done = subprocess.run([sys.executable, '-P', '-c', RUN], env=env, capture_output=True,
                              text=True, check=True, timeout=300)
        value, hits = done.stdout.split()
        return float(value), int(hits)

    assert run() == (4.0, 0)        # compiled, and written to the cache
    assert run() == (4.0, 1)        # loaded from the cache
    (core / 'callee.py').write_text(CALLEE.format(shift=100.0))
    assert run() == (202.0, 0)      # the caller compiled again, with the new callee
    assert run() == (202.0, 1)


def test_the_fingerprint_changes_with_any_module_of_core(tmp_path: Path) -> None:
    copy = tmp_path / 'core'
    shutil.copytree(Path(_jit.__file__).parent, copy,
                    ignore=shutil.ignore_patterns('__pycache__'))
    before = _jit.source_fingerprint(copy)
    assert before == _jit.source_fingerprint(Path(_jit.__file__).parent)
    for module in ('model.py', 'integrator/roots.py'):
        path = copy / module
        path.write_text(path.read_text() + '\n')
        after = _jit.source_fingerprint(copy)
        assert after != before, module
        before = after


@pytest.mark.skipif(not _jit.COMPILED, reason='numba is not installed or is disabled')
def test_a_compilation_says_so_once_and_a_cache_hit_says_nothing(tmp_path: Path) -> None:
    core, env = _package(tmp_path)

    def stderr() -> list[str]:
        done = subprocess.run([sys.executable, '-P', '-c', RUN], env=env, capture_output=True,
                              text=True, check=True, timeout=300)
        return done.stderr.splitlines()

    # Two functions compiled (the caller and its callee), one line.
    assert stderr() == [_jit.COMPILE_NOTICE]
    assert stderr() == []


@pytest.mark.skipif(not _jit.COMPILED, reason='numba is not installed or is disabled')
def test_without_numba_cache_dir_the_cache_outlives_a_remade_install(tmp_path: Path) -> None:
    # tools/bootstrap remakes the installed package at every build (and a pip reinstall
    # does the same): a cache in its __pycache__ would go with it.
    source = tmp_path / 'sources'
    source.mkdir()
    shutil.copy(_jit.__file__, source / '_jit.py')
    (source / 'callee.py').write_text(CALLEE.format(shift=1.0))
    (source / 'caller.py').write_text(CALLER)
    core = tmp_path / 'src' / 'pendimpact_ros' / 'core'

    def install() -> None:
        shutil.rmtree(tmp_path / 'src', ignore_errors=True)
        shutil.copytree(source, core)
        (core.parent / '__init__.py').write_text('')
        (core / '__init__.py').write_text('')

    env = {k: v for k, v in os.environ.items() if k != 'NUMBA_CACHE_DIR'}
    env.update(PYTHONPATH=str(tmp_path / 'src'), XDG_CACHE_HOME=str(tmp_path / 'user'))

    def run() -> tuple[float, int]:
        done = subprocess.run([sys.executable, '-P', '-c', RUN], env=env, capture_output=True,
                              text=True, check=True, timeout=300)
        value, hits = done.stdout.split()
        return float(value), int(hits)

    install()
    assert run() == (4.0, 0)
    assert not list(core.rglob('*.nbi'))                # not beside the modules
    assert list((tmp_path / 'user' / 'numba').rglob('*.nbi'))
    install()
    assert run() == (4.0, 1)                            # loaded after the remake
