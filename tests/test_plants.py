"""Plants: symbolic consistency of the cascaded form, derived partials, maps, open-loop agreement."""

import numpy as np
import pytest
import sympy as sp
from scipy.integrate import solve_ivp

from afsmc_blocks.plants import get_plant, quadrotor, rip
from afsmc_blocks.plants.rip_model import RIP_PARAMETERS

RNG = np.random.default_rng(20261213)


def _random_state(plant, size):
    """Random original states inside the domain (tilts up to 0.5 rad, moderate rates)."""
    z = RNG.uniform(-0.5, 0.5, size=(size, len(plant.state_names)))
    return z


@pytest.mark.parametrize("name", ["rip", "quadrotor"])
def test_cascaded_form_is_the_original_model_in_new_coordinates(name):
    """d/dt T(z) along z' = F(z, u) equals the cascaded right-hand side at x = T(z) (200 points)."""
    plant = get_plant(name)
    d = plant.definition
    p = plant.parameter_vector()
    # the assumed model differs from the true one: the identity must hold for any p_hat
    p_hat = p * RNG.uniform(0.7, 1.3, size=p.size)
    jac = sp.lambdify(list(d.z) + [sp.Symbol(k) for k in d.parameters], d.x_of_z.jacobian(d.z), "numpy")
    worst = 0.0
    for z in _random_state(plant, 200):
        u = RNG.uniform(-2, 2, size=plant.n)
        zdot = plant.dynamics(z, u, p, p_hat)
        lhs = np.asarray(jac(*z, *p), float) @ zdot
        x = plant.to_cascaded(z, p)
        rhs = plant.cascaded_rhs(x, u, plant.measured(z, p_hat), p)
        worst = max(worst, np.max(np.abs(lhs - rhs) / (1 + np.abs(rhs))))
    assert worst <= 8e-13


def test_rip_unsquared_ocr_form_is_not_equivalent():
    """The OCR'd eq. 37 (square lost) fails the same identity: the check has teeth."""
    plant = rip()
    d = plant.definition
    x1, x2, x3, x4 = d.x
    k = {s: sp.Symbol(s) for s in RIP_PARAMETERS}
    k1 = (k["J2"] + k["m2"] * k["l2"] ** 2) / (k["m2"] * k["L1"] * k["l2"])
    k2 = k["grav"] * k["l1"] / (k["L1"] * k["l2"])
    k3 = k["l2"] / k["L1"]
    r = 1 / sp.sqrt(1 + x3**2)
    f1_ocr = x3 * (k2 + k3 * r * (x2 - k1 * r * x4) + k1 * r**3 * x4**2)
    f1_ocr = sp.lambdify(list(d.x) + list(k.values()), f1_ocr)
    p = plant.parameter_vector()
    z = np.array([0.3, 0.4, 0.35, -0.2])
    x = plant.to_cascaded(z, p)
    true_f1 = plant.cascaded_rhs(x, [0.0], [], p)[1]
    assert abs(f1_ocr(*x, *p) - true_f1) > 1e-3


def test_rip_constants_match_spec():
    p = RIP_PARAMETERS
    k1 = (p["J2"] + p["m2"] * p["l2"] ** 2) / (p["m2"] * p["L1"] * p["l2"])
    assert k1 == pytest.approx(0.659234, abs=1e-6)
    assert p["grav"] * p["l1"] / (p["L1"] * p["l2"]) == pytest.approx(45.627907, abs=1e-6)
    assert p["l2"] / p["L1"] == pytest.approx(0.5)
    plant = rip()
    terms = plant.controller_terms(np.zeros(4), [], plant.parameter_vector())
    assert terms[2] == pytest.approx(45.627907, abs=1e-6)  # Phi at the origin = k2


def test_rip_inverse_map_round_trip():
    plant = rip()
    p = plant.parameter_vector()
    for z in _random_state(plant, 50):
        np.testing.assert_allclose(plant.from_cascaded(plant.to_cascaded(z, p), p), z, atol=1e-13)


