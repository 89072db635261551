"""
Optional compilation of the inner loop with numba.

The physics is written once, as plain scalar Python that numba can compile. When numba
is installed the functions are compiled on first use and cached on disk; without it (or
with ``NUMBA_DISABLE_JIT=1``, which numba itself honours) the same code runs as Python,
slowly but with identical results, which the tests check.

The compiled functions call each other across the modules of core/ (the integrator's
drivers call the root finder, the events, the model), and numba links each callee into
its caller's machine code. Its cache, though, is keyed on the source of the function's
own file only: edit a callee in one module and every caller in another would go on
loading the old code from the cache. So the cache entries of core/'s functions are
keyed on the text of every module of core/ as well: any edit there compiles them all
afresh (once: ten seconds or so), and nothing stale is ever loaded.

Where: NUMBA_CACHE_DIR if it is set, else numba's cache folder for the user
(``$XDG_CACHE_HOME/numba``, ``~/.cache/numba``), never the ``__pycache__`` beside the
modules, numba's first choice where it is writable. That folder goes whenever the install
is remade (tools/bootstrap remakes colcon's ``install/`` copy from the sources; a pip
reinstall does the same), and the first run after every setup would compile for ten
seconds. The user's folder keeps the entries of each installed copy apart (by its path),
however the program is started (``ros2 run``, a launch file, ``install/lib/...``).

A program that finds no cache entry (the first run after an install or an edit of
core/, or with a cache folder that is new to it) compiles for those ten seconds before
its first step, which would look like a hang: the first compilation in a process says
so on stderr, once (:data:`COMPILE_NOTICE`).
"""

from __future__ import annotations

import hashlib
import importlib
import os
from pathlib import Path
import sys
from typing import Any, Callable, cast, TypeVar

F = TypeVar('F', bound=Callable[..., Any])

_numba: Any
try:
    _numba = importlib.import_module('numba')
except ImportError:  # pragma: no cover - exercised only where numba is absent
    _numba = None

#: True when the kernels are compiled rather than interpreted.
COMPILED = _numba is not None and not _numba.config.DISABLE_JIT

# The folder whose modules hold the compiled code: core/.
_CORE = Path(__file__).resolve().parent


def source_fingerprint(root: Path = _CORE) -> str:
    """Return a hash of the text of every module under ``root`` (default: core/)."""
    digest = hashlib.sha256()
    for path in sorted(root.rglob('*.py')):
        digest.update(path.relative_to(root).as_posix().encode() + b'\0')
        digest.update(path.read_bytes() + b'\0')
    return digest.hexdigest()


class _CoreSourcesLocator:
    """
    Where numba caches a function of core/, with a key that covers all of core/.

    It wraps the locator numba would have chosen (the cache folder stays the same) and
    adds the fingerprint of core/'s sources to the source stamp that numba compares
    before it loads a cached entry.
    """

    fingerprint = ''
    alternatives: list[Any] = []

    def __init__(self, inner: Any) -> None:
        self._inner = inner
        # numba names the file in its warnings through this attribute.
        self._py_file = getattr(inner, '_py_file', '')

    def ensure_cache_path(self) -> None:
        self._inner.ensure_cache_path()

    def get_cache_path(self) -> str:
        return str(self._inner.get_cache_path())

    def get_source_stamp(self) -> Any:
        return (self._inner.get_source_stamp(), self.fingerprint)

    def get_disambiguator(self) -> str:
        return str(self._inner.get_disambiguator())

    @classmethod
    def from_function(cls, py_func: Any, py_file: str) -> _CoreSourcesLocator | None:
        if not os.path.abspath(py_file).startswith(str(_CORE) + os.sep):
            return None
        for alternative in cls.alternatives:
            # Not the package's own __pycache__: see the module's docstring.
            if alternative is not cls and 'InTree' not in alternative.__name__:
                inner = alternative.from_function(py_func, py_file)
                if inner is not None:
                    return cls(inner)
        return None


def _key_cache_on_core_sources() -> None:
    # numba picks a cache locator from a list on its cache implementation class (named
    # CacheImpl in recent releases, _CacheImpl in older ones). Where neither is found,
    # numba's own key stays, and an edit of core/ calls for `rm -rf $NUMBA_CACHE_DIR`.
    caching = importlib.import_module('numba.core.caching')
    impl = getattr(caching, 'CacheImpl', None) or getattr(caching, '_CacheImpl', None)
    locators = getattr(impl, '_locator_classes', None)
    if not isinstance(locators, list) or _CoreSourcesLocator in locators:
        return
    _CoreSourcesLocator.fingerprint = source_fingerprint()
    _CoreSourcesLocator.alternatives = locators
    locators.insert(0, _CoreSourcesLocator)


#: Printed on stderr when a process first compiles (rather than loads) a function.
COMPILE_NOTICE = ('pendimpact_ros: compiling the engine (once, about 10 s; later runs load '
                  "it from numba's cache)")


def _announce_compilation() -> None:
    events = importlib.import_module('numba.core.event')
    listener: Any = events.Listener

    class CompileNotice(listener):  # type: ignore[misc]
        """Prints COMPILE_NOTICE at the first compilation of the process."""

        said = False

        def on_start(self, event: Any) -> None:
            # numba sends this event only on a cache miss, just before it compiles.
            if not self.said:
                self.said = True
                print(COMPILE_NOTICE, file=sys.stderr, flush=True)

        def on_end(self, event: Any) -> None:
            pass

    events.register('numba:compile', CompileNotice())


if COMPILED:
    _key_cache_on_core_sources()
    _announce_compilation()


def njit(func: F) -> F:
    """Compile ``func`` in nopython mode with an on-disk cache, if numba is present."""
    if _numba is None:
        return func
    # error_model='numpy' lets a division by zero give inf/nan (which the integrator
    # checks for) instead of raising inside compiled code; fastmath stays off so that
    # results are reproducible and identical to the interpreted path.
    return cast(F, _numba.njit(cache=True, error_model='numpy')(func))
