"""Quadrotor (paper eq. 38, Table 3; docs/theory.md §9).

Full 12-state model with the altitude and yaw loops of docs/theory.md §9.2 closed inside the plant
(they use the *assumed* parameters, ``*_hat``). The under-actuated subsystem is cast in
the two-channel cascaded form of docs/theory.md §9.3: ``x`` via pitch/``u3``, ``y`` via roll/``u2``,
with the thrust ``u1``, the yaw ``psi`` and its rate as measured signals ``w``.
"""

from __future__ import annotations

import math

from .base import DomainBound, Plant, PlantDefinition, PlantHeader, derive_on_demand, parameter_symbols
from .parameter_domains import nonnegative, positive, real

__all__ = ["quadrotor", "QUADROTOR_PARAMETERS"]

#: Table 3 (SI), plus gravity, the rotor gyroscopic term J_r Omega_r (0 in the paper), the
#: altitude set-point and the PD gains of the altitude/yaw autopilot (docs/theory.md §9.2).
QUADROTOR_PARAMETERS = {
    "m": 2.0, "Ix": 1.25, "Iy": 1.25, "Iz": 2.2, "l": 0.2,
    "cd1": 0.012, "cd2": 0.012, "cd3": 0.012, "cd4": 0.012, "cd5": 0.012, "cd6": 0.012,
    "JrOmega": 0.0, "grav": 9.81,
    "z_ref": 0.0, "kz_p": 4.0, "kz_d": 4.0, "kpsi_p": 4.0, "kpsi_d": 4.0,
}

#: The names, domain and units, as plain data; the symbolic definition below is built from them.
_HEADER = PlantHeader(
    name="quadrotor", parameters=QUADROTOR_PARAMETERS,
    states=("x", "y", "z", "phi", "theta", "psi", "xdot", "ydot", "zdot", "phidot", "thetadot", "psidot"),
    inputs=("u3", "u2"), cascaded=("X1_0", "X1_1", "X2_0", "X2_1", "X3_0", "X3_1", "X4_0", "X4_1"),
    measured=("u1", "psi_m", "psidot_m"),
    domain=(
        DomainBound("phi", math.pi / 2, "roll past 90 degrees: thrust cannot hold altitude"),
        DomainBound("theta", math.pi / 2, "pitch past 90 degrees: thrust cannot hold altitude"),
    ),
    parameter_domains={
        "m": positive("the quadrotor's mass"), "Ix": positive("the inertia about x"),
        "Iy": positive("the inertia about y"), "Iz": positive("the inertia about z"),
        "l": positive("the arm length (rotor to centre)"),
        **{f"cd{k}": nonnegative(f"drag coefficient {k}", "drag dissipates energy") for k in range(1, 7)},
        "JrOmega": real("the rotors' angular momentum (its sign is the spin direction)"),
        "grav": positive("the gravitational acceleration", "the thrust holds the altitude against gravity"),
        "z_ref": real("the altitude set-point"),
        **{gain: positive(f"a gain of the altitude/yaw autopilot ({gain})",
                          "the inner PD loop is stable only for positive gains")
           for gain in ("kz_p", "kz_d", "kpsi_p", "kpsi_d")}},
    units={
        "x": "m", "y": "m", "z": "m", "phi": "rad", "theta": "rad", "psi": "rad",
        "xdot": "m/s", "ydot": "m/s", "zdot": "m/s", "phidot": "rad/s", "thetadot": "rad/s", "psidot": "rad/s",
        "u3": "N.m", "u2": "N.m", "u1": "N", "psi_m": "rad", "psidot_m": "rad/s",
        "X1_0": "m", "X1_1": "m", "X2_0": "m/s", "X2_1": "m/s", "X3_0": "rad", "X3_1": "rad",
        "X4_0": "rad/s", "X4_1": "rad/s",
        "m": "kg", "Ix": "kg.m2", "Iy": "kg.m2", "Iz": "kg.m2", "l": "m", "grav": "m/s2", "z_ref": "m",
        # drag: forces cd * v (translational), torques cd * l * rate and cd6 * rate (rotational)
        "cd1": "kg/s", "cd2": "kg/s", "cd3": "kg/s", "cd4": "kg.m/s", "cd5": "kg.m/s", "cd6": "kg.m2/s",
        "JrOmega": "kg.m2/s",  # rotor angular momentum
        "kz_p": "1/s2", "kz_d": "1/s", "kpsi_p": "1/s2", "kpsi_d": "1/s",
    },
    descriptions={
        "x": "position x", "y": "position y", "z": "altitude", "phi": "roll angle", "theta": "pitch angle",
        "psi": "yaw angle", "xdot": "velocity x", "ydot": "velocity y", "zdot": "climb rate",
        "phidot": "roll rate", "thetadot": "pitch rate", "psidot": "yaw rate",
        "u3": "pitch torque", "u2": "roll torque",
        "u1": "thrust of the altitude autopilot", "psi_m": "measured yaw angle", "psidot_m": "measured yaw rate",
        "X1_0": "position x", "X1_1": "position y", "X2_0": "velocity x", "X2_1": "velocity y",
        "X3_0": "pitch angle", "X3_1": "roll angle", "X4_0": "pitch rate", "X4_1": "roll rate"},
    positions=("x", "y"), groups={"attitude": ("phi", "theta", "psi")})


