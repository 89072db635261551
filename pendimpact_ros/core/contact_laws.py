"""
The damping of the compliant contact models, from the coefficient of restitution r.

Both models put a force F at the contact point as a function of the penetration d [m]
and its rate dd [m/s] (docs/contact.md); what this module gives is the damping that
makes an isolated contact return about the requested r:

* Hunt-Crossley, F = k d^n (1 + D dd / v-), with v- the approach speed at the onset:
  the dimensionless D follows from r by one of three published relations,

  - ``flores``: D = 8 (1 - r) / (5 r), P. Flores, M. Machado, M. T. Silva and
    J. M. Martins, "On the continuous contact force models for soft materials in
    multibody dynamics", Multibody System Dynamics 25 (2011) 357-375;
  - ``lankarani_nikravesh``: D = 3 (1 - r^2) / 4, H. M. Lankarani and P. E. Nikravesh,
    "A contact force model with hysteresis damping for impact analysis of multibody
    systems", Journal of Mechanical Design 112 (1990) 369-376 (derived for r near 1);
  - ``gonthier``: D = (1 - r^2) / r, Y. Gonthier, J. McPhee, C. Lange and
    J.-C. Piedboeuf, "A regularized contact model with asymmetric damping and dwell-time
    dependent friction", Multibody System Dynamics 11 (2004) 209-233.

  The restitution an isolated contact then gives depends on D and n only (the equation
  of the contact has no other parameter once d and t are scaled), so the accuracy of a
  relation is a function of r: docs/contact.md tabulates it.

* Kelvin-Voigt, F = k d + c dd, clipped at F = 0: the contact ends where the force
  vanishes, which comes before d returns to 0 (the dashpot would pull the body back in).
  For that contact T. Schwager and T. Poeschel, "Coefficient of restitution and
  linear-dashpot model revisited", Granular Matter 9 (2007) 465-469, give r as a closed
  function of the damping ratio zeta = c / (2 sqrt(k m)); it is inverted here, so that
  the clipped contact returns r exactly.

Pure Python: the integrator reads the results from the packed constants (core/model.py).
"""

from __future__ import annotations

import math

#: The Hunt-Crossley relations D(r), by the names of ``contact.damping_model``.
DAMPING_RELATIONS = {
    'flores': lambda r: 8.0 * (1.0 - r) / (5.0 * r),
    'lankarani_nikravesh': lambda r: 0.75 * (1.0 - r * r),
    'gonthier': lambda r: (1.0 - r * r) / r,
}


def hunt_crossley_damping(restitution: float, relation: str) -> float:
    """Return the dimensionless Hunt-Crossley damping D for restitution r in (0, 1]."""
    return float(DAMPING_RELATIONS[relation](restitution))


def kelvin_voigt_restitution(zeta: float) -> float:
    """
    Return the restitution of an isolated clipped Kelvin-Voigt contact of damping ratio zeta.

    With omega0 = sqrt(k/m) and beta = zeta omega0, the force k d + c dd of the contact
    d(0) = 0, dd(0) = v vanishes first at t_s, and the speed there is v exp(-beta t_s)
    (Schwager and Poeschel 2007): t_s = (pi - atan2(2 zeta w, 1 - 2 zeta^2)) / (omega0 w)
    with w = sqrt(1 - zeta^2) below critical damping, t_s = 2 / omega0 at it, and
    t_s = atanh(2 zeta w / (2 zeta^2 - 1)) / (omega0 w) with w = sqrt(zeta^2 - 1) above.
    """
    if zeta < 0.0:
        raise ValueError(f'damping ratio {zeta!r} < 0')
    if zeta == 0.0:
        return 1.0
    if zeta < 1.0:
        w = math.sqrt(1.0 - zeta * zeta)
        t_s = (math.pi - math.atan2(2.0 * zeta * w, 1.0 - 2.0 * zeta * zeta)) / w
    elif zeta == 1.0:
        t_s = 2.0
    else:
        w = math.sqrt(zeta * zeta - 1.0)
        t_s = math.atanh(2.0 * zeta * w / (2.0 * zeta * zeta - 1.0)) / w
    return math.exp(-zeta * t_s)


def kelvin_voigt_damping_ratio(restitution: float) -> float:
    """
    Return the damping ratio zeta whose clipped Kelvin-Voigt contact returns r in (0, 1].

    The restitution falls monotonically from 1 at zeta = 0 towards 0 as zeta grows, so
    bisection on log(zeta) finds it to round-off.
    """
    if not 0.0 < restitution <= 1.0:
        raise ValueError(f'restitution {restitution!r} is not in (0, 1]')
    if restitution == 1.0:
        return 0.0
    lo, hi = -40.0, 0.0
    while kelvin_voigt_restitution(math.exp(hi)) > restitution:
        hi += 2.0
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if kelvin_voigt_restitution(math.exp(mid)) > restitution:
            lo = mid
        else:
            hi = mid
        if hi - lo < 1e-15:
            break
    return math.exp(0.5 * (lo + hi))


def weight_speed(mass: float, stiffness: float, exponent: float, gravity: float) -> float:
    """
    Return the approach speed [m/s] of the contact whose peak force is the weight m g.

    An undamped contact k d^n reaches d_max = (m g / k)^(1/n) from the approach speed
    sqrt(2 k d_max^(n+1) / ((n + 1) m)) = sqrt(2 g d_max / (n + 1)). Hunt-Crossley
    damps a contact that begins slower as if it began at this speed: its damping term
    D dd / v- would otherwise grow without bound for a touch (v- -> 0).
    """
    d_max = (mass * gravity / stiffness) ** (1.0 / exponent)
    return math.sqrt(2.0 * gravity * d_max / (exponent + 1.0))
