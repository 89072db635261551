"""
Draw the figures of docs/contact.md and print the tables they go with.

    .venv/bin/python tools/contact_figures.py docs/

writes ``contact_convergence.png`` (the paper's single-stop case with compliant stops
against the rigid model, as the stiffness grows) and ``contact_restitution.png`` (the
restitution an isolated contact returns against the requested r, for each damping
relation) into the folder given, and prints both tables. The engine's points come from
isolated contacts simulated by the engine; the lines of the restitution figure come from
an independent solution of the scaled Hunt-Crossley contact with scipy. A developer's
tool, not part of the tests (it takes about a minute).
"""

from __future__ import annotations

import argparse
from pathlib import Path
import sys

from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
import numpy as np
from pendimpact_ros.core.contact_laws import DAMPING_RELATIONS, hunt_crossley_damping
from pendimpact_ros.core.params import Params
from pendimpact_ros.core.simulator import Simulator
from scipy import integrate

PAPER = 'config/paper_single.yaml'
STIFFNESS = {'hunt_crossley': np.logspace(4, 14, 11), 'kelvin_voigt': np.logspace(3, 13, 11)}
RESTITUTIONS = np.array([0.05, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9, 0.95, 1.0])


def scaled_restitution(damping: float, n: float = 1.5) -> float:
    """Return the restitution of x'' = -x^n (1 + D x') from x = 0, x' = 1, with scipy."""
    def out(t: float, y: np.ndarray) -> float:
        return float(y[0])

    def tensile(t: float, y: np.ndarray) -> float:
        return float(1.0 + damping * y[1])

    for event in (out, tensile):
        event.terminal = True
        event.direction = -1
    solution = integrate.solve_ivp(
        lambda t, y: [y[1], -max(y[0], 0.0) ** n * (1.0 + damping * y[1])], (0.0, 100.0),
        [0.0, 1.0], method='DOP853', events=(out, tensile), rtol=1e-12, atol=1e-14,
        first_step=1e-6)
    which = min((times[0], i) for i, times in enumerate(solution.t_events) if len(times))[1]
    return float(-solution.y_events[which][0][1])


def isolated(contact: str, r: float, relation: str = 'flores') -> float:
    """Return the restitution the engine gives a free impactor hitting a cavity wall."""
    speed = 1.0
    params = Params({
        'absorber.type': 'classical', 'structure.natural_frequency': 1e-7,
        'structure.damping': 0.0, 'excitation.amplitude': 0.0, 'absorber.gap': 0.01,
        'initial.state': [0.0, 0.0, 0.0, speed], 'absorber.restitution': r,
        'model.contact': contact, 'contact.damping_model': relation,
        'contact.stiffness': 1e7, 'model.rtol': 1e-12, 'model.atol': 1e-15})
    event = next(iter(Simulator(params).advance_to(0.1).impacts))
    return float(event.v_after / -event.v_before)


def restitution_figure(folder: Path) -> None:
    """Draw r_eff against r and print the table."""
    figure = Figure(figsize=(6.4, 4.6), dpi=110)
    FigureCanvasAgg(figure)
    ax = figure.add_subplot()
    fine = np.linspace(0.02, 1.0, 80)
    print('| requested r | ' + ' | '.join(DAMPING_RELATIONS) + ' | kelvin_voigt |')
    print('|---|' + '---|' * (len(DAMPING_RELATIONS) + 1))
    table = {name: [isolated('hunt_crossley', r, name) for r in RESTITUTIONS]
             for name in DAMPING_RELATIONS}
    table['kelvin_voigt'] = [isolated('kelvin_voigt', r) for r in RESTITUTIONS]
    for i, r in enumerate(RESTITUTIONS):
        print(f'| {r:g} | ' + ' | '.join(f'{table[name][i]:.4f}' for name in table) + ' |')
    for color, name in zip(('C0', 'C1', 'C2'), DAMPING_RELATIONS):
        line = [scaled_restitution(hunt_crossley_damping(r, name)) for r in fine]
        ax.plot(fine, line, color=color, lw=1.2, label=f'hunt_crossley, {name} (scipy)')
        ax.plot(RESTITUTIONS, table[name], 'o', color=color, ms=4)
    ax.plot(RESTITUTIONS, table['kelvin_voigt'], 's', color='C3', ms=4, mfc='none',
            label='kelvin_voigt (engine)')
    ax.plot([0, 1], [0, 1], color='black', lw=0.8, ls='--', label='r_eff = r')
    ax.set_xlabel('requested restitution r [-]')
    ax.set_ylabel('restitution of an isolated contact [-]')
    ax.set_title('An isolated contact: what each model returns (points: the engine)',
                 fontsize=9)
    ax.grid(True, lw=0.4, alpha=0.5)
    ax.legend(fontsize=7)
    figure.tight_layout()
    figure.savefig(folder / 'contact_restitution.png', metadata={'Software': None})


