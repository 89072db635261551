"""
Self-checks of the scipy peer (bench/peer_scipy.py) against answers known without it.

Run as a script: ``python bench/check_peer_scipy.py``. It prints what it measured
for each check and exits non-zero if one misses its bound. The checks:

1. bare structure: the whole x(t) from rest against the closed-form solution of the
   damped oscillator, and a_ss against p0 / sqrt((lambda^2 - Omega^2)^2 + (b Omega)^2);
2. pendulum without stops at small amplitude: a_ss against the linear 2-DOF
   (tuned-mass) frequency response, started on the steady state so no transient;
3. every impact: Newton's law v+ = -r v-, and momentum unchanged;
4. r = 1: the kinetic energy is unchanged across every impact, and a run with no
   force and no damping keeps its energy through hundreds of impacts;
5. the energy balance work in = change of T + V + damping loss + impact loss;
6. no pass-through: the gaps stay >= 0 at dense samples of the trajectory.
"""

from __future__ import annotations

import math
from pathlib import Path
import sys

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from peer_scipy import IMPACT_FIELDS, simulate_peer  # noqa: E402  (the path above)

# The paper's parameters (docs/physics.md).
LAM, B, P0, OM, MU, W_P, G = 1.5, 0.1, 0.5, 1.5, 0.04, 0.75, 9.81
ARM = G / W_P ** 2
COL = {name: j for j, name in enumerate(IMPACT_FIELDS)}

_failures: list[str] = []


def report(name: str, value: float, bound: float, unit: str = '') -> None:
    """Print one measured quantity against its bound; remember a miss."""
    ok = abs(value) <= bound
    print(f"  {'ok  ' if ok else 'FAIL'} {name}: {value:.3e}{unit} (bound {bound:.0e})")
    if not ok:
        _failures.append(name)


def bare_exact(t: np.ndarray, p0: float = P0, lam: float = LAM, b: float = B,
               om: float = OM) -> np.ndarray:
    """Return x(t), m, of x'' + b x' + lam^2 x = p0 sin(om t) from rest at t = 0."""
    amp = p0 / math.hypot(lam * lam - om * om, b * om)
    psi = math.atan2(b * om, lam * lam - om * om)
    zeta, wd = 0.5 * b, math.sqrt(lam * lam - 0.25 * b * b)
    # Homogeneous part e^(-zeta t) (A cos wd t + B sin wd t) cancels x and x' at 0.
    a_h = amp * math.sin(psi)
    b_h = (zeta * a_h - amp * om * math.cos(psi)) / wd
    return (amp * np.sin(om * t - psi)
            + np.exp(-zeta * t) * (a_h * np.cos(wd * t) + b_h * np.sin(wd * t)))


def check_bare() -> None:
    """Check 1: the bare structure against its closed form."""
    print('1. bare structure (absorber none) against the closed form')
    closed = P0 / math.hypot(LAM ** 2 - OM ** 2, B * OM)
    ts = np.linspace(0.0, 300.0, 30001)
    res = simulate_peer(absorber='none', sample_times=ts)
    err = np.max(np.abs(res['samples'][:, 1] - bare_exact(ts)))
    report('max |x - x_exact| over 300 s at 0.01 s (rtol 1e-10)', err, 1e-8, ' m')
    dense = np.linspace(0.0, 300.0, 3000001)
    report('a_max - max|x_exact| (0.1 ms grid)', res['a_max'] - np.max(np.abs(bare_exact(dense))),
           1e-8, ' m')
    print(f'     closed-form a_ss {closed:.10f} m; 300 s run: a_ss {res["a_ss"]:.10f} m '
          f'(the transient, e^(-b t / 2) ~ 2e-5 at the window start, is still in it)')
    report('a_ss(300 s) / closed - 1', res['a_ss'] / closed - 1.0, 1e-6)
    long = simulate_peer(absorber='none', duration=1000.0)
    report('a_ss(1000 s) / closed - 1', long['a_ss'] / closed - 1.0, 1e-9)


def check_linear_tmd() -> None:
    """Check 2: the pendulum without stops at small amplitude, linear 2-DOF response."""
    print('2. pendulum without stops, small amplitude, against the linear 2-DOF response')
    p0 = 0.002
    # Linearized: M q'' + C q' + K q = (p0, 0) sin(Omega t); complex amplitude Z.
    m = np.array([[1 + MU, MU * ARM], [MU * ARM, MU * ARM ** 2]])
    k = np.diag([LAM ** 2, MU * G * ARM])
    c = np.diag([B, 0.0])
    for om in (1.0, 1.5, 2.0):
        z = np.linalg.solve(k - om ** 2 * m + 1j * om * c, np.array([p0, 0.0]))
        # q = Im(Z e^(i Omega t)): start on that steady state, so there is no transient.
        init = (z[0].imag, (1j * om * z[0]).imag, z[1].imag, (1j * om * z[1]).imag)
        res = simulate_peer(absorber='double', clearance_angle=1.5, amplitude=p0,
                            frequency=om, initial=init, duration=200.0, steady_periods=10)
        phi_amp = abs(z[1])
        report(f'Omega={om}: a_ss / |Z_x| - 1 (phi amplitude {phi_amp:.1e} rad)',
               res['a_ss'] / abs(z[0]) - 1.0, 1e-3)
        if res['impacts']:
            report(f'Omega={om}: impacts (stops out of reach)', res['impacts'], 0)


def momentum(log: np.ndarray, absorber: str, after: bool, arm: float = ARM) -> np.ndarray:
    """Return the total momentum per unit m1 (m/s) before or after each logged impact."""
    xd = log[:, COL['xd_after' if after else 'xd_before']]
    sd = log[:, COL['sd_after' if after else 'sd_before']]
    if absorber == 'classical':
        return (1 + MU) * xd + MU * sd
    return (1 + MU) * xd + MU * arm * np.cos(log[:, COL['s']]) * sd


