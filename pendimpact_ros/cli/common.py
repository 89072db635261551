"""
What every command-line program of the package shares.

Errors a user can cause (a bad parameter, a missing file) end the program with one line
on stderr and a non-zero exit code, never a traceback.
"""

from __future__ import annotations

import argparse
import os
import sys
from typing import Callable, NoReturn

from pendimpact_ros import __version__
from pendimpact_ros.core.errors import ConfigError, OutputExistsError, PendimpactError

#: Exit codes.
EXIT_OK = 0
EXIT_FAILED = 1      # the job ran and failed (an integration failure, for instance)
EXIT_USAGE = 2       # the input was invalid (an output file exists, ...); nothing ran
EXIT_INTERRUPTED = 130


class ArgumentParser(argparse.ArgumentParser):
    """argparse with one-line errors (``PROG: error: ...``) and a --version flag."""

    def __init__(self, *args: object, **kwargs: object) -> None:
        kwargs.setdefault('formatter_class', argparse.RawDescriptionHelpFormatter)
        super().__init__(*args, **kwargs)  # type: ignore[arg-type]
        self.add_argument('--version', action='version', version=f'%(prog)s {__version__}')

    def error(self, message: str) -> NoReturn:
        """Print the error on one line and exit with EXIT_USAGE."""
        self.exit(EXIT_USAGE, f'{self.prog}: error: {message} (see --help)\n')


def program_name(default: str) -> str:
    """Return the name the program was started under (``simulate`` or ``pendimpact-...``)."""
    name = os.path.basename(sys.argv[0]) if sys.argv and sys.argv[0] else ''
    return name if name and not name.endswith('.py') and name != '-c' else default


def add_parameter_arguments(parser: argparse.ArgumentParser) -> None:
    """Add CONFIG and --set NAME=VALUE, read by :func:`pendimpact_ros.core.params.load`."""
    parser.add_argument(
        'config', nargs='?', metavar='CONFIG',
        help='ROS 2 parameter file (config/*.yaml); default: the built-in paper values')
    parser.add_argument(
        '--set', dest='overrides', action='append', default=[], metavar='NAME=VALUE',
        help='override one parameter, e.g. --set absorber.restitution=0.8 (repeatable; '
             'VALUE in YAML syntax)')


def run_main(prog: str, body: Callable[[], int], *, overwrite: str = '--overwrite') -> int:
    """
    Run ``body`` and turn the package's errors into one line and an exit code.

    ``overwrite`` is how the program allows replacing an output file that exists: the
    refusal says it.
    """
    try:
        return body()
    except OutputExistsError as exc:
        _fail(prog, f'{exc} ({overwrite} replaces it)')
        return EXIT_USAGE
    except ConfigError as exc:
        _fail(prog, str(exc))
        return EXIT_USAGE
    except PendimpactError as exc:
        # An integration failure or a log that cannot be written: the job ran and failed.
        _fail(prog, str(exc))
        return EXIT_FAILED
    except KeyboardInterrupt:
        _fail(prog, 'interrupted')
        return EXIT_INTERRUPTED
    except BrokenPipeError:
        # The reader went away (`simulate ... | head`): nothing left to say.
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return EXIT_FAILED


def _fail(prog: str, message: str) -> None:
    print(f'{prog}: error: {" ".join(message.split())}', file=sys.stderr)