def test_quadrotor_has_no_inverse_map():
    with pytest.raises(ValueError, match="no inverse map"):
        quadrotor().from_cascaded(np.zeros(8), quadrotor().parameter_vector())


def _rip_hand_partials(x, p):
    """docs/theory.md §8.3 written out by hand, independently of sympy."""
    J2, m2, L1, l1, l2, grav = (p[k] for k in ("J2", "m2", "L1", "l1", "l2", "grav"))
    k1, k2, k3 = (J2 + m2 * l2**2) / (m2 * L1 * l2), grav * l1 / (L1 * l2), l2 / L1
    x1, x2, x3, x4 = x
    r = (1 + x3**2) ** -0.5
    rp = -x3 * r**3
    w = x2 - k1 * r * x4
    f1 = x3 * (k2 + k3 * r * w**2 + k1 * r**3 * x4**2)
    d2 = 2 * k3 * x3 * r * w
    d3 = (k2 + k3 * r * w**2 + k1 * r**3 * x4**2) + x3 * (
        k3 * rp * w**2 - 2 * k1 * k3 * r * rp * w * x4 + 3 * k1 * r**2 * rp * x4**2)
    d4 = 2 * k1 * x3 * r**2 * (r * x4 - k3 * w)
    jf = d2 * f1 + d3 * x4
    return f1, (0.0, d2, d3, d4), jf, d3 * (1 + x3**2)


def test_rip_derived_partials_match_spec_hand_formulas():
    plant = rip()
    pv = plant.parameter_vector()
    for z in _random_state(plant, 100):
        x = plant.to_cascaded(z, pv)
        f1, partials, jf, phi = _rip_hand_partials(x, RIP_PARAMETERS)
        np.testing.assert_allclose(plant.partials(x, [], pv), partials, rtol=1e-12, atol=1e-12)
        terms = plant.controller_terms(x, [], pv)
        np.testing.assert_allclose(terms[:3], [f1, jf, phi], rtol=1e-12)


@pytest.mark.parametrize("name", ["rip", "quadrotor"])
def test_derived_quantities_match_finite_differences(name):
    """df1/dx^k, Jf (eq. 6), Phi, G4, H4 against central differences of f1 and Jf."""
    plant = get_plant(name)
    n = plant.n
    pv = plant.parameter_vector()
    eps = 1e-6

    def f1(x, w):
        return plant.cascaded_rhs(x, np.zeros(n), w, pv)[n:2 * n]

    def jf(x, w):
        return plant.controller_terms(x, w, pv)[n:2 * n]

    def fd(fun, x, w):
        cols = []
        for k in range(4 * n):
            dx = np.zeros(4 * n)
            dx[k] = eps
            cols.append((fun(x + dx, w) - fun(x - dx, w)) / (2 * eps))
        return np.array(cols).T  # (n, 4n)

    for z in _random_state(plant, 20):
        x = plant.to_cascaded(z, pv)
        w = plant.measured(z, pv)
        jac = fd(f1, x, w)
        blocks = [jac[:, k * n:(k + 1) * n] for k in range(4)]
        np.testing.assert_allclose(plant.partials(x, w, pv).reshape(4, n, n), blocks, rtol=1e-6, atol=1e-7)
        g = plant.cascaded_rhs(x, np.eye(n)[0], w, pv)[3 * n:] - plant.cascaded_rhs(x, np.zeros(n), w, pv)[3 * n:]
        gmat = np.column_stack([plant.cascaded_rhs(x, e, w, pv)[3 * n:] -
                                plant.cascaded_rhs(x, np.zeros(n), w, pv)[3 * n:] for e in np.eye(n)])
        assert np.allclose(g, gmat[:, 0])
        x2, x4 = x[n:2 * n], x[3 * n:]
        jf_expected = blocks[0] @ x2 + blocks[1] @ f1(x, w) + blocks[2] @ x4
        terms = plant.controller_terms(x, w, pv)
        np.testing.assert_allclose(terms[n:2 * n], jf_expected, rtol=1e-6, atol=1e-7)
        np.testing.assert_allclose(terms[2 * n:2 * n + n * n].reshape(n, n), blocks[2] @ gmat, rtol=1e-6, atol=1e-7)
        np.testing.assert_allclose(terms[2 * n + n * n:2 * n + 2 * n * n].reshape(n, n), blocks[3] @ gmat,
                                   rtol=1e-6, atol=1e-7)
        djf = fd(jf, x, w)[:, 3 * n:]
        np.testing.assert_allclose(terms[2 * n + 2 * n * n:].reshape(n, n), djf @ gmat, rtol=1e-5, atol=1e-6)


