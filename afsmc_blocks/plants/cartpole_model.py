"""Cart-pole: an inverted pendulum on a cart pushed by a horizontal force.

Original model (Euler-Lagrange), state ``z = [x, xdot, theta, thetadot]`` (cart position, pole
angle from the upright, positive in the direction of ``x``), input ``u = F`` (force on the cart)::

    [M + m        m l cos th] [x'' ]   [F + m l sin th th'^2]
    [m l cos th   m l^2 + J ] [th''] = [m g l sin th        ]

with ``l`` the distance from the pivot to the pole's centre of mass and ``J`` the pole's inertia
about its centre of mass.

Cascaded normal form (Olfati-Saber 2001, the class with an *unactuated shape variable*: ``x1`` is
the cart position plus ``∫ m22/m21 dtheta``, ``x2 = p_theta / m21`` with ``p_theta`` the momentum
conjugate to ``theta``), with ``L = (m l^2 + J)/(m l)`` (the length of the equivalent simple
pendulum)::

    x1 = x + L ln(sec th + tan th)      x2 = xdot + L thdot / cos th      x3 = th      x4 = thdot
    f1 = g tan x3 + L x4^2 sin x3 / cos^2 x3
    f2 = ((M + m) m g l sin x3 - m^2 l^2 sin x3 cos x3 x4^2) / Delta,     g = -m l cos x3 / Delta
    Delta(x3) = (M + m)(m l^2 + J) - m^2 l^2 cos^2 x3

The integral ``∫ sec th dth = ln(sec th + tan th) = asinh(tan th)`` (the inverse Gudermannian) has a
closed form, so the map and its inverse are exact; no numerical quadrature is involved. ``f1``
contains ``x4``, so ``df1/dx4 != 0`` off the equilibrium, exactly as for the paper's rotating
pendulum (docs/theory.md §8.4, where the same ``ln(sec + tan)`` map appears). At the origin
``Phi = df1/dx3 g = -g m l / Delta(0)`` (about -14.34 with the defaults): the sign is negative
(pushing the cart forward tilts the pole backwards), which the controller handles through
``Phi^{-1}`` and ``Phi^T s``.

Domain: ``|theta| < pi/2`` (the pole above the horizontal). At the bound ``sec theta`` and therefore
the map are unbounded and ``Phi`` vanishes.

Default parameters: the classic benchmark of Barto, Sutton and Anderson, "Neuronlike adaptive
elements that can solve difficult learning control problems", IEEE Trans. SMC 13(5), 1983: cart
1.0 kg, pole 0.1 kg, half-length 0.5 m, g = 9.8 m/s^2; the pole is a uniform rod
(``J = m l^2 / 3``, the factor 4/3 of their equations).

Synchronisation (``x_d = 0``, chain 1 -> 2 -> 3, T = 0.5 s): the default gains of docs/theory.md §12 and
the default basis work unchanged: ``|Phi(0)| = 14.3`` lies between the quadrotor's 1.57 and the RIP's
45.6, the range for which the paper's ``Gamma = F = I6`` were chosen.
"""

from __future__ import annotations

import math

from .base import DomainBound, Plant, PlantDefinition, PlantHeader, derive_on_demand, parameter_symbols
from .parameter_domains import nonnegative, positive

__all__ = ["cartpole", "CARTPOLE_PARAMETERS"]

#: Barto, Sutton & Anderson (1983), SI; ``l_pole`` is the half-length, ``J_pole = m l^2 / 3``.
CARTPOLE_PARAMETERS = {"M_cart": 1.0, "m_pole": 0.1, "l_pole": 0.5, "J_pole": 0.1 * 0.5**2 / 3, "grav": 9.8}

