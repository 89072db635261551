"""
``optimize``: the best absorber design for an optimization file, under its constraints.

Example: ``optimize config/designs/paper_single_speed_limit.yaml --out out/design``
"""

from __future__ import annotations

import argparse
import dataclasses
import math
from pathlib import Path
import signal
import sys
import time
from types import FrameType
from typing import Sequence

from pendimpact_ros.cli import common as cli
from pendimpact_ros.cli import extras
from pendimpact_ros.core.errors import ConfigError
from pendimpact_ros.optimize import evaluate, history as hist, outputs, search
from pendimpact_ros.optimize import problem as prob
from pendimpact_ros.sweep.backends import default_jobs
from pendimpact_ros.sweep.tasks import Outcome, warm_up

DESCRIPTION = """\
Search the design variables of an optimization file (`vary`, with bounds) for the best
value of its objective (`minimize` or `maximize` a metric of `simulate`, reduced max,
mean or min over the load cases of `over`) under its `constraints`, by differential
evolution from `seed` within `budget` designs. Writes into DIR:

  best.yaml      the best design as a parameter file (sim, simulate and sweep load it)
  result.json    best, objective, constraints, feasible, evaluations, seed, ...
  history.csv    every design evaluated with its metrics (max, mean, min over its runs)
  response.csv   the runs of the best design, the base design and the bare structure
  *.png          convergence, response over the load cases, and the front (--front)

history.csv is also the cache: run the same command again and an interrupted
optimization resumes, computing nothing twice; the answer does not depend on --jobs.

exit codes: 0 ok (an infeasible problem is an answer: result.json says feasible: false),
2 invalid input (nothing ran), 1 the optimization could not go on, 130 interrupted"""


def build_parser(prog: str) -> cli.ArgumentParser:
    """Return the argument parser of ``optimize``."""
    parser = cli.ArgumentParser(prog=prog, description=DESCRIPTION)
    parser.add_argument('file', metavar='FILE', help='optimization file (YAML), e.g. '
                        'config/designs/paper_single_speed_limit.yaml')
    parser.add_argument('--out', required=True, type=Path, metavar='DIR',
                        help='output folder; an existing one of the same problem resumes')
    parser.add_argument('--jobs', '-j', type=int, default=None, metavar='N',
                        help='local worker processes (default: all cores, '
                             f'{default_jobs()} here)')
    parser.add_argument('--dask', metavar='ADDRESS',
                        help='run the designs on a Dask cluster, e.g. '
                             'tcp://127.0.0.1:8786, instead of local processes')
    parser.add_argument('--connect-timeout', type=float, default=10.0, metavar='S',
                        help='seconds to wait for the Dask scheduler (default: %(default)s)')
    parser.add_argument('--front', metavar='LO:HI:STEPS',
                        help="also optimize for STEPS values of the first constraint's "
                             'bound from LO to HI (the trade-off front: front.csv, '
                             'front.png)')
    parser.add_argument('--no-plots', action='store_true', help='write no PNGs')
    parser.add_argument('--check', action='store_true',
                        help='validate FILE, say what would run, and stop')
    return parser