def test_quadrotor_phi_at_hover_and_its_determinant():
    plant = quadrotor()
    pv = plant.parameter_vector()
    p = dict(zip(plant.parameter_names, pv))
    z = np.zeros(12)
    terms = plant.controller_terms(plant.to_cascaded(z, pv), plant.measured(z, pv), pv)
    hover = p["grav"] * p["l"] / p["Iy"]
    np.testing.assert_allclose(terms[4:8].reshape(2, 2), np.diag([hover, -hover]), atol=1e-12)
    assert hover == pytest.approx(1.5696)
    for z in _random_state(plant, 30):
        w = plant.measured(z, pv)
        phi = plant.controller_terms(plant.to_cascaded(z, pv), w, pv)[4:8].reshape(2, 2)
        u1, roll, pitch = w[0], z[3], z[4]
        expected = -(u1 / p["m"]) ** 2 * p["l"] ** 2 / (p["Ix"] * p["Iy"]) * np.cos(roll) ** 2 * np.cos(pitch)
        assert np.linalg.det(phi) == pytest.approx(expected, rel=1e-10)
        assert np.all(plant.partials(plant.to_cascaded(z, pv), w, pv)[12:] == 0)  # df1/dx4 = 0


def test_rip_original_and_cascaded_models_agree_in_open_loop():
    """Eq. 35 and the cascaded form from mapped initial conditions, same u(t), 1 s (docs/theory.md §8.2)."""
    plant = rip()
    pv = plant.parameter_vector()
    # q2(t) = 0.5 sin(2 pi t): u = q2'' and p2(0) = pi; q2 swings over +-0.5 rad
    z0 = np.array([0.1, 0.2, 0.0, np.pi])

    def u(t):
        return np.array([-0.5 * (2 * np.pi) ** 2 * np.sin(2 * np.pi * t)])

    opts = dict(method="DOP853", rtol=1e-12, atol=1e-13, dense_output=True)
    orig = solve_ivp(lambda t, z: plant.dynamics(z, u(t), pv, pv), (0, 1), z0, **opts)
    casc = solve_ivp(lambda t, x: plant.cascaded_rhs(x, u(t), [], pv), (0, 1), plant.to_cascaded(z0, pv), **opts)
    ts = np.linspace(0, 1, 201)
    zs = orig.sol(ts)
    assert orig.success and casc.success
    assert 0.49 < np.max(np.abs(zs[2])) <= 0.5 + 1e-9
    mapped = np.array([plant.to_cascaded(z, pv) for z in zs.T])
    assert np.max(np.abs(mapped - casc.sol(ts).T)) <= 1e-7


def test_unknown_parameter_and_plant_are_named():
    with pytest.raises(KeyError, match="no parameter 'Ixx'"):
        quadrotor().parameter_vector({"Ixx": 2.0})
    with pytest.raises(KeyError, match="known plants: rip, quadrotor"):
        get_plant("segway")


def test_domain_violation_names_the_state():
    assert "q2" in rip().domain_violation([0, 0, 1.6, 0])
    assert rip().domain_violation([0, 0, 1.5, 0]) is None
    z = np.zeros(12)
    z[4] = -1.6
    assert "theta" in quadrotor().domain_violation(z)


