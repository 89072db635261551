"""
The stepping simulator: what the node, ``simulate`` and ``sweep`` drive.

    sim = Simulator(params, sample_rate=100.0)
    out = sim.advance_to(0.5)          # samples at k / 100 <= 0.5 s, impacts since
    sim.set_excitation(frequency=1.2)  # phase-continuous; applies from sim.t on
    result = Simulator(params).run(300.0, steady_periods=20)
    result.metrics.a_ss

The integrator's internal steps are independent of the sample times; samples are taken
from the continuous extension at exactly k / sample_rate.
"""

from __future__ import annotations

import dataclasses
import enum
import math
import time
from typing import Sequence

import numpy as np
import numpy.typing as npt

from pendimpact_ros.core import model
from pendimpact_ros.core import records
from pendimpact_ros.core.errors import ConfigError, IntegrationError
from pendimpact_ros.core.integrator import dop853
from pendimpact_ros.core.integrator import euler
from pendimpact_ros.core.integrator import event_driven
from pendimpact_ros.core.integrator import events
from pendimpact_ros.core.integrator import layout as L
from pendimpact_ros.core.integrator import outputs
from pendimpact_ros.core.metrics import compute_metrics, Metrics, RunExtrema
from pendimpact_ros.core.param_specs import STRUCTURAL
from pendimpact_ros.core.params import Params
from pendimpact_ros.core.records import ImpactEvents, Output, Samples

FloatArray = npt.NDArray[np.float64]

_FAILURES = {
    L.FAIL_NONFINITE: 'the state became non-finite',
    L.FAIL_STEP_UNDERFLOW: 'the step size fell below round-off (the tolerances cannot be met)',
    L.FAIL_EVENT_CASCADE: 'more than %d events at one instant (an impact cascade the '
                          'contact model cannot resolve)' % events.MAX_EVENTS_AT_ONE_TIME,
}


class Status(enum.Enum):
    """Whether a simulator can go on."""

    OK = 'ok'
    FAILED = 'failed'


@dataclasses.dataclass(frozen=True)
class EnergyBudget:
    """
    Energy account since the simulator started [J].

    ``residual`` = work_in - (kinetic + potential - initial) - damping - impacts closes
    to the integration error.
    """

    kinetic: float
    potential: float
    initial: float
    work_in: float
    loss_damping: float
    loss_impact: float

    @property
    def residual(self) -> float:
        """Input work minus everything it went to [J]."""
        return (self.work_in - (self.kinetic + self.potential - self.initial)
                - self.loss_damping - self.loss_impact)


@dataclasses.dataclass(frozen=True)
class RunResult:
    """The result of :meth:`Simulator.run`."""

    metrics: Metrics
    extrema: RunExtrema
    output: Output
    impacts: int
    steps: int
    rejected_steps: int
    rhs_evaluations: int
    contact_phases: int
    wall_time: float


_EMPTY_S = np.empty((0, records.NS))
_EMPTY_E = np.empty((0, records.NE))


