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
import json
import math
import time
from typing import Iterator, Sequence

import numpy as np
import numpy.typing as npt

from pendimpact_ros.core import model
from pendimpact_ros.core.errors import ConfigError, IntegrationError
from pendimpact_ros.core.integrator import kernel as K
from pendimpact_ros.core.metrics import compute_metrics, Metrics, RunExtrema
from pendimpact_ros.core.params import Params

FloatArray = npt.NDArray[np.float64]

_FAILURES = {
    K.FAIL_NONFINITE: 'the state became non-finite',
    K.FAIL_STEP_UNDERFLOW: 'the step size fell below round-off (the tolerances cannot be met)',
    K.FAIL_EVENT_CASCADE: 'more than %d events at one instant (an impact cascade the '
                          'contact model cannot resolve)' % K.MAX_EVENTS_AT_ONE_TIME,
}


class Status(enum.Enum):
    """Whether a simulator can go on."""

    OK = 'ok'
    FAILED = 'failed'


@dataclasses.dataclass(frozen=True)
class Samples:
    """
    Samples of the motion at exact times, one row each (columns ``kernel.S_*``).

    Units: t [s]; x [m]; s [rad or m]; velocities and accelerations accordingly;
    force [N] applied to the main mass; contact [N m or N] of the stop in contact;
    energy, work and losses [J] since the simulator started.
    """

    data: FloatArray

    def __len__(self) -> int:
        return int(self.data.shape[0])

    def _col(self, i: int) -> FloatArray:
        return self.data[:, i]

    t = property(lambda self: self._col(K.S_T), doc='sample times [s]')
    x = property(lambda self: self._col(K.S_X), doc='main-mass displacement [m]')
    xd = property(lambda self: self._col(K.S_XD), doc='main-mass velocity [m/s]')
    xdd = property(lambda self: self._col(K.S_XDD), doc='main-mass acceleration [m/s^2]')
    s = property(lambda self: self._col(K.S_S), doc='absorber angle [rad] or position [m]')
    sd = property(lambda self: self._col(K.S_SD), doc='absorber rate [rad/s or m/s]')
    sdd = property(lambda self: self._col(K.S_SDD), doc='absorber acceleration')
    force = property(lambda self: self._col(K.S_FORCE),
                     doc='excitation plus external force on the main mass [N]')
    contact = property(lambda self: self._col(K.S_CONTACT),
                       doc='contact torque [N m] or force [N] (0 in flight)')
    theta = property(lambda self: self._col(K.S_THETA), doc='excitation phase [rad]')
    mode = property(lambda self: self._col(K.S_MODE),
                    doc='-1 in flight, else index of the stop in contact')
    energy = property(lambda self: self._col(K.S_ENERGY), doc='kinetic + potential [J]')
    work = property(lambda self: self._col(K.S_WORK), doc='input work [J]')
    loss_damping = property(lambda self: self._col(K.S_DAMP), doc='damping loss [J]')
    loss_impact = property(lambda self: self._col(K.S_IMP), doc='impact loss [J]')


@dataclasses.dataclass(frozen=True)
class ImpactEvent:
    """
    One impact, with the fields of the ``impacts`` topic and two of the engine's.

    Attributes
    ----------
    t : impact time [s]
    stop : -1 lower/left, +1 upper/right, 0 the single stop
    v_before, v_after : normal relative velocity at the contact point [m/s]; negative
        approaching, so v_after = -r v_before (0 when persistent contact begins)
    impulse : impulse at the contact point [N s]
    energy_lost : kinetic energy lost [J]
    x : main-mass displacement [m]
    s : absorber coordinate [rad or m], on the stop
    gap_residual : the gap on the continuous extension at t, before projection onto the
        stop [rad or m]
    contact_begins : True when this impact ends an accumulation and contact begins
    stop_index : which stop (gap function) of the model: with ``stop``, the single stop's
        two faces (phi = 0 and 2 pi) share label 0 and differ here
    xd_before, xd_after : main-mass velocity [m/s]
    sd_before, sd_after : absorber rate [rad/s or m/s]

    """

    t: float
    stop: int
    v_before: float
    v_after: float
    impulse: float
    energy_lost: float
    x: float
    s: float
    gap_residual: float
    contact_begins: bool
    stop_index: int
    xd_before: float
    xd_after: float
    sd_before: float
    sd_after: float

    #: Field names and units of the ``impacts`` message, in order.
    FIELDS = (
        ('t', 's'), ('stop', '-'), ('v_before', 'm/s'), ('v_after', 'm/s'),
        ('impulse', 'N s'), ('energy_lost', 'J'), ('x', 'm'), ('s', 'rad or m'),
    )

    def message_values(self) -> list[float]:
        """Return the eight values of the ``impacts`` message (DESIGN.md section 4)."""
        return [self.t, float(self.stop), self.v_before, self.v_after, self.impulse,
                self.energy_lost, self.x, self.s]


