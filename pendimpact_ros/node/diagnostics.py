"""
The node's ``/diagnostics``: one status a second, ``<node>: simulation``.

Its level is OK while the simulation runs (or is paused), WARN when the real-time
factor measured since the last status fell below ``BEHIND_SHARE`` of the target (unless
the simulation was paused, reset or its factor changed in between, which says nothing
about the machine), and ERROR after a failure, with the reason. Its values are the
counters of the node (:class:`CommandCounters`) and what is in force; the names are
part of the node's interface (docs/node.md).

In lockstep (:mod:`pendimpact_ros.node.lockstep`) the real-time factor says nothing about
the machine either (the controller sets the pace): no WARN for it while the controller
drives time; a WARN instead when it has gone silent for ``sim.lockstep_timeout``.

Each sink that reports how it keeps up (the recorder, the Rerun view) has a status of
its own after it, ``<node>: recorder``, ``<node>: rerun view`` (docs/sinks.md).
"""

from __future__ import annotations

from typing import Mapping, Sequence

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from pendimpact_ros.core.simulator import Simulator
from pendimpact_ros.node import messages as rm
from pendimpact_ros.node.joint_commands import REFUSAL_KINDS as JOINT_REFUSAL_KINDS
from pendimpact_ros.node.lockstep import Lockstep
from pendimpact_ros.node.pacing import Pacer
from pendimpact_ros.sinks.worker import SinkStatus

#: Diagnostics period [s of wall time].
DIAGNOSTICS_PERIOD = 1.0
#: A measured real-time factor below this share of the target is a WARN.
BEHIND_SHARE = 0.95
#: The command topics, each with counters ``commands_TOPIC`` (received) and
#: ``refused_commands_TOPIC``.
COMMAND_TOPICS = ('excitation', 'external_force', 'joint_commands')
#: The counters reported by kind, besides the fixed ones: commands by topic,
#: ``refused_parameter_sets_by_KIND`` (KIND of parameters.REFUSAL_KINDS),
#: ``refused_joint_commands_by_KIND`` (KIND of joint_commands.REFUSAL_KINDS), and the
#: counts of the joint commands' watchdog and of lockstep.
BY_KIND = ('commands_', 'refused_commands_', 'refused_parameter_sets_by_',
           'refused_joint_commands_by_', 'joint_commands_', 'lockstep_')


class CommandCounters:
    """
    The node's counts of commands received and refused, and the report of all its counters.

    The callbacks count into ``received`` and ``refused`` (by topic of
    :data:`COMMAND_TOPICS`) and ``refused_joint`` (by kind of
    joint_commands.REFUSAL_KINDS); :meth:`report` gathers them with the counts the other
    parts of the node keep, under the names /diagnostics reports.
    """

    def __init__(self) -> None:
        self.received = dict.fromkeys(COMMAND_TOPICS, 0)
        self.refused = dict.fromkeys(COMMAND_TOPICS, 0)
        self.refused_joint = dict.fromkeys(JOINT_REFUSAL_KINDS, 0)

    def report(self, pacer: Pacer, *, impacts: int, parameter_sets: Mapping[str, int],
               external_force_timeouts: int, joint_commands_timeouts: int,
               lockstep: Lockstep) -> dict[str, int]:
        """
        Return the counts since the start, by the names /diagnostics reports them under.

        ticks: ticks of the timing thread; overruns: slots that passed without a tick of
        their own (the tick before ran long, or the process was held up), whose samples
        the next tick published; backlog_ticks: ticks that used up their wall-time budget
        before publishing all that was due; slips: backlogs over pacing.MAX_BACKLOG
        dropped; impacts; commands_TOPIC: excitation and external_force messages
        received; refused_commands_TOPIC: those refused (an excitation that its parameter
        set refused among them), rejected_commands their sum; refused_parameter_sets_by_KIND:
        sets from outside refused, by kind (``parameter_sets``, by parameters.REFUSAL_KINDS:
        rclpy's checks and the validation), refused_parameter_sets their sum;
        external_force_timeouts: holds ended by the watchdog; refused_joint_commands_by_KIND:
        joint commands refused, by kind (joint_commands.REFUSAL_KINDS; their sum is
        refused_commands_joint_commands); joint_commands_timeouts: joint commands ended by
        their watchdog; lockstep_steps: periods advanced on a controller's word;
        lockstep_timeouts: its silences that reached sim.lockstep_timeout.
        """
        return {
            'ticks': pacer.ticks,
            'overruns': pacer.overruns,
            'backlog_ticks': pacer.backlog_ticks,
            'slips': pacer.slips,
            'impacts': impacts,
            'rejected_commands': sum(self.refused.values()),
            **{f'commands_{t}': n for t, n in self.received.items()},
            **{f'refused_commands_{t}': n for t, n in self.refused.items()},
            'refused_parameter_sets': sum(parameter_sets.values()),
            **{f'refused_parameter_sets_by_{k}': n for k, n in parameter_sets.items()},
            'external_force_timeouts': external_force_timeouts,
            **{f'refused_joint_commands_by_{k}': n for k, n in self.refused_joint.items()},
            'joint_commands_timeouts': joint_commands_timeouts,
            'lockstep_steps': lockstep.steps,
            'lockstep_timeouts': lockstep.timeouts,
        }