def parse_front(text: str) -> tuple[float, float, int]:
    """Read ``LO:HI:STEPS``; raise ValueError with the reason."""
    parts = text.split(':')
    if len(parts) != 3:
        raise ValueError(f'--front {text}: expected LO:HI:STEPS, e.g. 4:10:7')
    try:
        low, high = float(parts[0]), float(parts[1])
        steps = int(parts[2])
    except ValueError:
        raise ValueError(f'--front {text}: LO and HI are numbers, STEPS an integer') from None
    if not (math.isfinite(low) and math.isfinite(high)):
        raise ValueError(f'--front {text}: LO and HI must be finite')
    if steps < 1 or (steps > 1 and low == high):
        raise ValueError(f'--front {text}: STEPS must be >= 1, and LO != HI for more '
                         'than one')
    return low, high, steps


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``optimize`` / ``pendimpact-optimize``."""
    prog = cli.program_name('optimize')
    parser = build_parser(prog)
    args = parser.parse_args(argv)
    if args.jobs is not None and args.dask:
        parser.error('--jobs is for local workers (a Dask cluster has its own)')
    if args.jobs is not None and args.jobs < 1:
        parser.error(f'--jobs {args.jobs}: allowed is an integer >= 1')
    front = None
    if args.front is not None:
        try:
            front = parse_front(args.front)
        except ValueError as exc:
            parser.error(str(exc))
    return cli.run_main(prog, lambda: _optimize(prog, args, front))


def _interrupt(signum: int, frame: FrameType | None) -> None:
    # SIGTERM (a batch system, `kill`) stops like Ctrl-C: the history is kept.
    raise KeyboardInterrupt


@dataclasses.dataclass(frozen=True)
class _Found:
    """What the searches of one invocation found, and what it cost."""

    optimum: search.Optimum
    base: search.Judged
    response: list[list[Outcome]]
    bounds: list[float]
    points: list[search.Optimum]
    computed: int
    wall_time: float


def _optimize(prog: str, args: argparse.Namespace,
              front: tuple[float, float, int] | None) -> int:
    problem = prob.load_problem(args.file)
    if front is not None:
        _check_front(problem)
    if args.check:
        print(prob.plan(problem))
        return cli.EXIT_OK
    extras.require('optimize', 'optimize')
    if args.dask:
        extras.require('--dask', 'dask')
    if not args.no_plots:
        extras.require(extras.PLOTS, 'plot')
    signal.signal(signal.SIGTERM, _interrupt)
    jobs = 1 if args.dask else (args.jobs if args.jobs is not None else default_jobs())
    where = f'on the Dask cluster at {args.dask}' if args.dask else (
        f'{jobs} job{"s" if jobs > 1 else ""}')
    # The scheduler is reached, and the folder checked, before anything is written.
    with evaluate.open_executor(jobs, args.dask, timeout=args.connect_timeout) as pool:
        hist.prepare_output(args.out, problem)
        history = hist.History(args.out / hist.HISTORY_FILE, problem.names)
        resumed = len(history)
        try:
            if jobs > 1:
                # The local workers fork at the first design: they inherit the engine.
                warm_up(problem.tasks(problem.base_design())[:1])
            found = _search(prog, problem, history, pool, front)
        except KeyboardInterrupt:
            history.close()
            print(f'{prog}: interrupted after {len(history)} designs; they are in '
                  f'{args.out / hist.HISTORY_FILE}: run the same command again to resume',
                  file=sys.stderr)
            return cli.EXIT_INTERRUPTED
        finally:
            history.close()
    optimum = found.optimum
    outputs.write_best(args.out, optimum)
    outputs.write_result(args.out, optimum, found.base)
    outputs.write_response(args.out, problem, found.response)
    if front is not None:
        outputs.write_front(args.out, problem, found.bounds, found.points)
    plots = 0 if args.no_plots else _plot(args.out, found, history)
    runs = found.computed * problem.runs_per_design
    rate = runs / found.wall_time if found.wall_time > 0 else 0.0
    before = f', {resumed} in the history before' if resumed else ''
    searches = (f' (and {len(found.points)} searches of the front, '
                f'{args.out / outputs.FRONT_FILE})' if front is not None else '')
    print(f'{prog}: {outputs.summary(optimum)}; {optimum.evaluations} designs judged'
          f'{searches}, {found.computed} computed ({runs} runs in {found.wall_time:.1f} s, '
          f'{rate:.3g} runs/s, {where}){before}; {args.out / outputs.RESULT_FILE}'
          + (f', {plots} plots' if plots else ''), file=sys.stderr)
    return cli.EXIT_OK


def _search(prog: str, problem: prob.Problem, history: hist.History,
            pool: evaluate.Executor | None, front: tuple[float, float, int] | None) -> _Found:
    """Run the search (and the front), the base design and the response runs."""
    progress = search.Progress()
    start = time.monotonic()
    evaluator = search.Evaluator(problem, history, pool)

    def report(generation: int, best: search.Judged, done: int) -> None:
        rate = evaluator.computed / max(time.monotonic() - start, 1e-9)
        state = 'feasible' if best.feasible else f'violation {best.violation:.3g}'
        progress.show(f'{prog}: generation {generation}, {done} designs, best '
                      f'{problem.objective.column} = {best.objective:.5g} ({state}), '
                      f'{rate:.1f} designs/s')

    try:
        optimum = search.optimize(problem, evaluator, on_generation=report)
        base = search.judge_design(problem, evaluator, problem.base_design())
        response = list(evaluate.evaluate_many(
            outputs.response_tasks(problem, optimum.best, base), pool))
        bounds = search.front_bounds(*front) if front is not None else []
        points = search.front(problem, evaluator, bounds, on_point=lambda bound, _: (
            progress.show(f'{prog}: front: the limit {bound:g} is done')))
    finally:
        progress.close()
    return _Found(optimum, base, response, bounds, points, evaluator.computed,
                  time.monotonic() - start)


def _check_front(problem: prob.Problem) -> None:
    if not problem.constraints:
        raise ConfigError(f"{problem.path}: --front varies the first constraint's bound, "
                          'but the file has no constraints')
    first = problem.constraints[0]
    if first.low is not None and first.high is not None:
        raise ConfigError(f"{problem.path}: --front varies the first constraint's bound, "
                          f'but {first.metric} has both min and max: keep one')


def _plot(out: Path, found: _Found, history: hist.History) -> int:
    # matplotlib is imported only when plotting.
    from pendimpact_ros.optimize import plots

    written = [plots.plot_convergence(out, found.optimum, found.base),
               plots.plot_response(out, found.optimum, found.base)]
    if found.points:
        written.append(plots.plot_front(out, found.optimum.problem, found.bounds,
                                        found.points, history, found.base))
    return len(written)


if __name__ == '__main__':
    sys.exit(main())
