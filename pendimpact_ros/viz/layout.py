"""
The layout the viewer opens on, and the entities it is made of.

Apart from :mod:`.visualiser`, which sends the data, because the layout is a pure
function of the parameters: the visualiser gives it to the viewer when it opens a sink
and again, framed on the motion, when a saved run closes; the series' entity paths are
here too, the one list both the data and the views are laid out by.
"""

from __future__ import annotations

from pendimpact_ros.core import records as R
from pendimpact_ros.core.params import Params
from pendimpact_ros.viz.scene import absorber_names, BLUE, ORANGE, PURPLE, Scene
import rerun.blueprint as rrb
import rerun.blueprint.components as rrbe

#: The timeline everything is logged on: the simulated time.
TIMELINE = 'sim_time'
#: The phase map shows this many excitation periods before the time cursor.
PHASE_PERIODS = 10

#: The series: entity, sample column, display name, colour.
SERIES = (
    ('/structure/x', R.S_X, 'x [m]', BLUE),
    ('/structure/xd', R.S_XD, 'dx/dt [m/s]', BLUE),
    ('/structure/xdd', R.S_XDD, 'd2x/dt2 [m/s^2]', BLUE),
    ('/structure/force', R.S_FORCE, 'force [N]', PURPLE),
    ('/absorber/s', R.S_S, 's', ORANGE),
    ('/absorber/sd', R.S_SD, 'ds/dt', ORANGE),
)


def compliant(params: Params) -> bool:
    """Tell whether ``params`` have compliant contacts (a contact force panel to show)."""
    return str(params['model.contact']) != 'rigid'


def blueprint(params: Params, phase_bounds: tuple[float, float, float, float] | None = None,
              ) -> rrb.Blueprint:
    """
    Return the layout the viewer opens on: series, phase map, mechanism, events.

    ``phase_bounds`` (x_min, x_max, xd_min, xd_max), if given, frames the phase map; else
    the viewer fits it to what it holds.
    """
    scene = Scene.of(params)
    s_name, sd_name = absorber_names(params.absorber_type)
    titles = {'/structure/x': 'main mass x [m]', '/structure/xd': 'velocity dx/dt [m/s]',
              '/structure/xdd': 'acceleration d2x/dt2 [m/s^2]',
              '/structure/force': 'force on the main mass [N]', '/absorber/s': s_name,
              '/absorber/sd': sd_name}
    window = PHASE_PERIODS * params.excitation_period
    # The series and the phase map show the same stretch of time, up to the cursor.
    recent = rrb.VisibleTimeRange(
        TIMELINE, start=rrb.TimeRangeBoundary.cursor_relative(seconds=-window),
        end=rrb.TimeRangeBoundary.cursor_relative())
    hidden = rrb.PlotLegend(visible=False)
    series = {path: rrb.TimeSeriesView(origin=path, name=titles[path], plot_legend=hidden,
                                       time_ranges=recent)
              for path, _, _, _ in SERIES}
    # Flipped (y up) like the drawing: its y range is given negated.
    bounds = (None if phase_bounds is None else rrb.VisualBounds2D(
        x_range=[phase_bounds[0], phase_bounds[1]],
        y_range=[-phase_bounds[3], -phase_bounds[2]]))
    phase = rrb.Spatial2DView(origin='/phase', name='phase map dx/dt(x)',
                              background=[255, 255, 255], time_ranges=recent,
                              visual_bounds=bounds)
    # The drawing is flipped (y up): its y range is given negated.
    mechanism = rrb.Spatial2DView(
        origin='/mechanism', name='mechanism', background=[255, 255, 255],
        visual_bounds=rrb.VisualBounds2D(x_range=list(scene.x_range),
                                         y_range=[-scene.y_range[1], -scene.y_range[0]]))
    # The body alone, which says its time: a time column cut it short, and was cut itself.
    events = rrb.TextLogView(origin='/events', name='events', columns=rrb.TextLogColumns(
        timeline_columns=[rrbe.TimelineColumn(TIMELINE, visible=False)],
        text_log_columns=[rrbe.TextLogColumn(kind, visible=kind == 'Body')
                          for kind in ('EntityPath', 'LogLevel', 'Body')]))
    middle = [series['/absorber/s'], series['/absorber/sd']]
    if compliant(params):
        middle.append(rrb.TimeSeriesView(
            origin='/contact', name='contact force at the contact point [N]',
            plot_legend=hidden, time_ranges=recent))
    return rrb.Blueprint(
        rrb.Horizontal(
            # The force panel taller: its y range (2 P0, 1 N in the paper) needs the
            # height for the plot's ticks of 0.1 to be labelled.
            rrb.Vertical(series['/structure/x'], series['/structure/xd'],
                         series['/structure/xdd'], series['/structure/force'],
                         row_shares=[1, 1, 1, 1.5]),
            rrb.Vertical(*middle, events, row_shares=[1] * len(middle) + [1.3]),
            rrb.Vertical(mechanism, phase),
            column_shares=[3, 3, 3]),
        rrb.TimePanel(state='collapsed'),
        rrb.SelectionPanel(state='collapsed'),
        rrb.BlueprintPanel(state='collapsed'),
        collapse_panels=True)