class SimulationDiagnostics:
    """
    Builds the status of one node, measuring the real-time factor between two.

    Parameters
    ----------
    node_name
        Fully qualified name of the node: the status's ``hardware_id``.
    wall
        Steady wall time now [s].
    sim_time
        Simulated time now [s].

    """

    def __init__(self, node_name: str, *, wall: float, sim_time: float = 0.0) -> None:
        self.node_name = node_name
        self._wall = wall
        self._sim_time = sim_time
        self._interrupted = False    # paused, reset or failed since the last status

    def interrupt(self) -> None:
        """Take note of a pause, reset or change of factor: no WARN for this period."""
        self._interrupted = True

    def due(self, wall: float) -> bool:
        """Return True when a status is due at steady wall time ``wall`` [s]."""
        return wall - self._wall >= DIAGNOSTICS_PERIOD

    def build(self, wall: float, *, sim: Simulator, pacer: Pacer, failure: str | None,
              counters: Mapping[str, int], sinks: Sequence[SinkStatus] = (),
              inputs: Mapping[str, str] | None = None, lockstep: str = 'off',
              lockstep_warning: str | None = None) -> DiagnosticArray:
        """
        Return the status at steady wall time ``wall`` [s], stamped with simulated time.

        ``failure`` is the reason the simulation stopped, or None; ``counters`` are the
        node's; ``sinks`` are the sinks' statuses, each one more status in the array;
        ``inputs`` the forces in force, by name, as text (they replace the simulator's
        ``external_force``, which is their sum); ``lockstep`` the state of
        :data:`pendimpact_ros.node.lockstep.STATES` and ``lockstep_warning`` what the
        controller's silence led to, or None. The
        measurement of the real-time factor starts again from here, and so does the tick
        lateness the pacer reports.
        """
        elapsed = wall - self._wall
        measured = (sim.t - self._sim_time) / elapsed if elapsed > 0.0 else 0.0
        self._wall = wall
        self._sim_time = sim.t
        target = pacer.real_time_factor
        state = 'failed' if failure is not None else 'paused' if pacer.paused else 'running'
        level, message = DiagnosticStatus.OK, state
        if failure is not None:
            level, message = DiagnosticStatus.ERROR, f'failed: {failure}'
        elif lockstep_warning is not None:
            level, message = DiagnosticStatus.WARN, lockstep_warning
        elif (state == 'running' and target > 0.0 and measured < BEHIND_SHARE * target
              and not self._interrupted and lockstep in ('off', 'running free')):
            level = DiagnosticStatus.WARN
            message = f'behind real time: real-time factor {measured:.3g} of {target:g}'
        self._interrupted = state != 'running' or lockstep not in ('off', 'running free')
        amplitude, frequency = sim.excitation
        values = {
            'sim_time': f'{sim.t:.9g}',
            'episode': str(sim.episode),
            'state': state,
            'real_time_factor_target': f'{target:g}',
            'real_time_factor_measured': f'{measured:.6g}',
            'publish_rate': f'{pacer.rate:g}',
            'ticks': str(counters['ticks']),
            'overruns': str(counters['overruns']),
            'backlog_ticks': str(counters['backlog_ticks']),
            'slips': str(counters['slips']),
            'tick_lateness_max_ms': f'{pacer.take_lateness_max_ns() / 1e6:.3f}',
            'impacts': str(counters['impacts']),
            'impacts_episode': str(sim.impacts),
            'rejected_commands': str(counters['rejected_commands']),
            'refused_parameter_sets': str(counters['refused_parameter_sets']),
            **{k: str(n) for k, n in counters.items() if k.startswith(BY_KIND)},
            'external_force': f'{sim.external_force:g}',
            'external_force_timeouts': str(counters['external_force_timeouts']),
            **(inputs or {}),
            'lockstep': lockstep,
            'excitation_amplitude': f'{amplitude:g}',
            'excitation_frequency': f'{frequency:g}',
            'failure': failure or '',
        }
        status = DiagnosticStatus(
            level=level, name=f'{self.node_name}: simulation', message=message,
            hardware_id=self.node_name,
            values=[KeyValue(key=k, value=v) for k, v in values.items()])
        # How each sink (recorder, view) keeps up: which is behind, by how much.
        per_sink = [rm.sink_diagnostic(sink, self.node_name) for sink in sinks]
        array = DiagnosticArray(status=[status, *per_sink])
        rm.set_stamp(array.header.stamp, sim.t)
        return array
