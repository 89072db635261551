"""
The Rerun views of a run: live from the node or ``simulate``, or replayed by ``review``.

What is shown (entity paths in brackets), all on one ``sim_time`` timeline:

* time series of the main mass, x [m], dx/dt [m/s], d2x/dt2 [m/s^2]
  (``/structure/x``, ``/structure/xd``, ``/structure/xdd``), of the force on it [N]
  (``/structure/force``), and of the absorber's angle [rad] or position [m] and its rate
  (``/absorber/s``, ``/absorber/sd``); each impact is a marked point on every one of them
  (``.../impacts``) and a line in the event log (``/events``, its text from
  :mod:`.event_text`);
* the phase map dx/dt against x (``/phase``), the paper's Figs. 5e and 6e, over the last
  :data:`~.layout.PHASE_PERIODS` excitation periods before the time cursor, impacts marked;
* an animated drawing of the mechanism (``/mechanism``, drawn by :mod:`.scene`): the
  wall, the spring and the damper, the main mass on its rail, the pendulum's rod and bob
  or the ball in its cavity, and the stops, to scale.

The layout the viewer opens on, and the series' entity paths, are :mod:`.layout`'s.

Rerun's 2D views draw y downwards; the drawing and the phase map are logged in physical
coordinates (y up) under an entity flipped by a static ``Transform3D(scale=[1, -1, 1])``.

Cost: samples are kept in numpy buffers and sent as columns (``send_columns``) at most
every :data:`SEND_INTERVAL` seconds of wall time, and the drawing is made at
:data:`FRAME_RATE` frames per simulated second, so a 1 kHz node keeps real time with the
viewer on. ``rr.log`` (about 25 us a call) is used only for rare events.

Sinks (``rerun.mode``): ``spawn`` starts a native viewer; ``connect`` streams to a viewer
at ``rerun.url`` (default ``rerun+http://127.0.0.1:9876/proxy``); ``serve`` hosts a gRPC
server that viewers connect to, on the loopback interface unless ``rerun.url`` names
another address (``HOST`` or ``HOST:PORT``); ``save`` writes ``rerun.path`` (.rrd).
"""

from __future__ import annotations

import math
from pathlib import Path
import sys
import time
from typing import Any, Mapping, Sequence
import uuid

import numpy as np
import numpy.typing as npt
from pendimpact_ros.core import records as R
from pendimpact_ros.core.errors import ConfigError, OutputExistsError
from pendimpact_ros.core.param_specs import RERUN_MODES
from pendimpact_ros.core.params import Params
from pendimpact_ros.core.records import ImpactEvents, Output, Samples
from pendimpact_ros.viz.event_text import (
    changed_parameters, describe, impact_line, start_line)
from pendimpact_ros.viz.layout import blueprint, compliant, SERIES, TIMELINE
from pendimpact_ros.viz.scene import (
    absorber_names, BLACK, BLUE, GREEN, GREY, LIGHT, ORANGE, RED, Scene, travel)
from pendimpact_ros.viz.viewer import viewer_executable
import rerun as rr

FloatArray = npt.NDArray[np.float64]

APPLICATION_ID = 'pendimpact'
#: Frames of the mechanism drawing per simulated second.
FRAME_RATE = 30.0
#: Longest wall time [s] samples wait in the buffers before they are sent.
SEND_INTERVAL = 0.1
#: Samples that make the buffers be sent whatever the wall time.
SEND_SAMPLES = 50_000
#: Default port of ``serve``: Rerun's own.
SERVE_PORT = 9876
#: The modes that open a view: every ``rerun.mode`` but ``off``.
MODES = tuple(mode for mode in RERUN_MODES if mode != 'off')


#: The sample columns the views use: what a log must give back for ``review`` (the
#: contact force is the engine's own: NaN in a log, where each contact's peak remains).
COLUMNS = tuple(sorted({column for _, column, _, _ in SERIES} | {R.S_T, R.S_CONTACT}))