class Simulator:
    """
    The absorber system, advanced on request.

    Parameters
    ----------
    params
        Validated parameters; ``model.integrator`` chooses the event-driven method or
        the paper's Euler scheme.
    sample_rate
        Samples per simulated second returned by :meth:`advance_to` (0: none), at the
        times k / sample_rate exactly.
    fixed_step
        If given, the event integrator takes steps of exactly this size [s] without
        error control (to measure its order of convergence); not for production runs.

    """

    def __init__(self, params: Params, *, sample_rate: float = 0.0,
                 fixed_step: float | None = None) -> None:
        if not (sample_rate >= 0.0 and math.isfinite(sample_rate)):
            raise ConfigError(f'sample_rate = {sample_rate!r} is invalid: allowed is a '
                              'finite number >= 0')
        self.params = params
        self._P = model.pack(params)
        self._euler = params['model.integrator'] == 'euler'
        self._y = np.zeros(L.NY)
        self._K = np.zeros((dop853.NK, L.NY))
        self._W = L.new_workspace(float(sample_rate))
        if fixed_step is not None:
            if not (math.isfinite(fixed_step) and fixed_step > 0.0):
                raise ConfigError(f'fixed_step = {fixed_step!r} is invalid: allowed is a '
                                  'finite number > 0 [s]')
            self._W[L.W_FIXED_H] = fixed_step
        self._t = 0.0
        self._failure: str | None = None
        self._initial_energy = 0.0
        self._event_capacity = 256
        self.episode = 0
        self._start(tuple(params['initial.state']))

    # -- state --------------------------------------------------------------------

    @property
    def t(self) -> float:
        """Return the simulated time [s]."""
        return self._t

    @property
    def state(self) -> tuple[float, float, float, float]:
        """(x [m], dx/dt [m/s], s [rad or m], ds/dt [rad/s or m/s])."""
        y = self._y
        return float(y[0]), float(y[1]), float(y[2]), float(y[3])

    @property
    def phase(self) -> float:
        """Excitation phase theta in [0, 2 pi) [rad]."""
        return float(self._W[L.W_THETA])

    @property
    def in_contact(self) -> int | None:
        """Index of the stop the absorber rests on or is in compliant contact with, or None."""
        mode = int(self._W[L.W_MODE])
        if mode >= L.MODE_COMPLIANT:
            return mode - L.MODE_COMPLIANT
        return None if mode < 0 else mode

    @property
    def _inside_stop(self) -> int | None:
        # The stop whose undeformed surface the absorber is inside (compliant contact, or
        # the flight after its force let go), or None.
        mode = int(self._W[L.W_MODE])
        if mode >= L.MODE_COMPLIANT:
            return mode - L.MODE_COMPLIANT
        pen = int(self._W[L.W_PEN_STOP])
        return None if pen < 0 else pen

    @property
    def status(self) -> Status:
        """OK, or FAILED after an integration failure (see :attr:`failure`)."""
        return Status.OK if self._failure is None else Status.FAILED

    @property
    def failure(self) -> str | None:
        """Why the simulator stopped, or None."""
        return self._failure

    @property
    def excitation(self) -> tuple[float, float]:
        """(amplitude P0 [N], frequency Omega [rad/s]) now in force."""
        P = self._P
        return float(P[model.P_P0] * P[model.P_M1]), float(P[model.P_OMEGA])

    @property
    def external_force(self) -> float:
        """External force on the main mass now in force [N]."""
        return float(self._P[model.P_F] * self._P[model.P_M1])

    @property
    def impacts(self) -> int:
        """Impacts since the last :meth:`run` or :meth:`reset`."""
        return int(self._W[L.W_IMPACTS])

    def energy(self) -> EnergyBudget:
        """Return the energy account since the start (or the last reset) [J]."""
        m1 = self._P[model.P_M1]
        x, xd, s, sd = self.state
        potential = float(model.potential_energy(self._P, x, s))
        loss_impact = float(self._W[L.W_LOSS_IMPACT])
        if int(self._P[model.P_CONTACT]) != model.CONTACT_RIGID:
            # A compliant contact stores energy while it lasts and dissipates some.
            mode = int(self._W[L.W_MODE])
            if mode >= L.MODE_COMPLIANT:
                potential += float(model.contact_elastic_energy(self._P, s,
                                                                mode - L.MODE_COMPLIANT))
            loss_impact += float(self._y[L.Y_CLOSS])
        return EnergyBudget(
            kinetic=float(model.kinetic_energy(self._P, xd, s, sd)) * m1,
            potential=potential * m1,
            initial=self._initial_energy,
            work_in=float(self._y[L.Y_WORK]) * m1,
            loss_damping=float(self._y[L.Y_DAMP]) * m1,
            loss_impact=loss_impact * m1)

    # -- commands -----------------------------------------------------------------

    def set_excitation(self, amplitude: float | None = None,
                       frequency: float | None = None) -> None:
        """
        Change the excitation from now on; the phase stays continuous.

        Parameters
        ----------
        amplitude
            P0 [N], >= 0.
        frequency
            Omega [rad/s], > 0.

        """
        amp, freq = self.excitation
        amp = amp if amplitude is None else float(amplitude)
        freq = freq if frequency is None else float(frequency)
        if not (math.isfinite(amp) and amp >= 0.0):
            raise ConfigError(f'excitation amplitude {amp!r} is invalid: allowed is a '
                              'finite number >= 0')
        if not (math.isfinite(freq) and freq > 0.0):
            raise ConfigError(f'excitation frequency {freq!r} is invalid: allowed is a '
                              'finite number > 0')
        model.set_excitation(self._P, amp, freq)
        self._W[L.W_FSAL] = 0.0

    def set_external_force(self, force: float) -> None:
        """Set the external force on the main mass from now on [N]."""
        if not math.isfinite(force):
            raise ConfigError(f'external force {force!r} is invalid: allowed is a finite '
                              'number')
        model.set_external_force(self._P, float(force))
        self._W[L.W_FSAL] = 0.0

    def check_params(self, params: Params, *,
                     state: Sequence[float] | None = None) -> None:
        """
        Raise ConfigError if ``params`` cannot replace the current ones now.

        Structural parameters (``absorber.type``, ``model.*``) cannot change on a running
        simulator, and new stops must leave the absorber where it is inside them: at
        the present state, or at ``state`` (x, dx/dt, s, ds/dt) if given, the state the
        parameters will meet (the caller's reset before them, say).
        """
        for name in STRUCTURAL:
            if params[name] != self.params[name]:
                raise ConfigError(
                    f'{name} cannot change while the simulation runs (it is '
                    f'{self.params[name]!r}); start a new simulation instead')
        x, xd, s, sd = self.state if state is None else state
        inside = self._inside_stop if state is None else None
        if inside is not None:
            # Inside a compliant stop: the new stops must keep it where it is, and the
            # state is checked as if on it.
            new = model.pack(params)
            at = model.P_STOP_POS + 2 * inside
            if new[at] != self._P[at]:
                raise ConfigError(
                    'the stops cannot move during a compliant contact (it lasts until '
                    f'the absorber leaves stop {inside}); set them again after it')
            s = float(self._P[at])
        try:
            params.with_overrides({'initial.state': [x, xd, s, sd]})
        except ConfigError as exc:
            advice = 'reset first' if state is None else 'the state they would apply to'
            raise ConfigError(
                f'the new stops would leave the absorber outside them at s = {s:.6g}: '
                f'{advice} ({exc})') from None

    def set_params(self, params: Params) -> None:
        """
        Replace the parameters from now on, keeping the state (see :meth:`check_params`).

        The excitation takes the new ``excitation.*`` values, phase-continuously; the
        external force stays; a new ``initial.state`` applies at the next reset.
        """
        self.check_params(params)
        force = self.external_force
        self.params = params
        self._P = model.pack(params)
        model.set_external_force(self._P, force)
        self._W[L.W_FSAL] = 0.0
        if self._inside_stop is not None:
            return      # the compliant contact, or the flight inside a stop, goes on
        if self.in_contact is None or events.gap(self._P, self._y[L.Y_S], self.in_contact) != 0.0:
            # The stops may have moved: decide afresh whether the absorber rests on one.
            events.init_mode(self._P, self._y, self._W)

    def reset(self, state: Sequence[float] | None = None) -> None:
        """
        Put the system back to ``state`` (default ``initial.state``), phase 0.

        Time goes on (it is never rewound), the sample grid continues, the energy
        account and counters restart, a failure is cleared, and ``episode`` grows by 1.
        """
        if state is None:
            state = tuple(self.params['initial.state'])
        checked = self.params.with_overrides({'initial.state': list(state)})
        self._failure = None
        self.episode += 1
        self._start(tuple(checked['initial.state']))

    def _start(self, state: tuple[float, ...]) -> None:
        self._y[:] = 0.0
        self._y[:4] = state
        W = self._W
        W[L.W_T] = self._t
        W[L.W_THETA] = 0.0
        W[L.W_LOSS_IMPACT] = 0.0
        W[L.W_H] = 0.0
        W[L.W_ERR_OLD] = 0.0
        W[L.W_YMAX:L.W_YMAX + 4] = np.abs(self._y[:4])
        W[L.W_SAME_TIME] = 0.0
        W[L.W_LAST_EVENT_T] = -np.inf
        W[L.W_EULER_T0] = self._t
        W[L.W_EULER_N] = 0.0
        xdd, sdd = model.accel_free(self._P, state[0], state[1], state[2], state[3], 0.0)
        W[L.W_EULER_XDD] = xdd
        W[L.W_EULER_SDD] = sdd
        W[L.W_LAST_IMPACT_STOP] = -1.0
        W[L.W_PEN_STOP] = -1.0
        W[L.W_C_VREF] = 0.0
        if W[L.W_SAMPLE_RATE] > 0.0:
            # The next sample is the first grid time at or after now that has not been
            # given out yet: after a reset the grid goes on, no time is sampled twice.
            W[L.W_NEXT_SAMPLE] = max(W[L.W_NEXT_SAMPLE],
                                     math.ceil(self._t * W[L.W_SAMPLE_RATE] - 1e-9))
        events.init_mode(self._P, self._y, W)
        outputs.reset_accumulators(W, self._y, np.inf)
        x, xd, s, sd = self.state
        self._initial_energy = float(
            model.kinetic_energy(self._P, xd, s, sd)
            + model.potential_energy(self._P, x, s)) * float(self._P[model.P_M1])

    # -- stepping -----------------------------------------------------------------

    def advance_to(self, t: float) -> Output:
        """
        Advance to simulated time ``t`` [s] and return what happened since the last call.

        Raises
        ------
        IntegrationError
            If the integration fails now or failed before (then until :meth:`reset`).
            The output produced before the failure is the exception's ``output`` (empty
            for a simulator that had failed before), the time of the failure its ``t``.

        """
        if self._failure is not None:
            raise IntegrationError(f'the simulator failed before ({self._failure}); '
                                   'reset it to go on', Output.empty(), self._t)
        t = float(t)
        if not math.isfinite(t):
            raise ConfigError(f'advance_to({t!r}): the time must be finite')
        if t < self._t:
            raise ConfigError(f'advance_to({t!r}): time cannot go back from {self._t!r}')
        rate = self._W[L.W_SAMPLE_RATE]
        n_expected = int((t - self._t) * rate) + 2 if rate > 0.0 else 0
        S = np.empty((min(max(n_expected, 2), 1 << 16), records.NS))
        E = np.empty((self._event_capacity, records.NE))
        sample_chunks: list[FloatArray] = []
        event_chunks: list[FloatArray] = []
        while True:
            if self._euler:
                status, ns, ne = euler.advance_euler(self._P, self._y, self._W, t, S, E)
            else:
                status, ns, ne = event_driven.advance_event(self._P, self._y, self._K,
                                                            self._W, t, S, E)
            if ns:
                sample_chunks.append(S[:ns].copy())
            if ne:
                event_chunks.append(E[:ne].copy())
            if status == L.DONE:
                break
            if status == L.EVENTS_FULL and self._event_capacity < (1 << 16):
                self._event_capacity *= 4
                E = np.empty((self._event_capacity, records.NE))
            if status < 0:
                self._t = float(self._W[L.W_T])
                self._failure = f'{_FAILURES[status]} at t = {self._t:.9g} s'
                raise IntegrationError(f'integration failed: {self._failure}',
                                       _output(sample_chunks, event_chunks, self._t),
                                       self._t)
        # The event kernel stops at t exactly; the Euler grid may be up to a step ahead.
        self._t = t
        return _output(sample_chunks, event_chunks, t)

    def _contact_extrema(self) -> dict[str, float]:
        # What the compliant contacts that ended since the accumulators were reset left;
        # NaN with rigid stops, or when none ended.
        W = self._W
        if int(self._P[model.P_CONTACT]) == model.CONTACT_RIGID or W[L.W_PEN_MAX] <= 0.0:
            return {'contact_force_max': math.nan, 'contact_duration_min': math.nan,
                    'penetration_max': math.nan}
        shortest = float(W[L.W_CD_MIN])
        return {'contact_force_max': float(W[L.W_CF_MAX]) * float(self._P[model.P_M1]),
                'contact_duration_min': shortest if math.isfinite(shortest) else math.nan,
                'penetration_max': float(W[L.W_PEN_MAX])}

    def run(self, duration: float, *, steady_periods: int = 20) -> RunResult:
        """
        Simulate ``duration`` seconds from the present state and compute the metrics.

        The steady window is the last ``steady_periods`` excitation periods (or the whole
        run if it is shorter). Samples are returned if ``sample_rate`` was set.
        """
        if not (math.isfinite(duration) and duration > 0.0):
            raise ConfigError(f'duration = {duration!r} is invalid: allowed is a finite '
                              'number > 0 [s]')
        if isinstance(steady_periods, bool) or not isinstance(steady_periods, int) or (
                steady_periods < 1):
            raise ConfigError(f'steady_periods = {steady_periods!r} is invalid: allowed '
                              'is an integer >= 1')
        t_start = self._t
        t_end = t_start + duration
        period = 2.0 * math.pi / float(self._P[model.P_OMEGA])
        window_start = max(t_start, t_end - steady_periods * period)
        outputs.reset_accumulators(self._W, self._y, window_start)
        steps0 = self._W[L.W_STEPS]
        rejected0 = self._W[L.W_REJECTED]
        rhs0 = self._W[L.W_RHS]
        wall0 = time.perf_counter()
        output = self.advance_to(t_end)
        wall = time.perf_counter() - wall0
        W = self._W
        m1 = float(self._P[model.P_M1])
        extrema = RunExtrema(
            x_abs_max=float(W[L.W_XABS_MAX]),
            window_x_min=float(W[L.W_WIN_XMIN]),
            window_x_max=float(W[L.W_WIN_XMAX]),
            window_impacts=int(W[L.W_WIN_IMPACTS]),
            window_periods=(t_end - window_start) / period,
            impact_speed_max=float(W[L.W_VIMP_MAX]),
            window_damping_loss=(float(self._y[L.Y_DAMP]) - float(W[L.W_WIN_DAMP])) * m1,
            window_impact_loss=(float(W[L.W_LOSS_IMPACT]) - float(W[L.W_WIN_IMP])) * m1,
            **self._contact_extrema(),
        )
        if int(self._P[model.P_CONTACT]) != model.CONTACT_RIGID:
            extrema = dataclasses.replace(extrema, window_impact_loss=(
                float(W[L.W_LOSS_IMPACT]) - float(W[L.W_WIN_IMP])
                + float(self._y[L.Y_CLOSS]) - float(W[L.W_WIN_CLOSS])) * m1)
        return RunResult(
            metrics=compute_metrics(extrema, self.params.with_overrides(
                {'excitation.amplitude': self.excitation[0],
                 'excitation.frequency': self.excitation[1]})),
            extrema=extrema, output=output, impacts=int(W[L.W_IMPACTS]),
            steps=int(W[L.W_STEPS] - steps0), rejected_steps=int(W[L.W_REJECTED] - rejected0),
            rhs_evaluations=int(W[L.W_RHS] - rhs0), contact_phases=int(W[L.W_CONTACTS]),
            wall_time=wall)


def _output(samples: list[FloatArray], impacts: list[FloatArray], end: float) -> Output:
    s = np.concatenate(samples) if samples else _EMPTY_S
    e = np.concatenate(impacts) if impacts else _EMPTY_E
    return Output(Samples(s), ImpactEvents(e), end)


def run(params: Params, duration: float, *, steady_periods: int = 20,
        sample_rate: float = 0.0) -> RunResult:
    """Simulate ``params`` from its initial state for ``duration`` seconds."""
    return Simulator(params, sample_rate=sample_rate).run(duration,
                                                          steady_periods=steady_periods)
