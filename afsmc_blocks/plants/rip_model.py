"""Rotating inverted pendulum (paper eq. 35-37, Table 1; docs/theory.md §8).

Original state ``z = [q1, p1, q2, p2]`` with the input ``u = q2''``; the cascaded form
is eq. 37 with the square on ``(x2 - k1 r x4)`` restored (docs/theory.md §13 #12).
"""

from __future__ import annotations

import math

from .base import DomainBound, Plant, PlantDefinition, PlantHeader, derive_on_demand, parameter_symbols
from .parameter_domains import nonnegative, positive

__all__ = ["rip", "RIP_PARAMETERS"]

#: Table 1 (SI). Superscripts of eq. 36 are link indices: J2, m2 of the vertical link.
RIP_PARAMETERS = {"J2": 1.98e-4, "m2": 0.0538, "L1": 0.215, "l1": 0.1075, "l2": 0.1075, "grav": 9.81}

#: The names, domain and units, as plain data; the symbolic definition below is built from them.
_HEADER = PlantHeader(
    name="rip", parameters=RIP_PARAMETERS, states=("q1", "p1", "q2", "p2"), inputs=("u",),
    cascaded=("x1", "x2", "x3", "x4"),
    domain=(DomainBound("q2", math.pi / 2, "the pendulum is horizontal: tan q2 is unbounded"),),
    parameter_domains={
        "J2": nonnegative("the pendulum's inertia about its centre of mass"),
        "m2": positive("the pendulum's mass"),
        "L1": positive("the arm's length"),
        "l1": positive("the distance to the pendulum's centre of mass in k2 = grav l1 / (L1 l2)",
                       "at 0, gravity has no lever: Phi = k2 at the origin vanishes"),
        "l2": positive("the pendulum's length to its centre of mass"),
        "grav": positive("the gravitational acceleration", "the pendulum is inverted against gravity")},
    units={"q1": "rad", "p1": "rad/s", "q2": "rad", "p2": "rad/s", "u": "rad/s2",
           "x1": "rad", "x2": "rad/s", "x3": "1", "x4": "1/s",  # x3 = tan q2 is a pure number
           "J2": "kg.m2", "m2": "kg", "L1": "m", "l1": "m", "l2": "m", "grav": "m/s2"},
    invertible=True,
    descriptions={
        "q1": "arm angle", "p1": "arm angular rate", "q2": "pendulum angle from the upright",
        "p2": "pendulum angular rate", "u": "pendulum angular acceleration (the actuated input q2'')",
        "x1": "cascaded position q1 + k1 ln(sec q2 + tan q2) (q1 at rest)", "x2": "rate of x1",
        "x3": "tan of the pendulum angle", "x4": "rate of x3"},
    positions=("q1",), groups={"pendulum angle": ("q2",)})


def _definition() -> PlantDefinition:
    import sympy as sp

    p, _ = parameter_symbols(RIP_PARAMETERS)
    k1 = (p["J2"] + p["m2"] * p["l2"] ** 2) / (p["m2"] * p["L1"] * p["l2"])
    k2 = p["grav"] * p["l1"] / (p["L1"] * p["l2"])
    k3 = p["l2"] / p["L1"]

    q1, p1, q2, p2 = sp.symbols(_HEADER.states)
    (u,) = sp.symbols(_HEADER.inputs)
    z_dot = sp.Matrix([p1, k2 * sp.tan(q2) + k3 * sp.sin(q2) * p1**2 - k1 / sp.cos(q2) * u, p2, u])
    x_of_z = sp.Matrix([
        q1 + k1 * sp.log(1 / sp.cos(q2) + sp.tan(q2)),
        p1 + k1 * p2 / sp.cos(q2),
        sp.tan(q2),
        (1 + sp.tan(q2) ** 2) * p2,
    ])

    x1, x2, x3, x4 = sp.symbols(_HEADER.cascaded)
    r = 1 / sp.sqrt(1 + x3**2)
    f1 = sp.Matrix([x3 * (k2 + k3 * r * (x2 - k1 * r * x4) ** 2 + k1 * r**3 * x4**2)])
    f2 = sp.Matrix([2 * x3 * x4**2 / (1 + x3**2)])
    g = sp.Matrix([[1 + x3**2]])
    z_of_x = sp.Matrix([x1 - k1 * sp.asinh(x3), x2 - k1 * x4 * r, sp.atan(x3), x4 / (1 + x3**2)])

    return PlantDefinition(
        name=_HEADER.name,
        parameters=_HEADER.parameters,
        z=sp.Matrix([q1, p1, q2, p2]),
        u=sp.Matrix([u]),
        z_dot=z_dot,
        x=sp.Matrix([x1, x2, x3, x4]),
        x_of_z=x_of_z,
        w=sp.zeros(0, 1),
        w_of_z=sp.zeros(0, 1),
        f1=f1,
        f2=f2,
        g=g,
        z_of_x=z_of_x,
        **_HEADER.definition_data(),
    )


_PLANT: Plant | None = None


def rip() -> Plant:
    """The rotating inverted pendulum, derived from its symbolic definition.

    Returns
    -------
    Plant
        One channel (n = 1); the derivation is done once and cached.

    Examples
    --------
    >>> import numpy as np
    >>> plant = rip()
    >>> p = plant.parameter_vector()
    >>> x = plant.to_cascaded([0.1, 0.0, 0.05, 0.0], p)
    >>> np.allclose(plant.from_cascaded(x, p), [0.1, 0.0, 0.05, 0.0])
    True
    """
    global _PLANT
    if _PLANT is None:
        _PLANT = derive_on_demand(_HEADER, _definition)
    return _PLANT