#: The names, domain and units, as plain data; the symbolic definition below is built from them.
_HEADER = PlantHeader(
    name="cartpole", parameters=CARTPOLE_PARAMETERS, states=("x", "xdot", "theta", "thetadot"), inputs=("F",),
    cascaded=("x1", "x2", "x3", "x4"),
    domain=(DomainBound("theta", math.pi / 2, "the pole is horizontal: sec(theta) is unbounded "
                        "and Phi = df1/dx3 g vanishes"),),
    parameter_domains={
        "M_cart": positive("the cart's mass"), "m_pole": positive("the pole's mass"),
        "l_pole": positive("the distance from the pivot to the pole's centre of mass",
                           "at 0 the pole has no lever and L = (m l^2 + J)/(m l) is infinite"),
        "J_pole": nonnegative("the pole's inertia about its centre of mass"),
        "grav": positive("the gravitational acceleration", "the pole is inverted against gravity")},
    units={"x": "m", "xdot": "m/s", "theta": "rad", "thetadot": "rad/s", "F": "N",
           "x1": "m", "x2": "m/s", "x3": "rad", "x4": "rad/s",
           "M_cart": "kg", "m_pole": "kg", "l_pole": "m", "J_pole": "kg.m2", "grav": "m/s2"},
    invertible=True,
    descriptions={
        "x": "cart position", "xdot": "cart velocity", "theta": "pole angle from the upright",
        "thetadot": "pole angular rate", "F": "force on the cart",
        "x1": "cascaded position x + L ln(sec theta + tan theta) (the cart position at rest)",
        "x2": "rate of x1", "x3": "pole angle", "x4": "pole angular rate"},
    positions=("x",), groups={"pole angle": ("theta",)})


def _definition() -> PlantDefinition:
    import sympy as sp

    p, _ = parameter_symbols(CARTPOLE_PARAMETERS)
    M, m, l, J, grav = (p[k] for k in ("M_cart", "m_pole", "l_pole", "J_pole", "grav"))
    X, Xd, th, thd = sp.symbols(_HEADER.states)
    (F,) = sp.symbols(_HEADER.inputs)

    inertia = sp.Matrix([[M + m, m * l * sp.cos(th)], [m * l * sp.cos(th), m * l**2 + J]])
    forces = sp.Matrix([F + m * l * sp.sin(th) * thd**2, m * grav * l * sp.sin(th)])
    acc = inertia.LUsolve(forces)
    L = (m * l**2 + J) / (m * l)

    x1, x2, x3, x4 = sp.symbols(_HEADER.cascaded)
    delta = (M + m) * (m * l**2 + J) - (m * l * sp.cos(x3)) ** 2
    return PlantDefinition(
        name=_HEADER.name,
        parameters=_HEADER.parameters,
        z=sp.Matrix([X, Xd, th, thd]),
        u=sp.Matrix([F]),
        z_dot=sp.Matrix([Xd, acc[0], thd, acc[1]]),
        x=sp.Matrix([x1, x2, x3, x4]),
        x_of_z=sp.Matrix([X + L * sp.log(1 / sp.cos(th) + sp.tan(th)), Xd + L * thd / sp.cos(th), th, thd]),
        w=sp.zeros(0, 1),
        w_of_z=sp.zeros(0, 1),
        f1=sp.Matrix([grav * sp.tan(x3) + L * x4**2 * sp.sin(x3) / sp.cos(x3) ** 2]),
        f2=sp.Matrix([((M + m) * m * grav * l * sp.sin(x3) - (m * l) ** 2 * sp.sin(x3) * sp.cos(x3) * x4**2) / delta]),
        g=sp.Matrix([[-m * l * sp.cos(x3) / delta]]),
        z_of_x=sp.Matrix([x1 - L * sp.asinh(sp.tan(x3)), x2 - L * x4 / sp.cos(x3), x3, x4]),
        **_HEADER.definition_data(),
    )


_PLANT: Plant | None = None


def cartpole() -> Plant:
    """The cart-pole, derived from its symbolic definition.

    Returns
    -------
    Plant
        One channel (n = 1): ``x1`` is the cart position shifted by ``L ln(sec theta + tan theta)``;
        the derivation is done once and cached.

    Examples
    --------
    >>> import numpy as np
    >>> plant = cartpole()
    >>> p = plant.parameter_vector()
    >>> z = [0.2, 0.0, 0.1, 0.0]
    >>> np.allclose(plant.from_cascaded(plant.to_cascaded(z, p), p), z)
    True
    >>> round(float(plant.controller_terms(np.zeros(4), [], p)[2]), 2)  # Phi at the origin
    -14.34
    """
    global _PLANT
    if _PLANT is None:
        _PLANT = derive_on_demand(_HEADER, _definition)
    return _PLANT
