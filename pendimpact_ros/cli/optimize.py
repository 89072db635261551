"""
``optimize``: the best absorber design for an optimization file, under its constraints.

Example: ``optimize config/designs/paper_single_speed_limit.yaml --out out/design``
"""

from __future__ import annotations

import argparse
import importlib.util
from pathlib import Path
import signal
import sys
import time
from types import FrameType
from typing import Sequence

from pendimpact_ros.cli import common as cli
from pendimpact_ros.core.errors import ConfigError
from pendimpact_ros.optimize import evaluate, history as hist, outputs, search
from pendimpact_ros.optimize import problem as prob
from pendimpact_ros.sweep import sweep as sw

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
                             f'{sw.default_jobs()} here)')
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
    if not (abs(low) < float('inf') and abs(high) < float('inf')):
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


def _optimize(prog: str, args: argparse.Namespace,
              front: tuple[float, float, int] | None) -> int:
    problem = prob.load_problem(args.file)
    if front is not None:
        _check_front(problem)
    if args.check:
        print(prob.describe(problem))
        return cli.EXIT_OK
    if not args.no_plots and importlib.util.find_spec('matplotlib') is None:
        raise ConfigError('the plots need matplotlib: install the plot extra, pip install '
                          "'pendimpact_ros[plot]', or pass --no-plots")
    signal.signal(signal.SIGTERM, _interrupt)
    hist.prepare_output(args.out, problem)
    history = hist.History(args.out / hist.HISTORY_FILE, problem.names)
    jobs = 1 if args.dask else (args.jobs if args.jobs is not None else sw.default_jobs())
    where = f'on the Dask cluster at {args.dask}' if args.dask else (
        f'{jobs} job{"s" if jobs > 1 else ""}')
    progress = search.Progress()
    start = time.monotonic()
    resumed = len(history)
    evaluator: search.Evaluator | None = None
    try:
        if jobs > 1:
            # Forked workers inherit the engine loaded here.
            sw.warm_up(problem.tasks(problem.base_design())[:1])
        with evaluate.open_executor(jobs, args.dask, timeout=args.connect_timeout) as pool:
            evaluator = search.Evaluator(problem, history, pool)

            def report(generation: int, best: search.Judged, done: int) -> None:
                rate = evaluator.computed / max(time.monotonic() - start, 1e-9) if (
                    evaluator is not None) else 0.0
                state = 'feasible' if best.feasible else f'violation {best.violation:.3g}'
                progress.show(f'{prog}: generation {generation}, {done} designs, best '
                              f'{problem.objective.column} = {best.objective:.5g} '
                              f'({state}), {rate:.1f} designs/s')

            optimum = search.optimize(problem, evaluator, on_generation=report)
            base = search.judge_design(problem, evaluator, problem.base_design())
            response = list(evaluate.evaluate_many(
                outputs.response_tasks(problem, optimum.best, base), pool))
            points: list[search.Optimum] = []
            bounds: list[float] = []
            if front is not None:
                bounds = search.front_bounds(*front)
                points = search.front(problem, evaluator, bounds, on_point=lambda b, o:
                                      progress.show(f'{prog}: front: limit {b:g} done'))
    except KeyboardInterrupt:
        progress.close()
        history.close()
        print(f'{prog}: interrupted after {len(history)} designs; they are in '
              f'{args.out / hist.HISTORY_FILE}: run the same command again to resume',
              file=sys.stderr)
        return cli.EXIT_INTERRUPTED
    finally:
        progress.close()
        history.close()
    wall = time.monotonic() - start
    outputs.write_best(args.out, optimum)
    outputs.write_result(args.out, optimum, base)
    outputs.write_response(args.out, problem, response)
    if front is not None:
        outputs.write_front(args.out, problem, bounds, points)
    plots = 0
    if not args.no_plots:
        plots = _plot(args.out, optimum, base, problem, bounds, points, history)
    computed = evaluator.computed if evaluator is not None else 0
    runs = computed * problem.runs_per_design
    rate = runs / wall if wall > 0 else 0.0
    before = f', {resumed} in the history before' if resumed else ''
    print(f'{prog}: {outputs.summary(optimum)}; {optimum.evaluations} designs judged, '
          f'{computed} computed ({runs} runs in {wall:.1f} s, {rate:.3g} runs/s, {where})'
          f'{before}; {args.out / outputs.RESULT_FILE}'
          + (f', {plots} plots' if plots else ''), file=sys.stderr)
    return cli.EXIT_OK


def _check_front(problem: prob.Problem) -> None:
    if not problem.constraints:
        raise ConfigError(f"{problem.path}: --front varies the first constraint's bound, "
                          'but the file has no constraints')
    first = problem.constraints[0]
    if first.low is not None and first.high is not None:
        raise ConfigError(f"{problem.path}: --front varies the first constraint's bound, "
                          f'but {first.metric} has both min and max: keep one')


def _plot(out: Path, optimum: search.Optimum, base: search.Judged, problem: prob.Problem,
          bounds: list[float], points: list[search.Optimum], history: hist.History) -> int:
    # matplotlib is imported only when plotting.
    from pendimpact_ros.optimize import plots
    written = [plots.plot_convergence(out, optimum, base),
               plots.plot_response(out, optimum, base)]
    if points:
        written.append(plots.plot_front(out, problem, bounds, points, history))
    return len(written)


if __name__ == '__main__':
    sys.exit(main())