def kinetic(log: np.ndarray, absorber: str, after: bool) -> np.ndarray:
    """Return the kinetic energy per unit m1 (J/kg) before or after each logged impact."""
    xd = log[:, COL['xd_after' if after else 'xd_before']]
    sd = log[:, COL['sd_after' if after else 'sd_before']]
    if absorber == 'classical':
        m12, m22 = MU, MU
    else:
        m12, m22 = MU * ARM * np.cos(log[:, COL['s']]), MU * ARM ** 2
    return 0.5 * (1 + MU) * xd * xd + m12 * xd * sd + 0.5 * m22 * sd * sd


CASES = (
    ('single', {'absorber': 'single'}),
    ('double', {'absorber': 'double', 'clearance_angle': 0.1}),
    ('classical', {'absorber': 'classical', 'gap': 1.0}),
    ('single, chattering (omega=1, Omega=0.5)',
     {'absorber': 'single', 'pendulum_frequency': 1.0, 'frequency': 0.5}),
    ('double r=0.3 alpha=0.05 (grazing)',
     {'absorber': 'double', 'restitution': 0.3, 'clearance_angle': 0.05}),
    ('classical r=0 c=0.2', {'absorber': 'classical', 'restitution': 0.0, 'gap': 0.2}),
)


def check_impacts() -> None:
    """Check 3: Newton's law and momentum at every impact."""
    print('3. every impact: v+ = -r v- and momentum unchanged')
    for name, kw in CASES:
        res = simulate_peer(**kw)
        log = res['impact_log']
        r = kw.get('restitution', 0.6)
        newton = log[log[:, COL['kind']] == 0]
        scale = np.max(np.abs(newton[:, COL['v_before']]))
        dv = np.max(np.abs(newton[:, COL['v_after']] + r * newton[:, COL['v_before']]))
        ab = kw['absorber']
        arm = G / kw.get('pendulum_frequency', W_P) ** 2
        p_b, p_a = momentum(log, ab, False, arm), momentum(log, ab, True, arm)
        dp = np.max(np.abs(p_a - p_b)) / np.max(np.abs(p_b))
        print(f'   {name}: {res["impacts"]} impacts, {res["contacts"]} contact phases, '
              f'{res["grazes"]} grazing impacts found between step ends (turning-point '
              'and polynomial searches)')
        report('   max |v+ + r v-| / max |v-|', dv / scale, 1e-14)
        report('   max |p+ - p-| / max |p-|', dp, 1e-14)


def check_elastic() -> None:
    """Check 4: r = 1 keeps the kinetic energy through impacts."""
    print('4. r = 1: energy kept through impacts')
    for ab, extra in (('single', {}), ('double', {'clearance_angle': 0.1}),
                      ('classical', {'gap': 1.0})):
        res = simulate_peer(absorber=ab, restitution=1.0, **extra)
        log = res['impact_log']
        newton = log[log[:, COL['kind']] == 0]
        t_b, t_a = kinetic(newton, ab, False), kinetic(newton, ab, True)
        report(f'{ab} forced: {len(newton)} impacts, max |T+ - T-| / T-',
               np.max(np.abs(t_a - t_b) / t_b), 1e-14)
    # No force, no damping: the total energy must stay as it started.
    for ab, extra, init in (('single', {}, (0.0, 0.0, 0.0, 0.3)),
                            ('double', {'clearance_angle': 0.1}, (0.0, 0.0, 0.0, 0.3)),
                            ('classical', {'gap': 1.0}, (0.0, 0.0, 0.0, 1.0))):
        res = simulate_peer(absorber=ab, restitution=1.0, amplitude=0.0, damping=0.0,
                            initial=init, **extra)
        drift = res['energy_final'] / res['energy_initial'] - 1.0
        report(f'{ab} free, {res["impacts"]} impacts in 300 s: E(T) / E(0) - 1', drift, 1e-8)


def check_balance() -> None:
    """Check 5: work in = change of T + V + damping loss + impact loss."""
    print('5. energy balance over 300 s (J)')
    for name, kw in CASES + (('none', {'absorber': 'none'}),):
        for rt in (1e-8, 1e-10):
            res = simulate_peer(rtol=rt, atol=rt * 1e-2, **kw)
            resid = res['work_in'] - (res['energy_final'] - res['energy_initial']
                                      + res['damping_loss'] + res['impact_loss'])
            report(f'{name}, rtol {rt:.0e}: W_in {res["work_in"]:.4f}, '
                   f'residual / W_in', resid / res['work_in'], 30.0 * rt)


def check_gaps() -> None:
    """Check 6: no pass-through of a stop at dense samples."""
    print('6. gaps >= 0 at samples every 1 ms')
    ts = np.linspace(0.0, 300.0, 300001)
    for name, kw in CASES:
        res = simulate_peer(sample_times=ts, **kw)
        s = res['samples'][:, 3]
        if kw['absorber'] == 'single':
            gmin = s.min()
        else:
            half = kw.get('clearance_angle', 0.1) if kw['absorber'] == 'double' else kw['gap']
            gmin = min((half + s).min(), (half - s).min())
        report(f'{name}: min gap', min(gmin, 0.0), 1e-12)


def main() -> int:
    """Run all checks; return the process exit code."""
    check_bare()
    check_linear_tmd()
    check_impacts()
    check_elastic()
    check_balance()
    check_gaps()
    print(f'\n{len(_failures)} check(s) failed' + (f': {_failures}' if _failures else ''))
    return 1 if _failures else 0


if __name__ == '__main__':
    sys.exit(main())