def nice_step(extent: float) -> float:
    """Return a tick step of 1, 2 or 5 times a power of ten, 2 to 5 of them in ``extent``."""
    if not extent > 0.0 or not math.isfinite(extent):
        return 1.0
    power = 10.0 ** math.floor(math.log10(extent))
    for factor in (0.5, 1.0, 2.0, 5.0, 10.0):
        if extent / (factor * power) <= 5.0:
            return factor * power
    return 10.0 * power


def tick_text(value: float, step: float) -> str:
    """Return a tick label with as many decimals as the step needs."""
    decimals = max(0, -math.floor(math.log10(step) + 1e-9))
    text = f'{value:.{decimals}f}'
    return '0' if float(text) == 0.0 else text


def parse_serve_address(url: str) -> tuple[str, int]:
    """Return (bind address, port) for ``serve`` from ``rerun.url`` (default: loopback)."""
    text = url.strip()
    if '://' in text:
        text = text.split('://', 1)[1].split('/', 1)[0]
    if not text:
        return '127.0.0.1', SERVE_PORT
    host, sep, port = text.rpartition(':')
    if not sep or ']' in port:
        return text.strip('[]'), SERVE_PORT
    try:
        number = int(port)
    except ValueError:
        number = -1
    if not 0 <= number <= 65535:
        raise ConfigError(f'rerun.url = {url!r} is invalid for rerun.mode serve: allowed is '
                          'HOST or HOST:PORT with a port in [0, 65535]')
    return host.strip('[]') or '127.0.0.1', number