@dataclasses.dataclass(frozen=True)
class ImpactEvents:
    """Impact events, one row each (columns ``kernel.E_*``)."""

    data: FloatArray

    def __len__(self) -> int:
        return int(self.data.shape[0])

    def __iter__(self) -> Iterator[ImpactEvent]:
        for row in self.data:
            yield ImpactEvent(
                t=float(row[K.E_T]), stop=int(row[K.E_STOP]), v_before=float(row[K.E_VB]),
                v_after=float(row[K.E_VA]), impulse=float(row[K.E_IMPULSE]),
                energy_lost=float(row[K.E_ELOST]), x=float(row[K.E_X]),
                s=float(row[K.E_S]), gap_residual=float(row[K.E_RESIDUAL]),
                contact_begins=bool(row[K.E_CONTACT]), stop_index=int(row[K.E_INDEX]),
                xd_before=float(row[K.E_XD_B]),
                xd_after=float(row[K.E_XD_A]), sd_before=float(row[K.E_SD_B]),
                sd_after=float(row[K.E_SD_A]))

    t = property(lambda self: self.data[:, K.E_T], doc='impact times [s]')
    stop = property(lambda self: self.data[:, K.E_STOP], doc='stop labels')
    v_before = property(lambda self: self.data[:, K.E_VB], doc='normal velocity before')
    v_after = property(lambda self: self.data[:, K.E_VA], doc='normal velocity after')
    impulse = property(lambda self: self.data[:, K.E_IMPULSE], doc='impulses [N s]')
    energy_lost = property(lambda self: self.data[:, K.E_ELOST], doc='losses [J]')
    gap_residual = property(lambda self: self.data[:, K.E_RESIDUAL], doc='gap at t')
    contact_begins = property(lambda self: self.data[:, K.E_CONTACT] != 0.0,
                              doc='contact begins after the impact')


@dataclasses.dataclass(frozen=True)
class Output:
    """What one call to :meth:`Simulator.advance_to` produced."""

    samples: Samples
    impacts: ImpactEvents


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


#: Nanoseconds per second, for stamps and log times.
NS_PER_S = 1_000_000_000


def to_nanoseconds(t: float) -> int:
    """
    Return simulated time ``t`` [s] in integer nanoseconds, rounded to the nearest.

    Sample times k / rate are not exact binary fractions; rounding (not truncating)
    puts them on the nanosecond grid k * 1e9 / rate wherever that is a whole number.
    Topic stamps and log times both come from here, so they always agree.
    """
    return round(t * NS_PER_S)


def impact_fields_json() -> str:
    """Return the impact fields as JSON, ``[{"name": ..., "unit": ...}, ...]``."""
    return json.dumps([{'name': name, 'unit': unit} for name, unit in ImpactEvent.FIELDS])


#: Parameters a running simulator cannot change: they decide what is being simulated.
STRUCTURAL = ('absorber.type', 'model.gravity', 'model.formulation', 'model.integrator',
              'model.rtol', 'model.atol', 'model.euler_step')