@pytest.mark.parametrize("name", ["rip", "quadrotor"])
def test_callables_vectorise_over_an_agent_axis(name):
    """One call on stacked agents equals one call per agent (what a flattened engine needs)."""
    plant = get_plant(name)
    pv = plant.parameter_vector()
    zs = _random_state(plant, 7)
    xs = np.array([plant.to_cascaded(z, pv) for z in zs])
    ws = np.array([plant.measured(z, pv) for z in zs]).reshape(7, -1)
    stacked = plant.controller_terms(xs.T, ws.T, pv)
    assert stacked.shape[1] == 7
    for k in range(7):
        # numpy's SIMD array kernels of sin/cos may differ from the scalar path by one ulp
        np.testing.assert_allclose(stacked[:, k], plant.controller_terms(xs[k], ws[k], pv), rtol=1e-14, atol=1e-15)
    us = RNG.normal(size=(7, plant.n))
    np.testing.assert_allclose(plant.dynamics(zs.T, us.T, pv, pv).T,
                               [plant.dynamics(z, u, pv, pv) for z, u in zip(zs, us)], rtol=1e-15)


# ---------------------------------------------------------------- parameter domains
@pytest.mark.parametrize("name", ["rip", "quadrotor", "inertia_wheel", "tora", "cartpole"])
def test_every_parameter_of_a_shipped_plant_has_a_domain_holding_its_default(name):
    header = get_plant(name).header
    assert set(header.parameter_domains) == set(header.parameters)
    for key, value in header.parameters.items():
        assert header.parameter_domains[key].contains(value), key
        assert header.parameter_problem(key, value) is None
    assert get_plant(name).definition.parameter_domains == header.parameter_domains  # built from the header


#: Parameters whose domain ends where the controller loses its authority: Phi(0) = df1/dx3 g vanishes (or is
#: undefined) at the bound, and is a finite non-zero number at the default.
_PHI_BOUNDS = [("rip", "l1"), ("rip", "grav"), ("tora", "e_rotor"), ("tora", "k_spring"), ("cartpole", "l_pole"),
               ("cartpole", "grav"), ("inertia_wheel", "grav")]


@pytest.mark.parametrize("name,key", _PHI_BOUNDS)
def test_a_domain_bound_is_where_phi_vanishes(name, key):
    plant = get_plant(name)
    definition = plant.definition
    at_origin = {symbol: 0 for symbol in definition.x}
    values = {sp.Symbol(k): v for k, v in plant.default_parameters.items()}
    phi = sp.Matrix(plant.Phi).subs(at_origin)
    nominal = complex(phi.subs(values)[0, 0])
    assert np.isfinite(nominal) and abs(nominal) > 1e-6
    bound = plant.header.parameter_domains[key].low
    at_bound = sp.limit(phi[0, 0].subs({s: v for s, v in values.items() if s.name != key}), sp.Symbol(key), bound,
                        dir="+")
    assert at_bound == 0 or not at_bound.is_finite
    assert plant.header.parameter_problem(key, bound) is not None


def test_a_value_outside_the_domain_is_named_with_plant_parameter_value_and_domain():
    header = get_plant("cartpole").header
    assert header.parameter_problem("m_pole", -0.1) == (
        "m_pole = -0.1 is not a possible value of the cartpole's m_pole (the pole's mass, kg): it must be > 0")
    assert header.parameter_problem("J_pole", 0.0) is None  # >= 0: a point mass on a massless rod
    assert "must be >= 0" in header.parameter_problem("J_pole", -1e-9)
    assert "must be > 0" in header.parameter_problem("grav", float("nan"))


def test_a_header_refuses_a_default_outside_its_domain_and_a_domain_of_no_parameter():
    from afsmc_blocks.plants import PlantHeader
    from afsmc_blocks.plants.parameter_domains import positive

    names = {"name": "toy", "states": ("q", "p"), "inputs": ("u",), "cascaded": ("x1", "x2", "x3", "x4")}
    with pytest.raises(ValueError, match="toy': the default m = -1.0 is not a possible value"):
        PlantHeader(parameters={"m": -1.0}, parameter_domains={"m": positive("a mass")}, **names)
    with pytest.raises(ValueError, match="parameter_domains names 'k', which is not a parameter"):
        PlantHeader(parameters={"m": 1.0}, parameter_domains={"k": positive("a stiffness")}, **names)