def convergence_figure(folder: Path) -> None:
    """Draw the paper's case against the rigid model as k grows and print the table."""
    base = Params.from_yaml(PAPER)
    r_eff = scaled_restitution(hunt_crossley_damping(0.6, 'flores'))
    limits = {'kelvin_voigt': base,
              'hunt_crossley': base.with_overrides({'absorber.restitution': r_eff})}
    rigid = {name: Simulator(p).run(300.0).metrics for name, p in limits.items()}
    figure = Figure(figsize=(10.0, 4.2), dpi=110)
    FigureCanvasAgg(figure)
    left, right = figure.subplots(1, 2)
    period = base.excitation_period
    print('| model | k | contact / period | a_ss [m] | a_ss error | impact speed error | '
          'impacts per period | peak force [N] |')
    print('|---|---|---|---|---|---|---|---|')
    for color, (contact, ks) in zip(('C0', 'C3'), STIFFNESS.items()):
        rows = []
        for k in ks:
            m = Simulator(base.with_overrides({'model.contact': contact,
                                               'contact.stiffness': float(k)})).run(300.0).metrics
            ref = rigid[contact]
            rows.append((k, m.contact_duration_min / period, m.a_ss,
                         abs(m.a_ss / ref.a_ss - 1.0),
                         abs(m.impact_speed_max / ref.impact_speed_max - 1.0),
                         m.impacts_per_period, m.contact_force_max))
            print(f'| {contact} | {k:.0e} | {rows[-1][1]:.1e} | {m.a_ss:.5f} | '
                  f'{rows[-1][3]:.1e} | {rows[-1][4]:.1e} | {m.impacts_per_period:g} | '
                  f'{m.contact_force_max:.3g} |')
        data = np.array(rows)
        unit = 'N/m^1.5' if contact == 'hunt_crossley' else 'N/m'
        left.semilogx(data[:, 0], data[:, 2], 'o-', color=color, ms=3,
                      label=f'{contact} (k in {unit})')
        left.axhline(rigid[contact].a_ss, color=color, lw=0.8, ls='--',
                     label=f'rigid, r = {limits[contact]["absorber.restitution"]:.4f}')
        right.loglog(data[:, 1], data[:, 3], 'o-', color=color, ms=3, label=f'{contact}: a_ss')
        right.loglog(data[:, 1], data[:, 4], 'x:', color=color, ms=4,
                     label=f'{contact}: impact speed')
    left.set_xlabel('contact stiffness k')
    left.set_ylabel('a_ss [m]')
    left.set_title("The paper's single-stop case (r = 0.6), 300 s", fontsize=9)
    right.set_xlabel('shortest contact / excitation period')
    right.set_ylabel('relative difference from the rigid limit')
    right.set_title('Convergence to the rigid model: in proportion to the contact time',
                    fontsize=9)
    for ax in (left, right):
        ax.grid(True, which='both', lw=0.4, alpha=0.5)
        ax.legend(fontsize=7)
    figure.tight_layout()
    figure.savefig(folder / 'contact_convergence.png', metadata={'Software': None})


def main() -> int:
    """Draw both figures into the folder given."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('folder', type=Path, help='where the PNG files go (docs/)')
    args = parser.parse_args()
    convergence_figure(args.folder)
    restitution_figure(args.folder)
    return 0


if __name__ == '__main__':
    sys.exit(main())
