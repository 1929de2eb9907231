"""TORA: translational oscillator with a rotating actuator (RTAC).

A cart of mass ``M`` on a linear spring ``k`` moves horizontally; on it, a motor turns an eccentric
rotor (mass ``m``, centre of mass at distance ``e`` from the axis, inertia ``I`` about its centre of
mass). Gravity is normal to the plane of motion. State ``z = [x, xdot, theta, thetadot]`` (cart
displacement from the spring's rest point, rotor angle), input ``u = N`` (motor torque).

Original model (Euler-Lagrange)::

    [M + m          m e cos th ] [x'' ]   [-k x + m e sin th th'^2]
    [m e cos th     I + m e^2  ] [th''] = [N                      ]

Cascaded normal form (Olfati-Saber 2001, the class with an *actuated shape variable*: ``x1`` is
``x + ∫ m12/m11 dtheta``, ``x2`` the momentum conjugate to ``x`` divided by ``m11``), with
``a = m e / (M + m)``::

    x1 = x + a sin th      x2 = xdot + a cos th thdot      x3 = th      x4 = thdot
    f1 = -(k / (M + m)) (x1 - a sin x3)
    f2 = m e cos x3 (k (x1 - a sin x3) - m e x4^2 sin x3) / Delta,     g = (M + m) / Delta
    Delta(x3) = (M + m)(I + m e^2) - m^2 e^2 cos^2 x3

``x1`` is the position of the centre of mass of cart and rotor: the synchronised output. The
integral ``∫ m e cos th / (M + m) dth = a sin th`` is elementary, so the map is exact and global;
its inverse is ``x = x1 - a sin x3``, ``xdot = x2 - a cos x3 x4``. ``df1/dx4 = 0``, so ``Jf`` of
eq. 6 is exactly ``d f1/dt``. ``Phi = df1/dx3 g = k a cos x3 / Delta``; at the origin
``Phi = k a / Delta(0)``, about 938 with the defaults.

Domain: ``|theta| < pi/2``. The model holds for any angle, but ``df1/dx3`` (hence ``Phi``) vanishes
at ``|theta| = pi/2``: there the rotor can no longer move the centre of mass and the controller's
``Phi^{-1}`` does not exist.

Physical limit worth knowing: the rotor can shift the spring force's equilibrium by at most
``a = 3.9 mm``. On the sliding surface ``x1`` follows the slow linear dynamics set by ``c1..c3``, which
needs ``sin theta ~ x1 / a``; and an initial spring force (``x(0) != 0``) is integrated by those slow
dynamics into an excursion of ``x1`` many times ``a``. A cart released 1 mm from the spring's rest
point already drives the leader's rotor past ``pi/2`` within 0.4 s (with either ``gamma`` below).
Synchronisation scenarios therefore start from rest states of the cart (``x = xdot = 0``) with the
rotor deflected (a few tenths of a radian): the centre of mass is then ``a sin theta`` (about
1 mm) off and ``f1(0) = 0``. Sync errors are in millimetres by nature, so the absolute
"E(t_f) < 1e-2" of docs/theory.md §11 says nothing here; judge the relative decrease of E.

Controller gains: the sliding gains, ``c``, ``eta``, ``F = I6`` and the basis are docs/theory.md §12's. The
adaptation gain is :data:`TORA_GAMMA` instead of 1: ``Phi`` is large in SI units (torque in N m), and
the adaptive loop's gain scales as ``gamma Phi^2`` (changing the unit of ``u`` by ``alpha`` changes
``Phi`` by ``alpha`` and leaves the closed loop unchanged only if ``gamma`` changes by ``1/alpha^2``).
``TORA_GAMMA = (Phi_rip(0) / Phi(0))^2`` gives the adaptive loop the bandwidth it has for the
paper's rotating pendulum (about 45 rad/s). With ``gamma = 1`` the network still synchronises, but
that loop runs at several hundred rad/s: halving the 1 ms step then changes ``u`` by 2 %, against
1e-7 (relative) with :data:`TORA_GAMMA`.

Default parameters: the benchmark of Bupp, Bernstein and Coppola, "A benchmark problem for
nonlinear control design", Int. J. Robust Nonlinear Control 8, 307-310, 1998 (M = 1.3608 kg,
m = 0.096 kg, e = 0.0592 m, I = 2.175e-4 kg m^2, k = 186.3 N/m; their coupling parameter
``epsilon = m e / sqrt((I + m e^2)(M + m)) = 0.200``).
"""

from __future__ import annotations

import math

from .base import DomainBound, Plant, PlantDefinition, PlantHeader, derive_on_demand, parameter_symbols
from .parameter_domains import nonnegative, positive

__all__ = ["tora", "TORA_PARAMETERS", "TORA_GAMMA"]