class Visualiser:
    """
    Rerun views of one run, fed with core outputs.

    Parameters
    ----------
    params
        The parameters the run starts with.
    mode
        One of :data:`MODES` (``rerun.mode`` without ``off``).
    url
        ``connect``: the viewer's address; ``serve``: the bind address (``rerun.url``).
    path
        ``save``: the .rrd file to write (``rerun.path``).
    overwrite
        ``save``: replace an existing file instead of refusing it.
    recording_id
        Rerun's recording id (default: a new UUID).
    spawn_port
        ``spawn``: the port of the viewer started.

    Raises
    ------
    ConfigError
        If the mode, url or path is invalid.
    OutputExistsError
        If the .rrd file exists and ``overwrite`` is false (a RecorderError).

    """

    def __init__(self, params: Params, *, mode: str, url: str = '', path: str = '',
                 overwrite: bool = False, recording_id: str | None = None,
                 spawn_port: int = 9876) -> None:
        if mode not in MODES:
            raise ConfigError(f'rerun.mode = {mode!r} is invalid: allowed is one of '
                              + ', '.join(repr(m) for m in RERUN_MODES))
        self.params = params
        self.mode = mode
        self.uri: str | None = None
        self._closed = False
        self._scene = Scene.of(params)
        self._blueprint = blueprint(params)
        self._rec = rr.RecordingStream(APPLICATION_ID,
                                       recording_id=recording_id or str(uuid.uuid4()))
        if mode == 'save':
            if not path:
                raise ConfigError('rerun.mode save needs rerun.path (an .rrd file)')
            target = Path(path)
            if target.exists() and not overwrite:
                raise OutputExistsError(target)
            self._rec.save(target, default_blueprint=self._blueprint)
        elif mode == 'connect':
            self._rec.connect_grpc(url or None, default_blueprint=self._blueprint)
            self.uri = url or 'rerun+http://127.0.0.1:9876/proxy'
        elif mode == 'serve':
            host, port = parse_serve_address(url)
            sink = rr.GrpcServerSink(bind_ip=host, port=port)
            self._rec.set_sinks(sink, default_blueprint=self._blueprint)
            self.uri = sink.uri
        else:
            # The viewer the installed SDK ships, found without PATH (viz/viewer.py).
            viewer = viewer_executable()
            if viewer is None:
                raise ConfigError('rerun.mode spawn: no Rerun viewer found (rerun-sdk ships '
                                  "one: pip install '.[viz]'); or view a saved .rrd")
            rr.spawn(port=spawn_port, default_blueprint=self._blueprint, recording=self._rec,
                     executable_path=viewer)
        self._buffer: list[FloatArray] = []
        self._impacts: list[FloatArray] = []
        self._buffered = 0
        self._last_send = time.monotonic()
        self._last_frame = -1
        self._phase_tail: FloatArray | None = None   # last (t, x, xd) drawn on the phase map
        self._previous: FloatArray | None = None     # last sample row sent
        self._episode: int | None = None
        self._started = False
        self._axes = (0.0, 0.0)   # the phase map's axis extents drawn: x [m], dx/dt [m/s]
        self._seen = (0.0, 0.0)   # the largest |x| [m] and |dx/dt| [m/s] drawn
        self._log_statics()

    # -- the sink interface of the node ------------------------------------------------

    def on_output(self, output: Output, params: Params, episode: int) -> None:
        """Take one core output (the node's sink interface)."""
        if params is not self.params and params != self.params:
            self._send()
            self._log_changes(output, params)
            self.params = params
            # The drawing follows what is in force (a pendulum length, a clearance).
            self._scene = Scene.of(params)
        if self._episode is not None and episode != self._episode:
            self._send()
            # A reset: the trajectory starts anew.
            self._phase_tail = None
            self._previous = None
            if len(output.samples):
                self.log_text(float(output.samples.t[0]), f'reset: episode {episode}')
        self._episode = episode
        self.log_output(output)

    def on_command(self, topic: str, message: Any, sim_time: float) -> None:
        """Note a command the node received in the event log."""
        self.log_text(sim_time, f'{topic}: {describe(message)}')

    def close(self) -> None:
        """Send what is left and close the sinks; calling it again does nothing."""
        if self._closed:
            return
        self._closed = True
        try:
            self._send()
            if self.mode == 'save' and min(self._axes) > 0.0:
                # A saved run opens with the phase map framed on its axes (the viewer's
                # own fit left it small); a live viewer keeps the layout its user has.
                x_end, xd_end = self._axes
                scale = max(self._axes)
                self._rec.send_blueprint(blueprint(self.params, phase_bounds=(
                    -x_end - 0.45 * scale, x_end + 0.5 * scale, -1.4 * xd_end,
                    1.2 * xd_end)))
            self._rec.flush()
        finally:
            self._rec.disconnect()

    # -- feeding it -------------------------------------------------------------------

    def log_output(self, output: Output) -> None:
        """Buffer the samples and impacts of ``output``; send them when due."""
        if self._closed:
            return
        if len(output.samples):
            if not self._started:
                self._started = True
                self._log_start(float(output.samples.t[0]))
            self._buffer.append(output.samples.data[:, COLUMNS])
            self._buffered += len(output.samples)
        if len(output.impacts):
            self._impacts.append(output.impacts.data)
        now = time.monotonic()
        if self._buffered >= SEND_SAMPLES or now - self._last_send >= SEND_INTERVAL:
            self._send()
            self._last_send = now

    def log_text(self, t: float, text: str, level: str = 'INFO') -> None:
        """Write one line in the event log at simulated time ``t`` [s]."""
        if self._closed:
            return
        self._rec.set_time(TIMELINE, duration=np.timedelta64(round(t * R.NS_PER_S), 'ns'))
        self._rec.log('/events', rr.TextLog(f'{t:.4f} s  {text}', level=level))

    def flush(self) -> None:
        """Send everything buffered now."""
        self._send()
        self._rec.flush()

    @property
    def pending(self) -> bool:
        """Tell whether samples or impacts wait in the buffers."""
        return bool(self._buffer or self._impacts)

    # -- what is sent -----------------------------------------------------------------

    def _log_statics(self) -> None:
        rec = self._rec
        s_name, sd_name = absorber_names(self.params.absorber_type)
        names = {'/absorber/s': s_name, '/absorber/sd': sd_name}
        for path, _, name, colour in SERIES:
            rec.log(path, rr.SeriesLines(colors=[colour], names=[names.get(path, name)],
                                         widths=[1.5]), static=True)
            rec.log(f'{path}/impacts', rr.SeriesPoints(colors=[RED], names=['impact'],
                                                       markers=['cross'], marker_sizes=[4.0]),
                    static=True)
        flip = rr.Transform3D(scale=[1.0, -1.0, 1.0])
        rec.log('/mechanism/scene', flip, static=True)
        rec.log('/phase/map', flip, static=True)
        for name, archetype in self._scene.static().items():
            rec.log(f'/mechanism/scene/{name}', archetype, static=True)
        if compliant(self.params):
            # MinMax: a contact lasts a few samples, which the plot's default average
            # over the samples of a pixel flattens.
            rec.log('/contact/force', rr.SeriesLines(
                colors=[GREEN], names=['contact force'], widths=[1.5],
                aggregation_policy='MinMax'), static=True)
            rec.log('/contact/force/peaks', rr.SeriesPoints(
                colors=[RED], names=['peak of a contact'], markers=['cross'],
                marker_sizes=[4.0]), static=True)

    def _log_axes(self, x_reach: float, xd_reach: float) -> None:
        """
        Draw the phase map's axes, ticks and grid to cover |x| <= x_reach, |dx/dt| <= xd_reach.

        Static, so that they stay whatever the time cursor; drawn again (replacing them)
        when the motion outgrows them.
        """
        x_step, xd_step = nice_step(x_reach), nice_step(xd_reach)
        x_end = x_step * max(1.0, math.ceil(x_reach / x_step - 1e-9))
        xd_end = xd_step * max(1.0, math.ceil(xd_reach / xd_step - 1e-9))
        if (x_end, xd_end) == self._axes:
            return
        self._axes = (x_end, xd_end)
        xs = np.arange(-x_end, x_end + 0.5 * x_step, x_step)
        xds = np.arange(-xd_end, xd_end + 0.5 * xd_step, xd_step)
        grid = ([[[x, -xd_end], [x, xd_end]] for x in xs]
                + [[[-x_end, v], [x_end, v]] for v in xds])
        # Sizes in the data's units: the view scales x and dx/dt alike.
        scale = max(x_end, xd_end)
        rec = self._rec
        rec.log('/phase/map/grid', rr.LineStrips2D(
            grid, colors=[(225, 225, 225)], radii=[0.002 * scale], draw_order=-10.0),
            static=True)
        rec.log('/phase/map/axes', rr.LineStrips2D(
            [[[-x_end, 0.0], [x_end, 0.0]], [[0.0, -xd_end], [0.0, xd_end]]],
            colors=[GREY], radii=[0.004 * scale], draw_order=-5.0), static=True)
        frame = [[-x_end, -xd_end], [x_end, -xd_end], [x_end, xd_end], [-x_end, xd_end],
                 [-x_end, -xd_end]]
        rec.log('/phase/map/frame', rr.LineStrips2D(
            [frame], colors=[LIGHT], radii=[0.003 * scale], draw_order=-5.0), static=True)
        # Labels outside the frame, as a plot has them: x below it, dx/dt left of it;
        # at most two a side, Rerun's labels being large in a small view.
        x_marks = _marks(xs, x_step)
        xd_marks = _marks(xds, xd_step)
        ticks = ([(x, -1.12 * xd_end) for x in x_marks]
                 + [(-x_end - 0.1 * scale, v) for v in xd_marks])
        labels = ([tick_text(x, x_step) for x in x_marks]
                  + [tick_text(v, xd_step) for v in xd_marks])
        rec.log('/phase/map/ticks', rr.Points2D(
            ticks, labels=labels, show_labels=True, radii=[0.0], colors=[GREY]), static=True)
        rec.log('/phase/map/titles', rr.Points2D(
            [(x_end + 0.2 * scale, 0.0), (0.0, 1.1 * xd_end)], labels=['x [m]', 'dx/dt [m/s]'],
            show_labels=True, radii=[0.0], colors=[BLACK]), static=True)

    def _grow_axes(self, x: FloatArray, xd: FloatArray) -> None:
        # The axes cover all the motion seen so far (the transient included).
        seen = (max(self._seen[0], float(np.max(np.abs(x)))),
                max(self._seen[1], float(np.max(np.abs(xd)))))
        if math.isfinite(seen[0]) and math.isfinite(seen[1]):
            self._seen = seen
            self._log_axes(*seen)

    def _phase_scale(self) -> float:
        # The phase map's lines and markers are sized by its axes, once there are any.
        return max(self._axes) if max(self._axes) > 0.0 else travel(self.params)

    def _log_changes(self, output: Output, params: Params) -> None:
        """Write the parameters that changed in the event log, with their old values."""
        changed = changed_parameters(self.params, params)
        if not changed:
            return
        if len(output.samples):
            t = float(output.samples.t[0])
        elif len(output.impacts):
            t = float(output.impacts.t[0])
        else:
            return
        self.log_text(t, 'set ' + ', '.join(changed))

    def _log_start(self, t: float) -> None:
        # Temporal, not static: static data on an entity hides all its temporal data.
        self.log_text(t, start_line(self.params))

    def _send(self) -> None:
        if not self._buffer and not self._impacts:
            return
        samples = np.concatenate(self._buffer) if self._buffer else np.empty((0, len(COLUMNS)))
        impacts = np.concatenate(self._impacts) if self._impacts else np.empty((0, R.NE))
        self._buffer.clear()
        self._impacts.clear()
        self._buffered = 0
        col = {c: i for i, c in enumerate(COLUMNS)}
        if len(samples):
            times = rr.TimeColumn(TIMELINE, duration=_ns(samples[:, col[R.S_T]]))
            for path, column, _, _ in SERIES:
                self._rec.send_columns(path, indexes=[times],
                                       columns=rr.Scalars.columns(
                                           scalars=samples[:, col[column]]))
            if compliant(self.params):
                force = self._contact_force(samples[:, col[R.S_CONTACT]])
                self._rec.send_columns('/contact/force', indexes=[times],
                                       columns=rr.Scalars.columns(scalars=force))
            self._draw(samples, col)
        if len(impacts):
            self._mark(impacts, samples, col)
        if len(samples):
            self._previous = samples[-1]

    def _contact_force(self, contact: FloatArray) -> FloatArray:
        # The sample column is the generalized force: a torque on the pendulum, which
        # the bob takes at the distance l (docs/contact.md); a force on the ball.
        scale = (self.params.pendulum_length
                 if self.params.absorber_type in ('single', 'double') else 1.0)
        force: FloatArray = np.abs(contact) / scale
        return force

    def _draw(self, samples: FloatArray, col: Mapping[int, int]) -> None:
        t = samples[:, col[R.S_T]]
        frame = np.floor(t * FRAME_RATE + 1e-9).astype(np.int64)
        # The first sample of each new frame.
        new = np.ones(len(t), dtype=bool)
        new[1:] = frame[1:] != frame[:-1]
        new &= frame > self._last_frame
        picks = np.flatnonzero(new)
        if len(picks) == 0:
            return
        self._last_frame = int(frame[picks[-1]])
        x = samples[picks, col[R.S_X]]
        s = samples[picks, col[R.S_S]]
        times = rr.TimeColumn(TIMELINE, duration=_ns(t[picks]))
        scene = self._scene
        parts = scene.frames(x, s)
        n = len(picks)
        h = scene.height
        send = self._rec.send_columns
        send('/mechanism/scene/mass', indexes=[times], columns=rr.Boxes2D.columns(
            centers=parts['mass'], half_sizes=np.tile([0.5 * scene.width, 0.5 * h], (n, 1)),
            colors=np.tile(BLUE, (n, 1))))
        send('/mechanism/scene/spring', indexes=[times], columns=rr.LineStrips2D.columns(
            strips=parts['spring'], colors=np.tile(GREY, (n, 1)),
            radii=np.full(n, 0.012 * h)))
        send('/mechanism/scene/damper', indexes=[times], columns=rr.LineStrips2D.columns(
            strips=[s for pair in parts['damper'] for s in pair],
            colors=np.tile(GREY, (2 * n, 1)),
            radii=np.full(2 * n, 0.012 * h)).partition([2] * n))
        if 'bob' in parts:
            radius = scene.bob_radius
            if 'rod' in parts:
                send('/mechanism/scene/rod', indexes=[times], columns=rr.LineStrips2D.columns(
                    strips=parts['rod'], colors=np.tile(BLACK, (n, 1)),
                    radii=np.full(n, 0.2 * radius)))
            send('/mechanism/scene/bob', indexes=[times], columns=rr.Points2D.columns(
                positions=parts['bob'], radii=np.full(n, radius),
                colors=np.tile(ORANGE, (n, 1))))
        if 'stops' in parts:
            per_frame = len(scene.stops)
            send('/mechanism/scene/stops', indexes=[times], columns=rr.LineStrips2D.columns(
                strips=[s for frame_stops in parts['stops'] for s in frame_stops],
                colors=np.tile(BLACK, (n * per_frame, 1)),
                radii=np.tile([0.5 * bar.thickness for bar in scene.stops], n),
            ).partition([per_frame] * n))
        self._phase(samples, col, picks)

    def _phase(self, samples: FloatArray, col: Mapping[int, int],
               picks: npt.NDArray[np.intp]) -> None:
        # One strip per frame: the samples since the frame before, so that the trail up
        # to the time cursor is complete however the samples were batched.
        points = samples[:, [col[R.S_T], col[R.S_X], col[R.S_XD]]]
        if self._phase_tail is not None:
            points = np.vstack([self._phase_tail[None, :], points])
            picks = picks + 1
            starts = np.concatenate([[0], picks[:-1]])
        else:
            starts = np.concatenate([[picks[0]], picks[:-1]])
        self._grow_axes(points[:, 1], points[:, 2])
        strips = [points[a:b + 1, 1:] for a, b in zip(starts, picks)]
        keep = [i for i, strip in enumerate(strips) if len(strip) >= 2]
        if keep:
            times = rr.TimeColumn(TIMELINE, duration=_ns(points[picks[keep], 0]))
            amplitude = self._phase_scale()
            self._rec.send_columns('/phase/map/trajectory', indexes=[times],
                                   columns=rr.LineStrips2D.columns(
                                       strips=[strips[i] for i in keep],
                                       colors=np.tile(BLUE, (len(keep), 1)),
                                       radii=np.full(len(keep), 0.006 * amplitude)))
        self._phase_tail = points[picks[-1]]

    def _mark(self, impacts: FloatArray, samples: FloatArray, col: Mapping[int, int]) -> None:
        events = ImpactEvents(impacts)
        t = events.t
        times = rr.TimeColumn(TIMELINE, duration=_ns(t))
        # Between samples the markers of the smooth series are interpolated; x and s are
        # the impact's own.
        known = samples
        if self._previous is not None:
            known = np.vstack([self._previous[None, :], samples])
        values: dict[int, FloatArray] = {
            R.S_X: impacts[:, R.E_X], R.S_S: impacts[:, R.E_S]}
        for _, column, _, _ in SERIES:
            if column not in values:
                values[column] = (np.interp(t, known[:, col[R.S_T]], known[:, col[column]])
                                  if len(known) else np.full(len(t), np.nan))
        for path, column, _, _ in SERIES:
            self._rec.send_columns(f'{path}/impacts', indexes=[times],
                                   columns=rr.Scalars.columns(scalars=values[column]))
        amplitude = self._phase_scale()
        self._rec.send_columns('/phase/map/impacts', indexes=[times],
                               columns=rr.Points2D.columns(
                                   positions=np.stack([values[R.S_X], values[R.S_XD]], axis=1),
                                   colors=np.tile(RED, (len(t), 1)),
                                   radii=np.full(len(t), 0.012 * amplitude)))
        if compliant(self.params):
            self._rec.send_columns('/contact/force/peaks', indexes=[times],
                                   columns=rr.Scalars.columns(scalars=events.force_max))
        # From the columns, not ImpactEvent objects: a log read back by ``review`` has
        # NaN in the engine's own columns (the stop index among them).
        rows = zip(events.stop.tolist(), events.v_before.tolist(), events.v_after.tolist(),
                   events.energy_lost.tolist(), events.duration.tolist(),
                   events.force_max.tolist(), events.penetration_max.tolist())
        lines = [f'{when:.4f} s  ' + impact_line(int(stop), before, after, lost, duration,
                                                 force, depth)
                 for when, (stop, before, after, lost, duration, force, depth)
                 in zip(t.tolist(), rows)]
        self._rec.send_columns('/events', indexes=[times], columns=rr.TextLog.columns(
            text=lines, level=['INFO'] * len(lines)))


