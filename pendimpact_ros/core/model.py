"""
Equations of motion, stops and the impact law of the absorber models.

Everything here is per unit main mass m1 (the paper's scaling): forces are in N/kg,
energies in J/kg, impulses in N s/kg; the kernel multiplies by m1 where it reports SI.

Coordinates q = (x, s): x is the main-mass displacement [m]; s is the pendulum angle
phi [rad] from the downward vertical, or for the classical absorber the impactor
position y relative to the main mass [m]. The excitation phase theta is carried
separately (d theta/dt = Omega), so a change of frequency keeps the force continuous.

Pendulum (Lagrange)::

    M(phi) = [[M11, mu l cos phi], [mu l cos phi, mu l^2]]
    Q      = [-lam^2 x - b dx + p0 sin theta + f + mu l dphi^2 sin phi, -mu g l sin phi]

with M11 = 1 + mu (``exact``) or 1 (``paper``: the paper's eqs. (1)/(5) write m1 where
the Lagrangian gives m1 + m2). Classical absorber (paper eq. (8))::

    M = [[1 + mu, mu], [mu, mu]],   Q = [-lam^2 x - b dx + p0 sin theta + f, 0]

whose free flight is the structure alone with d2y/dt2 = -d2x/dt2. Stops are gap
functions g_j = sigma_j (s - b_j) >= 0 with w = grad g = (0, sigma_j): phi and 2 pi - phi
for the single stop (its two faces), alpha +- phi for the double stop, c +- y for the
classical absorber. Impacts follow
Newton's law in generalized coordinates with the physical (exact) mass matrix, which
at phi = 0 is the paper's eq. (6) and for the classical absorber its eq. (9).

Compliant contact (``model.contact``: hunt_crossley, kelvin_voigt; docs/contact.md)
replaces the impact law by a force F at the contact point: the bob at distance l from
the joint, on the bar, for the pendulum; the impactor on the cavity wall. The
penetration there is d = -l_c g_j [m] with the lever l_c = l (pendulum) or 1
(classical), and F acts on the coordinates as the generalized force F l_c grad g_j:

    hunt_crossley:  F = k d^n (1 + D dd / v_ref)     (d > 0; no force outside the stop)
    kelvin_voigt:   F = k d + c dd

where v_ref is the approach speed at the contact's onset (see core/contact_laws.py for D
and c). These are the raw laws; the integrator ends a contact where F would turn
tensile, so that the force it applies is never negative.

The functions take the packed constants ``P`` built by :func:`pack` so that the
compiled kernel can call them without Python objects.
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt

from pendimpact_ros.core import contact_laws
from pendimpact_ros.core._jit import njit
from pendimpact_ros.core.params import Params

FloatArray = npt.NDArray[np.float64]

# Model kinds.
KIND_NONE = 0
KIND_PENDULUM = 1
KIND_CLASSICAL = 2

# Contact models (model.contact).
CONTACT_RIGID = 0
CONTACT_HUNT_CROSSLEY = 1
CONTACT_KELVIN_VOIGT = 2
CONTACT_MODELS = {'rigid': CONTACT_RIGID, 'hunt_crossley': CONTACT_HUNT_CROSSLEY,
                  'kelvin_voigt': CONTACT_KELVIN_VOIGT}

# Indices into the packed constants P.
P_KIND = 0          # KIND_*
P_LAM2 = 1          # lambda^2 [1/s^2]
P_B = 2             # damping b [1/s]
P_P0 = 3            # excitation amplitude per unit mass p0 = P0/m1 [N/kg]
P_OMEGA = 4         # excitation frequency Omega [rad/s]
P_F = 5             # external force per unit mass [N/kg]
P_MU = 6            # mass ratio mu
P_L = 7             # pendulum length l [m] (1 for the classical absorber)
P_G = 8             # gravity g [m/s^2]
P_R = 9             # restitution r
P_M11 = 10          # M11 of the chosen formulation
P_M11_EXACT = 11    # M11 of the physical mass matrix, used by the impact law
P_NSTOPS = 12       # number of stops (0, 1 or 2)
P_STOP_POS = 13     # b_0, b_1 at P_STOP_POS + 2 j
P_STOP_SIGN = 14    # sigma_0, sigma_1 at P_STOP_SIGN + 2 j
P_STOP_LABEL = 17   # the stop's label in impact messages (-1, 0, +1) at P_STOP_LABEL + j
P_M1 = 19           # main mass m1 [kg]
P_EULER_DT = 20     # step of the euler integrator [s]
P_RTOL = 21
P_ATOL = 22
P_CONTACT = 23      # CONTACT_*
P_CK = 24           # contact stiffness per unit m1, k/m1 [N/(m^n kg)]
P_CN = 25           # contact exponent n (1 for kelvin_voigt)
P_CD = 26           # hunt_crossley damping factor D [-]
P_CC = 27           # kelvin_voigt damping per unit m1, c/m1 [1/s]
P_CV_FLOOR = 28     # hunt_crossley: the smallest v_ref [m/s] (contact_laws.weight_speed)
P_CM = 29           # effective mass at the contact point per unit m1 [-]
P_SIZE = 30


def pack(params: Params) -> FloatArray:
    """
    Pack the physical parameters into the constant array the kernels read.

    Parameters
    ----------
    params
        A validated parameter set.

    Returns
    -------
    P : ndarray, shape (P_SIZE,)
        Constants per unit main mass, indexed by the ``P_*`` names of this module.

    """
    v = params.values
    kind = v['absorber.type']
    mass = float(v['structure.mass'])
    mu = float(v['absorber.mass_ratio'])
    P = np.zeros(P_SIZE)
    P[P_LAM2] = float(v['structure.natural_frequency']) ** 2
    P[P_B] = float(v['structure.damping'])
    P[P_P0] = float(v['excitation.amplitude']) / mass
    P[P_OMEGA] = float(v['excitation.frequency'])
    P[P_G] = float(v['model.gravity'])
    P[P_R] = float(v['absorber.restitution'])
    P[P_M1] = mass
    P[P_EULER_DT] = float(v['model.euler_step'])
    P[P_RTOL] = float(v['model.rtol'])
    P[P_ATOL] = float(v['model.atol'])
    P[P_L] = 1.0
    if kind == 'none':
        P[P_KIND] = KIND_NONE
        P[P_MU] = 0.0
        P[P_M11] = P[P_M11_EXACT] = 1.0
    elif kind in ('single', 'double'):
        P[P_KIND] = KIND_PENDULUM
        P[P_MU] = mu
        P[P_L] = params.pendulum_length
        P[P_M11_EXACT] = 1.0 + mu
        P[P_M11] = 1.0 + mu if v['model.formulation'] == 'exact' else 1.0
    else:
        P[P_KIND] = KIND_CLASSICAL
        P[P_MU] = mu
        # The paper's eq. (8) is already the exact equation of the classical absorber.
        P[P_M11] = P[P_M11_EXACT] = 1.0 + mu
    if kind == 'single':
        # One bar at the vertical, with two faces: the pendulum swings on the side
        # phi >= 0, and one that goes over the top comes down onto the bar's other face,
        # at phi = 2 pi. Both faces are the single stop (label 0).
        _set_stops(P, [(0.0, 1.0, 0.0), (2.0 * math.pi, -1.0, 0.0)])
    elif kind == 'double':
        alpha = float(v['absorber.clearance_angle'])
        _set_stops(P, [(-alpha, 1.0, -1.0), (alpha, -1.0, 1.0)])
    elif kind == 'classical':
        gap = float(v['absorber.gap'])
        _set_stops(P, [(-gap, 1.0, -1.0), (gap, -1.0, 1.0)])
    if kind != 'none':
        _set_contact(P, params)
    return P


def _set_contact(P: FloatArray, params: Params) -> None:
    v = params.values
    P[P_CONTACT] = CONTACT_MODELS[v['model.contact']]
    if P[P_CONTACT] == CONTACT_RIGID:
        return
    lever = contact_lever(P)
    # The mass the contact point carries: 1 / (w^T M^-1 w) of the physical mass matrix,
    # at the stops (all of a model's stops give the same), seen at distance lever.
    m_eff = 1.0 / (lever * lever * inverse_normal_mass(P, P[P_STOP_POS]))
    k = float(v['contact.stiffness']) / P[P_M1]
    r = float(v['absorber.restitution'])
    P[P_CK] = k
    P[P_CM] = m_eff
    if P[P_CONTACT] == CONTACT_HUNT_CROSSLEY:
        n = float(v['contact.exponent'])
        P[P_CN] = n
        P[P_CD] = contact_laws.hunt_crossley_damping(r, v['contact.damping_model'])
        P[P_CV_FLOOR] = contact_laws.weight_speed(m_eff, k, n, P[P_G])
    else:
        P[P_CN] = 1.0
        zeta = contact_laws.kelvin_voigt_damping_ratio(r)
        P[P_CC] = 2.0 * zeta * math.sqrt(k * m_eff)


def _set_stops(P: FloatArray, stops: list[tuple[float, float, float]]) -> None:
    P[P_NSTOPS] = len(stops)
    for j, (position, sign, label) in enumerate(stops):
        P[P_STOP_POS + 2 * j] = position
        P[P_STOP_SIGN + 2 * j] = sign
        P[P_STOP_LABEL + j] = label


def set_excitation(P: FloatArray, amplitude: float, frequency: float) -> None:
    """Change the excitation in place: amplitude P0 [N], frequency Omega [rad/s]."""
    P[P_P0] = amplitude / P[P_M1]
    P[P_OMEGA] = frequency


def set_external_force(P: FloatArray, force: float) -> None:
    """Change the external force on the main mass in place [N]."""
    P[P_F] = force / P[P_M1]


@njit
def mass_entries(P: FloatArray, s: float, exact: bool) -> tuple[float, float, float]:
    """
    Return (M11, M12, M22) of the mass matrix per unit m1 at coordinate s.

    ``exact`` selects the physical matrix (for impacts and energies of the physical
    system) rather than the chosen formulation's.
    """
    kind = int(P[P_KIND])
    m11 = P[P_M11_EXACT] if exact else P[P_M11]
    if kind == KIND_PENDULUM:
        mu_l = P[P_MU] * P[P_L]
        return m11, mu_l * math.cos(s), mu_l * P[P_L]
    if kind == KIND_CLASSICAL:
        return m11, P[P_MU], P[P_MU]
    return 1.0, 0.0, 1.0


@njit
def structure_force(P: FloatArray, x: float, xd: float, theta: float) -> float:
    """Spring, damper, excitation and external force on the main mass [N/kg]."""
    return float(-P[P_LAM2] * x - P[P_B] * xd + P[P_P0] * math.sin(theta) + P[P_F])


@njit
def applied_force(P: FloatArray, theta: float) -> float:
    """Excitation plus external force on the main mass [N/kg] (the input of work)."""
    return float(P[P_P0] * math.sin(theta) + P[P_F])


@njit
def accel_free(P: FloatArray, x: float, xd: float, s: float, sd: float,
               theta: float) -> tuple[float, float]:
    """Accelerations (d2x/dt2, d2s/dt2) in free flight (no contact)."""
    kind = int(P[P_KIND])
    q1 = structure_force(P, x, xd, theta)
    if kind == KIND_PENDULUM:
        mu = P[P_MU]
        l_ = P[P_L]
        g = P[P_G]
        m11 = P[P_M11]
        sn = math.sin(s)
        cs = math.cos(s)
        q1 += mu * l_ * sd * sd * sn
        # M^-1 Q with the common factor mu divided out, so that mu -> 0 stays exact.
        den = m11 - mu * cs * cs
        xdd = (q1 + mu * g * sn * cs) / den
        sdd = -(m11 * g * sn + cs * q1) / (l_ * den)
        return xdd, sdd
    if kind == KIND_CLASSICAL:
        return q1, -q1
    return q1, 0.0


@njit
def accel_of_normal_force(P: FloatArray, s: float, tau: float) -> tuple[float, float]:
    """
    Accelerations (d2x/dt2, d2s/dt2) that a generalized force tau on s adds: M^-1 (0, tau).

    tau is per unit m1 (a torque [N m/kg] for the pendulum, a force [N/kg] for the
    classical absorber); M is the formulation's mass matrix.
    """
    m11, m12, m22 = mass_entries(P, s, False)
    det = m11 * m22 - m12 * m12
    return -m12 * tau / det, m11 * tau / det


@njit
def penetration(P: FloatArray, s: float, j: int) -> float:
    """Penetration d = -l_c g_j at the contact point of stop j [m] (< 0 outside)."""
    return float(-contact_lever(P) * P[P_STOP_SIGN + 2 * j] * (s - P[P_STOP_POS + 2 * j]))


@njit
def normal_force(P: FloatArray, s: float, sd: float, j: int, v_ref: float) -> float:
    """
    Raw compliant contact force of stop j at the contact point per unit m1 [N/kg].

    Positive pushes the absorber out of the stop. Hunt-Crossley has no force outside
    the stop (d <= 0); both laws may return a tensile value where the damping outweighs
    the spring, which the integrator never applies (the contact ends there).
    """
    lever_sign = contact_lever(P) * P[P_STOP_SIGN + 2 * j]
    d = -lever_sign * (s - P[P_STOP_POS + 2 * j])
    dd = -lever_sign * sd
    if int(P[P_CONTACT]) == CONTACT_KELVIN_VOIGT:
        return float(P[P_CK] * d + P[P_CC] * dd)
    if d <= 0.0:
        return 0.0
    return float(P[P_CK] * d ** P[P_CN] * (1.0 + P[P_CD] * dd / v_ref))


@njit
def contact_terms(P: FloatArray, s: float, sd: float, j: int,
                  v_ref: float) -> tuple[float, float]:
    """
    Return the raw force of :func:`normal_force` and the power it dissipates, per unit m1.

    The dissipated power [W/kg] is the damping part of the force times dd: D k d^n dd^2 /
    v_ref for hunt_crossley, c dd^2 for kelvin_voigt (>= 0).
    """
    lever_sign = contact_lever(P) * P[P_STOP_SIGN + 2 * j]
    d = -lever_sign * (s - P[P_STOP_POS + 2 * j])
    dd = -lever_sign * sd
    if int(P[P_CONTACT]) == CONTACT_KELVIN_VOIGT:
        damping = P[P_CC] * dd
        return float(P[P_CK] * d + damping), float(damping * dd)
    if d <= 0.0:
        return 0.0, 0.0
    elastic = P[P_CK] * d ** P[P_CN]
    damping = elastic * P[P_CD] * dd / v_ref
    return float(elastic + damping), float(damping * dd)


@njit
def contact_elastic_energy(P: FloatArray, s: float, j: int) -> float:
    """Energy k d^(n+1) / (n+1) stored in the compliant contact of stop j, per unit m1."""
    d = penetration(P, s, j)
    if d <= 0.0:
        return 0.0
    n = P[P_CN]
    return float(P[P_CK] * d ** (n + 1.0) / (n + 1.0))


@njit
def contact_time_scale(P: FloatArray, speed: float) -> float:
    """
    Time scale of a compliant contact met at ``speed`` [m/s]: d_max / speed, or sqrt(m/k).

    d_max = ((n+1) m v^2 / (2 k))^(1/(n+1)) is the undamped Hertz-type penetration; an
    undamped contact lasts about 3 of these (exactly pi for kelvin_voigt).
    """
    m = P[P_CM]
    k = P[P_CK]
    if int(P[P_CONTACT]) == CONTACT_KELVIN_VOIGT or speed <= 0.0:
        return float(math.sqrt(m / k))
    n = P[P_CN]
    d_max = ((n + 1.0) * m * speed * speed / (2.0 * k)) ** (1.0 / (n + 1.0))
    return float(d_max / speed)


@njit
def accel_contact(P: FloatArray, x: float, xd: float, theta: float) -> float:
    """Main-mass acceleration while the absorber rests on a stop (s fixed, ds/dt = 0)."""
    return float(structure_force(P, x, xd, theta) / P[P_M11])


@njit
def contact_force(P: FloatArray, x: float, xd: float, j: int, theta: float) -> float:
    """
    Generalized contact force of stop j while in contact, per unit m1.

    Positive means compressive (the stop pushes the absorber away, along grad g). For the
    pendulum it is a torque [N m/kg], for the classical absorber a force [N/kg]. The
    contact ends when it would turn tensile.
    """
    sign = float(P[P_STOP_SIGN + 2 * j])
    pos = P[P_STOP_POS + 2 * j]
    xdd = accel_contact(P, x, xd, theta)
    m11, m12, m22 = mass_entries(P, pos, False)
    kind = int(P[P_KIND])
    q2 = 0.0
    if kind == KIND_PENDULUM:
        q2 = -P[P_MU] * P[P_G] * P[P_L] * math.sin(pos)
    # Second row of M q'' = Q + lambda w with s'' = 0: M21 x'' = Q2 + lambda sigma.
    return sign * (m12 * xdd - q2)


@njit
def normal_accel_free(P: FloatArray, x: float, xd: float, s: float, sd: float,
                      j: int, theta: float) -> float:
    """Return d2g_j/dt2 of the unconstrained motion [rad/s^2 or m/s^2]."""
    _, sdd = accel_free(P, x, xd, s, sd, theta)
    return float(P[P_STOP_SIGN + 2 * j] * sdd)


@njit
def impact_velocities(P: FloatArray, xd: float, s: float, sd: float, j: int,
                      r: float) -> tuple[float, float, float]:
    """
    Apply Newton's impact law at stop j.

    q'^+ = q'^- - (1 + r) (w . q'^-) M^-1 w / (w^T M^-1 w), with the physical M.

    Returns
    -------
    xd_plus, sd_plus
        Velocities after the impact.
    impulse
        Generalized impulse along grad g per unit m1 (>= 0 for an approach).

    """
    m11, m12, m22 = mass_entries(P, s, True)
    sign = P[P_STOP_SIGN + 2 * j]
    vn = sign * sd
    # With w = (0, sigma): M^-1 w = sigma (-M12, M11) / det, w^T M^-1 w = M11 / det.
    det = m11 * m22 - m12 * m12
    inv_wmw = det / m11
    impulse = -(1.0 + r) * vn * inv_wmw
    xd_plus = xd + (1.0 + r) * sd * m12 / m11
    sd_plus = sd - (1.0 + r) * sd
    return xd_plus, sd_plus, impulse


@njit
def inverse_normal_mass(P: FloatArray, s: float) -> float:
    """w^T M^-1 w of the physical mass matrix at s (the same for every stop)."""
    m11, m12, m22 = mass_entries(P, s, True)
    return m11 / (m11 * m22 - m12 * m12)


@njit
def kinetic_energy(P: FloatArray, xd: float, s: float, sd: float) -> float:
    """Kinetic energy 1/2 q'^T M q'^ per unit m1 [J/kg], with the formulation's M."""
    m11, m12, m22 = mass_entries(P, s, False)
    return 0.5 * (m11 * xd * xd + 2.0 * m12 * xd * sd + m22 * sd * sd)


@njit
def potential_energy(P: FloatArray, x: float, s: float) -> float:
    """Spring plus gravity potential energy per unit m1 [J/kg]."""
    v = float(0.5 * P[P_LAM2] * x * x)
    if int(P[P_KIND]) == KIND_PENDULUM:
        v += P[P_MU] * P[P_G] * P[P_L] * (1.0 - math.cos(s))
    return v


@njit
def momentum(P: FloatArray, xd: float, s: float, sd: float) -> float:
    """Total horizontal momentum per unit m1 (the first row of M q', physical M) [m/s]."""
    m11, m12, _ = mass_entries(P, s, True)
    return m11 * xd + m12 * sd


@njit
def contact_lever(P: FloatArray) -> float:
    """
    Distance from the joint to the contact point: l for the pendulum, 1 otherwise.

    Multiplying a generalized normal velocity by it gives m/s at the contact point;
    dividing a generalized impulse by it gives N s.
    """
    if int(P[P_KIND]) == KIND_PENDULUM:
        return float(P[P_L])
    return 1.0