#: Bupp, Bernstein & Coppola (1998), SI.
TORA_PARAMETERS = {"M_cart": 1.3608, "m_rotor": 0.096, "e_rotor": 0.0592, "I_rotor": 2.175e-4, "k_spring": 186.3}
#: Adaptation gain ``Gamma = gamma I6`` for this plant: ``(Phi_rip(0) / Phi(0))^2 = (45.63 / 938.2)^2``, rounded.
TORA_GAMMA = 2.4e-3

#: The names, domain and units, as plain data; the symbolic definition below is built from them.
_HEADER = PlantHeader(
    name="tora", parameters=TORA_PARAMETERS, states=("x", "xdot", "theta", "thetadot"), inputs=("N",),
    cascaded=("x1", "x2", "x3", "x4"),
    domain=(DomainBound("theta", math.pi / 2, "the rotor arm is normal to the motion: df1/dx3 and Phi vanish"),),
    parameter_domains={
        "M_cart": positive("the cart's mass"), "m_rotor": positive("the rotor's mass"),
        "e_rotor": positive("the eccentricity of the rotor's centre of mass",
                            "at 0 the rotor cannot move the centre of mass: Phi vanishes"),
        "I_rotor": nonnegative("the rotor's inertia about its centre of mass"),
        "k_spring": positive("the spring's stiffness", "Phi = k a cos x3 / Delta vanishes at 0")},
    units={"x": "m", "xdot": "m/s", "theta": "rad", "thetadot": "rad/s", "N": "N.m",
           "x1": "m", "x2": "m/s", "x3": "rad", "x4": "rad/s",
           "M_cart": "kg", "m_rotor": "kg", "e_rotor": "m", "I_rotor": "kg.m2", "k_spring": "N/m"},
    invertible=True,
    descriptions={
        "x": "cart displacement from the spring's rest point", "xdot": "cart velocity", "theta": "rotor angle",
        "thetadot": "rotor angular rate", "N": "motor torque on the rotor",
        "x1": "position of the centre of mass of cart and rotor, x + a sin theta", "x2": "rate of x1",
        "x3": "rotor angle", "x4": "rotor angular rate"},
    positions=("x",), groups={"rotor angle": ("theta",)})


def _definition() -> PlantDefinition:
    import sympy as sp

    p, _ = parameter_symbols(TORA_PARAMETERS)
    M, m, e, inertia_rotor, k = (p[n] for n in ("M_cart", "m_rotor", "e_rotor", "I_rotor", "k_spring"))
    X, Xd, th, thd = sp.symbols(_HEADER.states)
    (N,) = sp.symbols(_HEADER.inputs)

    inertia = sp.Matrix([[M + m, m * e * sp.cos(th)], [m * e * sp.cos(th), inertia_rotor + m * e**2]])
    forces = sp.Matrix([-k * X + m * e * sp.sin(th) * thd**2, N])
    acc = inertia.LUsolve(forces)
    a = m * e / (M + m)

    x1, x2, x3, x4 = sp.symbols(_HEADER.cascaded)
    spring = k * (x1 - a * sp.sin(x3))  # k x, with the cart displacement x written in x
    delta = (M + m) * (inertia_rotor + m * e**2) - (m * e * sp.cos(x3)) ** 2
    return PlantDefinition(
        name=_HEADER.name,
        parameters=_HEADER.parameters,
        z=sp.Matrix([X, Xd, th, thd]),
        u=sp.Matrix([N]),
        z_dot=sp.Matrix([Xd, acc[0], thd, acc[1]]),
        x=sp.Matrix([x1, x2, x3, x4]),
        x_of_z=sp.Matrix([X + a * sp.sin(th), Xd + a * sp.cos(th) * thd, th, thd]),
        w=sp.zeros(0, 1),
        w_of_z=sp.zeros(0, 1),
        f1=sp.Matrix([-spring / (M + m)]),
        f2=sp.Matrix([m * e * sp.cos(x3) * (spring - m * e * x4**2 * sp.sin(x3)) / delta]),
        g=sp.Matrix([[(M + m) / delta]]),
        z_of_x=sp.Matrix([x1 - a * sp.sin(x3), x2 - a * sp.cos(x3) * x4, x3, x4]),
        **_HEADER.definition_data(),
    )


_PLANT: Plant | None = None


def tora() -> Plant:
    """The TORA benchmark, derived from its symbolic definition.

    Returns
    -------
    Plant
        One channel (n = 1): ``x1`` is the centre of mass of cart and rotor; the derivation is
        done once and cached.

    Examples
    --------
    >>> import numpy as np
    >>> plant = tora()
    >>> p = plant.parameter_vector()
    >>> round(float(plant.controller_terms(np.zeros(4), [], p)[2]), 1)  # Phi at the origin
    938.2
    """
    global _PLANT
    if _PLANT is None:
        _PLANT = derive_on_demand(_HEADER, _definition)
    return _PLANT