def _marks(values: FloatArray, step: float) -> list[float]:
    # 0 and the ends, and between them only when a side has two ticks or fewer.
    end = float(np.max(np.abs(values)))
    per_side = round(end / step)
    return [float(v) for v in values
            if per_side <= 2 or abs(v) < 0.5 * step or abs(abs(v) - end) < 0.5 * step]


def _ns(seconds: FloatArray) -> npt.NDArray[np.timedelta64]:
    return np.rint(np.asarray(seconds) * R.NS_PER_S).astype(np.int64).astype('timedelta64[ns]')


def from_params(params: Params, *, overwrite: bool = False) -> Visualiser | None:
    """Return the visualiser ``rerun.*`` asks for, or None for ``rerun.mode: off``."""
    mode = str(params['rerun.mode'])
    if mode == 'off':
        return None
    return Visualiser(params, mode=mode, url=str(params['rerun.url']),
                      path=str(params['rerun.path']), overwrite=overwrite)


class _ChildView:
    """The live view's end in a process of its own (pendimpact_ros.sinks.worker)."""

    def __init__(self, flat: Mapping[str, Any], overwrite: bool) -> None:
        self._params = Params(flat)
        view = from_params(self._params, overwrite=overwrite)
        if view is None:
            raise ConfigError('rerun.mode is off: there is no view to run')
        self.view = view
        if view.uri is not None:
            print(f'pendimpact_ros: Rerun view ({view.mode}) at {view.uri}', file=sys.stderr)

    def handle(self, items: Sequence[tuple[Any, ...]]) -> None:
        for item in items:
            if item[0] == 'output':
                _, samples, impacts, flat, episode = item
                if flat is not None:
                    self._params = Params(flat)
                self.view.on_output(Output(Samples(samples), ImpactEvents(impacts)),
                                    self._params, episode)
            else:
                _, topic, message, t = item
                self.view.on_command(topic, message, t)

    def timeout(self) -> float | None:
        # Samples still buffered go out when the node is quiet (paused) too.
        return SEND_INTERVAL if self.view.pending else None

    def tick(self) -> None:
        self.view.flush()

    def close(self) -> None:
        self.view.close()


def open_child(flat: Mapping[str, Any], overwrite: bool) -> _ChildView:
    """Build the view of ``rerun.*`` in its own process (pendimpact_ros.sinks.factory)."""
    return _ChildView(flat, overwrite)
