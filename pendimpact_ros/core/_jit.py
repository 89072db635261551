"""
Optional compilation of the inner loop with numba.

The physics is written once, as plain scalar Python that numba can compile. When numba
is installed the functions are compiled on first use and cached on disk; without it (or
with ``NUMBA_DISABLE_JIT=1``, which numba itself honours) the same code runs as Python,
slowly but with identical results, which the tests check.
"""

from __future__ import annotations

import importlib
from typing import Any, Callable, cast, TypeVar

F = TypeVar('F', bound=Callable[..., Any])

_numba: Any
try:
    _numba = importlib.import_module('numba')
except ImportError:  # pragma: no cover - exercised only where numba is absent
    _numba = None

#: True when the kernels are compiled rather than interpreted.
COMPILED = _numba is not None and not _numba.config.DISABLE_JIT


def njit(func: F) -> F:
    """Compile ``func`` in nopython mode with an on-disk cache, if numba is present."""
    if _numba is None:
        return func
    # error_model='numpy' lets a division by zero give inf/nan (which the integrator
    # checks for) instead of raising inside compiled code; fastmath stays off so that
    # results are reproducible and identical to the interpreted path.
    return cast(F, _numba.njit(cache=True, error_model='numpy')(func))
