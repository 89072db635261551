"""
The ``sim`` process: rclpy up, the node and its sinks, spin until a signal, a clean stop.

What runs the node rather than what the node is (:mod:`pendimpact_ros.node.sim_node`):
the sinks (``record.*``, ``rerun.*``, ``foxglove.*``) are added before the first spin, so
that they receive everything from t = 0, and a shutdown in the middle of a tick is the
stop asked for, not an error. :mod:`pendimpact_ros.cli.sim` checks the command line and
calls :func:`main`.
"""

from __future__ import annotations

import sys
from typing import Sequence

from pendimpact_ros.cli.common import EXIT_OK, program_name, run_main
from pendimpact_ros.core.errors import PendimpactError
from pendimpact_ros.core.param_files import check_param_files
from pendimpact_ros.node.foxglove import open_session
from pendimpact_ros.node.parameters import parameter_files
from pendimpact_ros.node.sim_node import SimNode
from pendimpact_ros.sinks.factory import open_sinks
import rclpy
from rclpy.executors import ExternalShutdownException


def main(args: Sequence[str] | None = None) -> int:
    """
    Run the node until SIGINT or SIGTERM; return the exit code (0 when stopped).

    A ConfigError (invalid parameters) or RecorderError ends it with one line on stderr
    and the exit code of every program of the package (:func:`pendimpact_ros.cli.common.run_main`).
    """
    return run_main(program_name('sim'), lambda: _run(args), overwrite='record.overwrite:=true')


def _run(args: Sequence[str] | None) -> int:
    check_param_files(sys.argv if args is None else args)
    rclpy.init(args=None if args is None else list(args))
    node: SimNode | None = None
    try:
        node = SimNode(param_files=parameter_files(sys.argv if args is None else args))
        # record.path and rerun.*: before spinning, so that they receive it all from t = 0.
        for sink in open_sinks(node.params, namespace=node.get_namespace(),
                               description=node.description):
            node.add_sink(sink)
        session = open_session(node)       # foxglove.mode: the app's live session
        if session is not None:
            node.add_sink(session)
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except PendimpactError:
        raise                       # for run_main, even if the context is shut down
    except Exception:
        # rclpy's signal handler shuts the context down at once, possibly in the middle of
        # a tick, whose next publish then fails ("publisher's context is invalid") before
        # Python gets round to raising KeyboardInterrupt. That is the shutdown asked for.
        if rclpy.ok():
            raise
    finally:
        if node is not None:
            node.close()
            node.destroy_node()
        rclpy.try_shutdown()
    if node is not None and node.timing_error is not None:
        raise node.timing_error
    return EXIT_OK


if __name__ == '__main__':
    sys.exit(main())
