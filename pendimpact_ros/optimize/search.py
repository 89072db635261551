"""
The search: scipy's differential evolution over the design variables, under constraints.

Why differential evolution, and how the constraints are handled
---------------------------------------------------------------
The metrics of an impact system are not smooth in the design (a_ss and the impact
speed jump where the motion changes its impacts per period, see the Fig. 7 sweep), so a
gradient method has nothing to hold on to; differential evolution (Storn & Price, J.
Global Optim. 11, 1997) needs only comparisons and searches the whole box. It runs with
``updating='deferred'``: a whole generation of trial designs is judged at once, through
scipy's ``workers`` map, which hands them to :meth:`Evaluator.results`: their runs go
to the workers in parallel, and every design into the cache. The random numbers are
drawn in this process only, from ``seed``, so the designs asked for (and the answer) do
not depend on ``--jobs``.

One simulation of a design gives all its metrics, objective and constraints alike, but
scipy evaluates a ``NonlinearConstraint`` design by design in this process, before the
objective and outside the ``workers`` map. So the constraints go into the one scalar that
scipy compares, by the feasibility rules of Deb (Comput. Methods Appl. Mech. Engrg. 186,
2000): a feasible design beats an infeasible one; of two feasible ones the better
objective wins; of two infeasible ones the smaller total violation. The scalar
(:func:`energy`) is ``f / (1 + |f|)`` in (-1, 1) for a feasible design with objective f
(negated to maximize), a strictly increasing map, and ``1 + violation`` for an infeasible
one, so the rules hold exactly, with no penalty weight to tune, and the answer is never
a violating design when a feasible one was seen. A design whose run failed is worse than
all of them. The early stop (``tol``) is scipy's criterion applied to the objective
values themselves, once every member of the population is feasible.
"""

from __future__ import annotations

import dataclasses
import math
import sys
from typing import Any, Callable, IO, Iterable, Sequence

import numpy as np
from pendimpact_ros.optimize.evaluate import DesignResult, evaluate_many, Executor
from pendimpact_ros.optimize.evaluate import reduce_outcomes
from pendimpact_ros.optimize.history import History
from pendimpact_ros.optimize.problem import Design, Problem

#: The scalar of a design whose runs failed: worse than any feasible or infeasible one,
#: yet finite, so that scipy's statistics of the population stay defined.
FAILED_ENERGY = 1e150


@dataclasses.dataclass(frozen=True)
class Judged:
    """
    A design judged against a problem's goal and constraints.

    ``objective`` and ``constraints`` (metric -> value) are the reduced metrics (nan
    when the design failed), ``violation`` the total relative violation.
    """

    design: Design
    result: DesignResult
    objective: float
    constraints: dict[str, float]
    violation: float
    feasible: bool
    energy: float


def judge(problem: Problem, design: Design, result: DesignResult) -> Judged:
    """Judge a design's result against ``problem``."""
    nan = math.nan
    if not result.ok:
        return Judged(design, result, nan, {c.metric: nan for c in problem.constraints},
                      math.inf, False, FAILED_ENERGY)
    objective = result.values[problem.objective.column]
    constraints = {c.metric: result.values[c.column] for c in problem.constraints}
    if math.isnan(objective) or any(math.isnan(v) for v in constraints.values()):
        return Judged(design, result, objective, constraints, math.inf, False, FAILED_ENERGY)
    violation = sum(c.violation(constraints[c.metric]) for c in problem.constraints)
    return Judged(design, result, objective, constraints, violation, violation == 0.0,
                  energy(problem, objective, violation))


def energy(problem: Problem, objective: float, violation: float) -> float:
    """Return the scalar differential evolution compares (see the module docstring)."""
    if violation > 0.0:
        return 1.0 + violation
    f = objective if problem.objective.sense == 'minimize' else -objective
    return f / (1.0 + abs(f))


class Progress:
    """A one-line progress report on a terminal: designs, best so far, rate."""

    def __init__(self, stream: IO[str] | None = None, live: bool | None = None) -> None:
        self.stream = stream if stream is not None else sys.stderr
        self.live = self.stream.isatty() if live is None else live
        self._drawn = False

    def show(self, text: str) -> None:
        """Redraw the line with ``text``."""
        if self.live:
            self.stream.write('\r' + text + '\x1b[K')
            self.stream.flush()
            self._drawn = True

    def close(self) -> None:
        """Clear the line, leaving it to the caller's final message."""
        if self._drawn:
            self.stream.write('\r\x1b[K')
            self.stream.flush()
            self._drawn = False


