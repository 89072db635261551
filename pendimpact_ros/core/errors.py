"""
Exceptions of pendimpact_ros, one per subsystem.

Every message is complete on its own (it names the parameter, the value and what is
allowed), so a command-line program can print it as a single line and exit.
"""

from __future__ import annotations

from typing import Any, TYPE_CHECKING

if TYPE_CHECKING:  # records needs numpy, which a parser of arguments need not load
    from pendimpact_ros.core.records import Output


class PendimpactError(Exception):
    """Base class of every error this package raises on purpose."""


class ConfigError(PendimpactError, ValueError):
    """A parameter, parameter file or sweep file is invalid."""


class IntegrationError(PendimpactError, RuntimeError):
    """
    The simulation cannot go on (non-finite state, runaway event cascade, ...).

    Attributes
    ----------
    output
        The samples and impacts the failing call produced before the failure (empty
        when it produced none): they show how the failure came about.
    t
        Simulated time at which the simulator stopped [s].

    """

    def __init__(self, message: str, output: Output, t: float) -> None:
        super().__init__(message)
        self.output = output
        self.t = t

    def __reduce__(self) -> tuple[Any, ...]:
        # Rebuilt with its attributes where it crosses a process boundary.
        return (type(self), (str(self), self.output, self.t))


class RecorderError(PendimpactError, OSError):
    """A log file cannot be written or read as asked."""


class OutputExistsError(RecorderError, ConfigError):
    """
    An output file exists, and replacing it was not allowed: nothing was written.

    Bad input rather than a failure (a ConfigError too: exit code 2). The message names
    the file; each program says how to allow it, with its own option.
    """

    def __init__(self, path: object) -> None:
        super().__init__(f'{path} exists: refusing to overwrite it')
        self.path = str(path)

    def __reduce__(self) -> tuple[Any, ...]:
        return (type(self), (self.path,))


class AnalysisError(PendimpactError, RuntimeError):
    """An analysis did not reach its answer (a shooting that does not converge, ...)."""
