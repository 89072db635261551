"""
What each optional feature needs installed, checked before any work is done.

The core needs numpy, numba and PyYAML; everything else comes with an extra of setup.py
(``pip install '.[record]'``). The modules behind a feature are imported only when it
is used, often late (the recorder imports zstandard when it opens its file, a sweep
imports matplotlib after its last run, the node's view imports rerun in a child
process), so a missing one would surface as a traceback after the work, or as every
row of a sweep failing. Each entry point therefore asks here first, for the features
its arguments ask for, and a missing module ends it with one line naming the extra to
install (a :class:`MissingExtraError`, a ConfigError: exit code 2, nothing ran).

The check looks the modules up without importing them (``importlib.util.find_spec``),
so it costs microseconds and imports nothing a forked worker would inherit.
"""

from __future__ import annotations

import importlib.util
from typing import Sequence

from pendimpact_ros.core.errors import ConfigError

#: The modules each extra of setup.py brings, as the programs import them.
#: test/cli/test_extras.py checks that each is installed by its extra's distributions.
EXTRAS: dict[str, tuple[str, ...]] = {
    'ros': ('rclpy', 'rcl_interfaces', 'builtin_interfaces', 'std_msgs', 'sensor_msgs',
            'geometry_msgs', 'std_srvs', 'diagnostic_msgs', 'rosgraph_msgs'),
    'record': ('mcap', 'zstandard', 'rosbags'),
    'viz': ('rerun', 'mcap', 'zstandard', 'mcap_ros2'),
    'plot': ('matplotlib',),
    'analysis': ('scipy', 'matplotlib'),
    'dask': ('distributed',),
    'optimize': ('scipy',),
    'foxglove': ('foxglove', 'rosbags'),
}


#: What the plots are called in a refusal (they can be left out).
PLOTS = 'drawing the plots (--no-plots goes without)'


class MissingExtraError(ConfigError):
    """A feature was asked for whose extra is not installed."""


def missing(modules: Sequence[str]) -> list[str]:
    """Return those of ``modules`` (top-level names) that cannot be imported here."""
    return [name for name in modules if _find(name) is None]


def require(what: str, extra: str, modules: Sequence[str] | None = None) -> None:
    """
    Refuse ``what`` unless the modules of ``extra`` (or the given ones of it) import.

    Raises
    ------
    MissingExtraError
        Naming ``what``, the extra, the modules missing and the command that installs
        them.

    """
    absent = missing(EXTRAS[extra] if modules is None else modules)
    if not absent:
        return
    how = f"pip install '.[{extra}]' in the source tree"
    if extra == 'ros':
        how = f'source a ROS 2 Jazzy install (/opt/ros/jazzy/setup.bash), or {how}'
    raise MissingExtraError(f'{what} needs the {extra!r} extra, and '
                            f'{", ".join(absent)} cannot be imported here: {how}')


def require_output(kind: str, what: str) -> None:
    """
    Refuse ``what`` unless the writer of ``kind`` can run.

    ``kind`` is ``'record'`` (the MCAP log: the ``record`` extra) or ``'rerun'`` (the
    Rerun view: rerun-sdk, from the ``viz`` extra).
    """
    if kind == 'record':
        require(what, 'record')
    elif kind == 'rerun':
        require(what, 'viz', ('rerun',))
    else:
        raise ValueError(f'unknown output kind {kind!r}')


def require_for_sweep(outputs: Sequence[str], *, plots: bool, live: bool,
                      dask: bool) -> None:
    """Refuse a sweep whose per-run ``outputs``, plots or backend lack their extra."""
    for kind in outputs:
        require_output(kind, f"a sweep file's {kind}:")
    if live:
        require('--live', 'ros')
    if dask:
        require('--executor dask', 'dask')
    if plots:
        require(PLOTS, 'plot')


def _find(name: str) -> object:
    try:
        return importlib.util.find_spec(name)
    except (ImportError, ValueError):
        # A parent that fails to import, or a module whose spec is gone: not usable.
        return None