class Evaluator:
    """
    The cache of designs in front of the workers.

    Parameters
    ----------
    problem
        Gives the runs of a design (its goal and bounds do not matter here).
    history
        The cache, read from and appended to ``history.csv``.
    executor
        Where the runs go (:func:`~pendimpact_ros.optimize.evaluate.open_executor`).

    """

    def __init__(self, problem: Problem, history: History,
                 executor: Executor | None) -> None:
        self.problem = problem
        self.history = history
        self.executor = executor
        self.computed = 0
        self._labels = problem.run_labels()

    def results(self, designs: Iterable[Design]) -> list[DesignResult]:
        """Return the results of ``designs``, computing (in parallel) those not cached."""
        designs = list(designs)
        missing = list(dict.fromkeys(d for d in designs if self.history.get(d) is None))
        if missing:
            chunks = [self.problem.tasks(design) for design in missing]
            try:
                for design, outcomes in zip(missing, evaluate_many(chunks, self.executor)):
                    self.history.add(design, reduce_outcomes(outcomes, self._labels))
                    self.computed += 1
            finally:
                self.history.flush()
        return [self.history.results[d] for d in designs]


@dataclasses.dataclass(frozen=True)
class Optimum:
    """
    What one optimization found.

    ``best`` is the best design judged (feasible if any was), ``trace`` every design the
    search asked for, in order (cached ones included), ``generations`` how many it ran.
    """

    problem: Problem
    best: Judged
    trace: tuple[Judged, ...]
    generations: int
    message: str

    @property
    def evaluations(self) -> int:
        """Return how many designs the search judged."""
        return len(self.trace)


def optimize(problem: Problem, evaluator: Evaluator, *,
             on_generation: Callable[[int, Judged, int], None] | None = None) -> Optimum:
    """
    Run the differential evolution of ``problem``; designs come from ``evaluator``.

    The budget is rounded down to whole generations of ``problem.population`` designs.
    The base design starts in the population when it lies within the bounds, so the
    answer is never worse than the file's own design. ``on_generation(generation, best,
    evaluations)`` is called after each generation.
    """
    # Imported here: validating a file and writing outputs need no scipy.
    from scipy.optimize import differential_evolution

    trace: list[Judged] = []
    judged: dict[Design, Judged] = {}

    def judge_of(x: Any) -> Judged:
        design = tuple(float(v) for v in x)
        if design not in judged:
            result = evaluator.history.get(design)
            assert result is not None, 'a design is judged after map() computed it'
            judged[design] = judge(problem, design, result)
        return judged[design]

    def scalar(x: Any) -> float:
        return judge_of(x).energy

    def mapper(func: Callable[[Any], float], population: Iterable[Any]) -> list[float]:
        members = [np.asarray(x, dtype=float) for x in population]
        evaluator.results(tuple(float(v) for v in x) for x in members)
        trace.extend(judge_of(x) for x in members)
        return [func(x) for x in members]

    generation = 0

    def callback(intermediate_result: Any) -> bool:
        nonlocal generation
        generation += 1
        if on_generation is not None:
            on_generation(generation, _best(trace), len(trace))
        energies = np.asarray(intermediate_result.population_energies, dtype=float)
        if problem.tol > 0 and np.all(energies < 1.0):
            # Every member feasible: their objectives, inverting energy().
            values = energies / (1.0 - np.abs(energies))
            return bool(np.std(values) <= problem.tol * abs(float(np.mean(values))))
        return False

    base = problem.base_design()
    generations = problem.budget // problem.population
    result = differential_evolution(
        scalar, [(v.low, v.high) for v in problem.variables],
        maxiter=generations - 1, popsize=problem.popsize, rng=problem.seed,
        # Convergence is judged by the callback, on the objective values.
        tol=0.0, atol=0.0, polish=False, updating='deferred', workers=mapper,
        callback=callback, x0=np.array(base) if problem.in_bounds(base) else None)
    return Optimum(problem, _best(trace), tuple(trace), generation + 1, str(result.message))


def _best(trace: Sequence[Judged]) -> Judged:
    """Return the design of least energy, the first of equals: Deb's rules."""
    return min(trace, key=lambda j: j.energy)


def judge_design(problem: Problem, evaluator: Evaluator, design: Design) -> Judged:
    """Evaluate (or look up) one design and judge it."""
    return judge(problem, design, evaluator.results([design])[0])


def front(problem: Problem, evaluator: Evaluator, bounds: Sequence[float], *,
          on_point: Callable[[float, Optimum], None] | None = None) -> list[Optimum]:
    """
    Return the trade-off front: the optimum for each bound of the first constraint.

    Each point is a whole optimization with the problem's seed and budget; they share
    the evaluator's cache, so a design two of them ask for is computed once.
    """
    points = []
    for bound in bounds:
        optimum = optimize(problem.with_first_bound(bound), evaluator)
        points.append(optimum)
        if on_point is not None:
            on_point(bound, optimum)
    return points


def front_bounds(low: float, high: float, steps: int) -> list[float]:
    """Return the bounds of a trade-off front: ``steps`` values from low to high."""
    return [float(v) for v in np.linspace(low, high, steps)]