def _definition() -> PlantDefinition:
    import sympy as sp

    p, ph = parameter_symbols(QUADROTOR_PARAMETERS)
    X, Y, Z, phi, theta, psi, vx, vy, vz, wphi, wtheta, wpsi = sp.symbols(_HEADER.states)
    u3, u2 = sp.symbols(_HEADER.inputs)
    c, s = sp.cos, sp.sin

    # autopilot (docs/theory.md §9.2), built on the assumed model
    thrust = ph["m"] * (ph["grav"] + ph["kz_p"] * (ph["z_ref"] - Z) - ph["kz_d"] * vz) / (
        c(phi) * c(theta)) + ph["cd3"] * vz
    yaw_torque = ph["Iz"] * (-ph["kpsi_p"] * psi - ph["kpsi_d"] * wpsi) + ph["cd6"] * wpsi

    def translational(u1, roll, pitch, yaw):
        return sp.Matrix([
            (c(roll) * s(pitch) * c(yaw) + s(roll) * s(yaw)) * u1 / p["m"],
            (c(roll) * s(pitch) * s(yaw) - s(roll) * c(yaw)) * u1 / p["m"],
        ])

    def pitch_roll_drift(rate_pitch, rate_roll, rate_yaw):
        return sp.Matrix([
            rate_yaw * rate_roll * (p["Iz"] - p["Ix"]) / p["Iy"] - p["JrOmega"] / p["Iy"] * rate_roll
            - p["cd5"] * p["l"] / p["Iy"] * rate_pitch,
            rate_pitch * rate_yaw * (p["Iy"] - p["Iz"]) / p["Ix"] + p["JrOmega"] / p["Ix"] * rate_pitch
            - p["cd4"] * p["l"] / p["Ix"] * rate_roll,
        ])

    g_matrix = sp.diag(p["l"] / p["Iy"], p["l"] / p["Ix"])
    acc_xy = translational(thrust, phi, theta, psi) - sp.Matrix([p["cd1"] * vx, p["cd2"] * vy]) / p["m"]
    acc_pitch_roll = pitch_roll_drift(wtheta, wphi, wpsi) + g_matrix * sp.Matrix([u3, u2])
    z_dot = sp.Matrix([
        vx, vy, vz, wphi, wtheta, wpsi,
        acc_xy[0], acc_xy[1],
        c(phi) * c(theta) * thrust / p["m"] - p["grav"] - p["cd3"] * vz / p["m"],
        acc_pitch_roll[1], acc_pitch_roll[0],
        wphi * wtheta * (p["Ix"] - p["Iy"]) / p["Iz"] + yaw_torque / p["Iz"] - p["cd6"] * wpsi / p["Iz"],
    ])

    # cascaded form (docs/theory.md §9.3): x1 = [x; y], x2 = rates, x3 = [theta; phi], x4 = rates
    x1a, x1b, x2a, x2b, x3a, x3b, x4a, x4b = sp.symbols(_HEADER.cascaded)
    u1_m, psi_m, wpsi_m = sp.symbols(_HEADER.measured)
    f1 = translational(u1_m, x3b, x3a, psi_m) - sp.Matrix([p["cd1"] * x2a, p["cd2"] * x2b]) / p["m"]
    f2 = pitch_roll_drift(x4a, x4b, wpsi_m)

    return PlantDefinition(
        name=_HEADER.name,
        parameters=_HEADER.parameters,
        z=sp.Matrix([X, Y, Z, phi, theta, psi, vx, vy, vz, wphi, wtheta, wpsi]),
        u=sp.Matrix([u3, u2]),
        z_dot=z_dot,
        x=sp.Matrix([x1a, x1b, x2a, x2b, x3a, x3b, x4a, x4b]),
        x_of_z=sp.Matrix([X, Y, vx, vy, theta, phi, wtheta, wphi]),
        w=sp.Matrix([u1_m, psi_m, wpsi_m]),
        w_of_z=sp.Matrix([thrust, psi, wpsi]),
        f1=f1,
        f2=f2,
        g=g_matrix,
        **_HEADER.definition_data(),
    )


_PLANT: Plant | None = None


def quadrotor() -> Plant:
    """The quadrotor, derived from its symbolic definition.

    Returns
    -------
    Plant
        Two channels (n = 2): ``x`` through pitch and ``y`` through roll.

    Examples
    --------
    >>> plant = quadrotor()
    >>> plant.n, plant.input_names
    (2, ('u3', 'u2'))
    """
    global _PLANT
    if _PLANT is None:
        _PLANT = derive_on_demand(_HEADER, _definition)
    return _PLANT
