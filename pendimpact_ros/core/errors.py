"""
Exceptions of pendimpact_ros, one per subsystem.

Every message is complete on its own (it names the parameter, the value and what is
allowed), so a command-line program can print it as a single line and exit.
"""

from __future__ import annotations


class PendimpactError(Exception):
    """Base class of every error this package raises on purpose."""


class ConfigError(PendimpactError, ValueError):
    """A parameter, parameter file or sweep file is invalid."""


class IntegrationError(PendimpactError, RuntimeError):
    """The simulation cannot go on (non-finite state, runaway event cascade, ...)."""


class RecorderError(PendimpactError, OSError):
    """A log file cannot be written or read as asked."""


class AnalysisError(PendimpactError, RuntimeError):
    """An analysis did not reach its answer (a shooting that does not converge, ...)."""