_EMPTY_S = np.empty((0, K.NS))
_EMPTY_E = np.empty((0, K.NE))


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
        self._y = np.zeros(K.NY)
        self._K = np.zeros((K.NK, K.NY))
        self._W = K.new_workspace(float(sample_rate))
        if fixed_step is not None:
            if not (math.isfinite(fixed_step) and fixed_step > 0.0):
                raise ConfigError(f'fixed_step = {fixed_step!r} is invalid: allowed is a '
                                  'finite number > 0 [s]')
            self._W[K.W_FIXED_H] = fixed_step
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
        return float(self._W[K.W_THETA])

    @property
    def in_contact(self) -> int | None:
        """Index of the stop the absorber rests on, or None in flight."""
        mode = int(self._W[K.W_MODE])
        return None if mode < 0 else mode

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
        return int(self._W[K.W_IMPACTS])

    def energy(self) -> EnergyBudget:
        """Return the energy account since the start (or the last reset) [J]."""
        m1 = self._P[model.P_M1]
        x, xd, s, sd = self.state
        return EnergyBudget(
            kinetic=float(model.kinetic_energy(self._P, xd, s, sd)) * m1,
            potential=float(model.potential_energy(self._P, x, s)) * m1,
            initial=self._initial_energy,
            work_in=float(self._y[K.Y_WORK]) * m1,
            loss_damping=float(self._y[K.Y_DAMP]) * m1,
            loss_impact=float(self._W[K.W_LOSS_IMPACT]) * m1)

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
        self._W[K.W_FSAL] = 0.0

    def set_external_force(self, force: float) -> None:
        """Set the external force on the main mass from now on [N]."""
        if not math.isfinite(force):
            raise ConfigError(f'external force {force!r} is invalid: allowed is a finite '
                              'number')
        model.set_external_force(self._P, float(force))
        self._W[K.W_FSAL] = 0.0

    def check_params(self, params: Params) -> None:
        """
        Raise ConfigError if ``params`` cannot replace the current ones now.

        Structural parameters (``absorber.type``, ``model.*``) cannot change on a running
        simulator, and new stops must leave the absorber where it is inside them.
        """
        for name in STRUCTURAL:
            if params[name] != self.params[name]:
                raise ConfigError(
                    f'{name} cannot change while the simulation runs (it is '
                    f'{self.params[name]!r}); start a new simulation instead')
        x, xd, s, sd = self.state
        try:
            params.with_overrides({'initial.state': [x, xd, s, sd]})
        except ConfigError as exc:
            raise ConfigError(
                f'the new stops would leave the absorber outside them at s = {s:.6g}: '
                f'reset first ({exc})') from None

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
        self._W[K.W_FSAL] = 0.0
        if self.in_contact is None or K.gap(self._P, self._y[K.Y_S], self.in_contact) != 0.0:
            # The stops may have moved: decide afresh whether the absorber rests on one.
            K.init_mode(self._P, self._y, self._W)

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
        W[K.W_T] = self._t
        W[K.W_THETA] = 0.0
        W[K.W_LOSS_IMPACT] = 0.0
        W[K.W_H] = 0.0
        W[K.W_ERR_OLD] = 0.0
        W[K.W_YMAX:K.W_YMAX + 4] = np.abs(self._y[:4])
        W[K.W_SAME_TIME] = 0.0
        W[K.W_LAST_EVENT_T] = -np.inf
        W[K.W_EULER_T0] = self._t
        W[K.W_EULER_N] = 0.0
        xdd, sdd = model.accel_free(self._P, state[0], state[1], state[2], state[3], 0.0)
        W[K.W_EULER_XDD] = xdd
        W[K.W_EULER_SDD] = sdd
        W[K.W_LAST_IMPACT_STOP] = -1.0
        if W[K.W_SAMPLE_RATE] > 0.0:
            # The next sample is the first grid time at or after now that has not been
            # given out yet: after a reset the grid goes on, no time is sampled twice.
            W[K.W_NEXT_SAMPLE] = max(W[K.W_NEXT_SAMPLE],
                                     math.ceil(self._t * W[K.W_SAMPLE_RATE] - 1e-9))
        K.init_mode(self._P, self._y, W)
        K.reset_accumulators(W, self._y, np.inf)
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
            The output produced before the failure is in the exception's ``output``.

        """
        if self._failure is not None:
            raise IntegrationError(f'the simulator failed before ({self._failure}); '
                                   'reset it to go on')
        t = float(t)
        if not math.isfinite(t):
            raise ConfigError(f'advance_to({t!r}): the time must be finite')
        if t < self._t:
            raise ConfigError(f'advance_to({t!r}): time cannot go back from {self._t!r}')
        rate = self._W[K.W_SAMPLE_RATE]
        n_expected = int((t - self._t) * rate) + 2 if rate > 0.0 else 0
        S = np.empty((min(max(n_expected, 2), 1 << 16), K.NS))
        E = np.empty((self._event_capacity, K.NE))
        sample_chunks: list[FloatArray] = []
        event_chunks: list[FloatArray] = []
        while True:
            if self._euler:
                status, ns, ne = K.advance_euler(self._P, self._y, self._W, t, S, E)
            else:
                status, ns, ne = K.advance_event(self._P, self._y, self._K, self._W, t, S,
                                                 E)
            if ns:
                sample_chunks.append(S[:ns].copy())
            if ne:
                event_chunks.append(E[:ne].copy())
            if status == K.DONE:
                break
            if status == K.EVENTS_FULL and self._event_capacity < (1 << 16):
                self._event_capacity *= 4
                E = np.empty((self._event_capacity, K.NE))
            if status < 0:
                self._t = float(self._W[K.W_T])
                self._failure = f'{_FAILURES[status]} at t = {self._t:.9g} s'
                output = _output(sample_chunks, event_chunks)
                error = IntegrationError(f'integration failed: {self._failure}')
                error.output = output  # type: ignore[attr-defined]
                raise error
        # The event kernel stops at t exactly; the Euler grid may be up to a step ahead.
        self._t = t
        return _output(sample_chunks, event_chunks)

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
        K.reset_accumulators(self._W, self._y, window_start)
        steps0 = self._W[K.W_STEPS]
        rejected0 = self._W[K.W_REJECTED]
        rhs0 = self._W[K.W_RHS]
        wall0 = time.perf_counter()
        output = self.advance_to(t_end)
        wall = time.perf_counter() - wall0
        W = self._W
        m1 = float(self._P[model.P_M1])
        extrema = RunExtrema(
            x_abs_max=float(W[K.W_XABS_MAX]),
            window_x_min=float(W[K.W_WIN_XMIN]),
            window_x_max=float(W[K.W_WIN_XMAX]),
            window_impacts=int(W[K.W_WIN_IMPACTS]),
            window_periods=(t_end - window_start) / period,
            impact_speed_max=float(W[K.W_VIMP_MAX]),
            window_damping_loss=(float(self._y[K.Y_DAMP]) - float(W[K.W_WIN_DAMP])) * m1,
            window_impact_loss=(float(W[K.W_LOSS_IMPACT]) - float(W[K.W_WIN_IMP])) * m1,
        )
        return RunResult(
            metrics=compute_metrics(extrema, self.params.with_overrides(
                {'excitation.amplitude': self.excitation[0],
                 'excitation.frequency': self.excitation[1]})),
            extrema=extrema, output=output, impacts=int(W[K.W_IMPACTS]),
            steps=int(W[K.W_STEPS] - steps0), rejected_steps=int(W[K.W_REJECTED] - rejected0),
            rhs_evaluations=int(W[K.W_RHS] - rhs0), contact_phases=int(W[K.W_CONTACTS]),
            wall_time=wall)


def _output(samples: list[FloatArray], events: list[FloatArray]) -> Output:
    s = np.concatenate(samples) if samples else _EMPTY_S
    e = np.concatenate(events) if events else _EMPTY_E
    return Output(Samples(s), ImpactEvents(e))


def run(params: Params, duration: float, *, steady_periods: int = 20,
        sample_rate: float = 0.0) -> RunResult:
    """Simulate ``params`` from its initial state for ``duration`` seconds."""
    return Simulator(params, sample_rate=sample_rate).run(duration,
                                                          steady_periods=steady_periods)
