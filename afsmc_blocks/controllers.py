"""Synchronised adaptive fuzzy sliding-mode controller blocks (SPEC §3-§5).

One block per agent. Inputs: the agent's own cascaded state ``x1..x4`` and measured
signals ``w`` (from its plant block), and the delayed packets
``P_j = [x1, x2, f1, Jf, s]`` of its in-neighbours. Outputs: the control ``u`` and the
agent's own packet. States: the adaptive consequents ``theta_hat`` and ``xi_hat``
(6 per channel each).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, fields, replace
from typing import NamedTuple

import control as ct
import numpy as np

from .errors import SimulationDivergedError, SingularPhiError
from .fuzzy import MF_LABELS, FuzzyBasis, gaussian_basis
from .plants.base import Plant

__all__ = ["ControllerSettings", "afsmc_controller", "AFSMCLaw", "OwnTerms", "Sliding", "PACKET_FIELDS", "VARIANTS",
           "PHI_MODES", "ADAPTIVE_SIGNS", "controller_state_names", "initial_controller_state", "non_finite_signals",
           "singular_phi"]

#: The broadcast packet of every agent (SPEC §7), in this order.
PACKET_FIELDS = ("x1", "x2", "f1", "Jf", "s")
#: ``proposed`` (eq. 21/22), ``conventional`` (no s-exchange), ``conventional_k`` (u_rb = Phi^-1 k).
VARIANTS = ("proposed", "conventional", "conventional_k")
#: How Phi is computed: ``model`` = df1/dx3 g (eq. 21), ``unit`` = I, ``exact`` = c3 G4 + H4.
PHI_MODES = ("model", "unit", "exact")
#: ``spec`` = the corrected plus sign of eq. 23/24 (SPEC §5.3); ``paper`` = the printed minus.
ADAPTIVE_SIGNS = ("spec", "paper")


def _choice(value: str, allowed: Sequence[str], what: str) -> str:
    if value not in allowed:
        raise ValueError(f"unknown {what} '{value}'; choose one of: {', '.join(allowed)}")
    return value


@dataclass(frozen=True)
class ControllerSettings:
    """Gains and options of the synchronised AFSMC (defaults: SPEC §12).

    Parameters
    ----------
    c1, c2, c3 : float
        Sliding-surface gains ``s = c1 e1 + c2 e2 + c3 e3 + e4``.
    c : float
        Robust gain of eq. 21/22.
    gamma, gamma_f : float
        ``Gamma = gamma I6`` and ``F = gamma_f I6`` of the adaptive laws.
    eta : float
        Amplitude of the sign function approximated by ``k`` (``xi_hat(0) = eta sign(c_r)``).
    basis : FuzzyBasis
        Membership functions (``W`` and ``psi = W``).
    variant : {"proposed", "conventional", "conventional_k"}
    phi_mode : {"model", "unit", "exact"}
    adaptive_sign : {"spec", "paper"}
        ``paper`` reproduces the printed (diverging) sign of eq. 23/24.
    phi_singular_tol : float
        ``Phi`` counts as singular when ``|det Phi| <= tol * max|Phi_ij|^n``.
    """

    c1: float = 3.0
    c2: float = 6.0
    c3: float = 3.0
    c: float = 3.0
    gamma: float = 1.0
    gamma_f: float = 1.0
    eta: float = 1.0
    basis: FuzzyBasis = field(default_factory=gaussian_basis)
    variant: str = "proposed"
    phi_mode: str = "model"
    adaptive_sign: str = "spec"
    phi_singular_tol: float = 1e-10

    def __post_init__(self):
        _choice(self.variant, VARIANTS, "controller variant")
        _choice(self.phi_mode, PHI_MODES, "phi_mode")
        _choice(self.adaptive_sign, ADAPTIVE_SIGNS, "adaptive_sign")
        for key in ("c1", "c2", "c3", "c", "gamma", "gamma_f", "eta", "phi_singular_tol"):
            value = getattr(self, key)
            if not (np.isfinite(value) and value >= 0):
                raise ValueError(f"controller gain {key} must be finite and >= 0, got {value!r}")

    def with_(self, **changes) -> ControllerSettings:
        """A copy with some fields changed (validated again)."""
        return replace(self, **changes)


def _settings_key(settings: ControllerSettings) -> tuple:
    """A hashable identity of the settings (the basis compared by value)."""
    values = []
    for f in fields(settings):
        value = getattr(settings, f.name)
        if isinstance(value, FuzzyBasis):
            value = (value.centres.tobytes(), value.sigma)
        values.append(value)
    return tuple(values)


def non_finite_signals(t: float, agent: int) -> SimulationDivergedError:
    """The error of a law whose inputs are not finite (also raised for the compiled flat engine).

    Parameters
    ----------
    t : float
        Time of the evaluation.
    agent : int
        The agent (from 1).
    """
    return SimulationDivergedError(t, agent, "non-finite signals reached the controller: "
                                   "the closed loop diverged within a step")


def singular_phi(t: float, agent: int, det: float, x: np.ndarray) -> SingularPhiError:
    """The error of a singular ``Phi`` (also raised for the compiled flat engine).

    Parameters
    ----------
    t : float
        Time of the evaluation.
    agent : int
        The agent (from 1).
    det : float
        ``det Phi``.
    x : ndarray, shape (4n,)
        The agent's cascaded state.
    """
    return SingularPhiError(t, agent, f"Phi is singular (det = {det:.3g}) at x = {np.round(x, 6).tolist()}")


class OwnTerms(NamedTuple):
    """What each agent computes from its own state (see :meth:`AFSMCLaw.own_terms`).

    Attributes
    ----------
    x : ndarray, shape (N, 4n)
        The agents' cascaded states.
    f1, jf : ndarray, shape (N, n)
        ``f1`` and ``Jf`` (eq. 6) from each agent's own model.
    phi : ndarray, shape (N, n, n)
        ``Phi`` per ``phi_mode``.
    """

    x: np.ndarray
    f1: np.ndarray
    jf: np.ndarray
    phi: np.ndarray

    def packet_head(self) -> np.ndarray:
        """The x-parts ``[x1, x2, f1, Jf]`` of each agent's packet, shape (N, 4n)."""
        n = self.f1.shape[1]
        return np.concatenate([self.x[:, :2 * n], self.f1, self.jf], axis=1)


class Sliding(NamedTuple):
    """Local errors and sliding variables (see :meth:`AFSMCLaw.sliding`).

    Attributes
    ----------
    e : ndarray, shape (N, 4, n)
        Local synchronisation errors ``e1..e4`` (eq. 5).
    s : ndarray, shape (N, n)
        Sliding variables.
    W : ndarray, shape (N, n, n_mf)
        Fuzzy basis ``W(s)`` per channel (``psi = W``).
    """

    e: np.ndarray
    s: np.ndarray
    W: np.ndarray


class AFSMCLaw:
    """The synchronised AFSMC law (SPEC §3-§5), vectorised over an agent axis.

    One object holds what is constant for a group of agents that share a plant and
    :class:`ControllerSettings`; its two methods evaluate the law for all of them at once
    (arrays with the agent axis first). The python-control block of
    :func:`afsmc_controller` calls it with one agent, the flattened engine
    (:mod:`afsmc_blocks.flat`) with a whole group: the law exists once.

    The law is split in three where the network couples it: :meth:`own_terms` needs only
    the agent's own state and gives the x-parts ``x1, x2, f1, Jf`` of its packet;
    :meth:`sliding` needs the x-parts of the received packets and gives ``s``;
    :meth:`control` also needs the received ``s_j``. An engine exchanges packets between
    the calls, so a link with ``T = 0`` closes no algebraic loop (SPEC §10).

    Parameters
    ----------
    plant : Plant
        The agents' plant (its ``controller_terms`` give ``f1``, ``Jf`` and ``Phi``).
    settings : ControllerSettings
        Gains and options shared by the group.
    agents : array_like of int, shape (N,)
        Agent numbers (from 1), for error messages.
    pinning : array_like, shape (N,)
        ``b_i``.
    in_degree : array_like, shape (N,)
        ``d_i = sum_j a_ij``.
    reference : array_like, shape (n,)
        The constant desired value ``x_d``.
    p_model : array_like, shape (P,) or (P, N)
        Plant parameters as the controllers assume them (one vector for all, or one column each).

    Raises
    ------
    ValueError
        If an agent has no neighbour and no pinning, or the reference has the wrong length.
    """

    def __init__(self, plant: Plant, settings: ControllerSettings, *, agents, pinning, in_degree, reference,
                 p_model):
        self.plant, self.settings = plant, settings
        self.agents = np.asarray(agents, dtype=int).reshape(-1)
        self.pinning = np.asarray(pinning, dtype=float).reshape(-1)
        self.in_degree = np.asarray(in_degree, dtype=float).reshape(-1)
        self.reference = np.asarray(reference, dtype=float).reshape(-1)
        self.p_model = np.asarray(p_model, dtype=float)
        n = plant.n
        if self.reference.shape != (n,):
            raise ValueError(f"agent {self.agents[0]}: reference needs {n} values (one per channel), "
                             f"got {self.reference.tolist()}")
        self.total = self.in_degree + self.pinning
        isolated = np.flatnonzero(self.total <= 0)
        if isolated.size:
            raise ValueError(f"agent {self.agents[isolated[0]]} has no neighbour and no pinning: "
                             "it cannot synchronise")
        self.leader = (self.in_degree == 0.0) & (self.pinning > 0.0)
        self.d_eff = np.where(self.leader, 1.0, self.total)
        # the same per-agent constants shaped to broadcast against (N, n) and (N, 4, n)
        self._all_leaders, self._any_leader = bool(self.leader.all()), bool(self.leader.any())
        self._b3, self._total3 = self.pinning[:, None, None], self.total[:, None, None]
        self._total2, self._in_degree2, self._d_eff2 = self.total[:, None], self.in_degree[:, None], self.d_eff[:, None]
        # x0, x0', x0'', x0''' of the constant reference
        self._reference_stack = np.vstack([self.reference, np.zeros((3, n))])
        self._sign = 1.0 if settings.adaptive_sign == "spec" else -1.0
        self.key = (id(plant), _settings_key(settings))

    @property
    def size(self) -> int:
        """Number of agents in the group."""
        return len(self.agents)

    @classmethod
    def stack(cls, laws: Sequence[AFSMCLaw]) -> AFSMCLaw:
        """One law for the agents of several laws that share a plant and settings.

        Parameters
        ----------
        laws : sequence of AFSMCLaw
            Laws with the same :attr:`key`; the agents keep their order.

        Raises
        ------
        ValueError
            If the laws differ in plant, settings or reference.
        """
        first = laws[0]
        for law in laws[1:]:
            if law.key != first.key or not np.array_equal(law.reference, first.reference):
                raise ValueError(f"agents {first.agents[0]} and {law.agents[0]} do not share a plant, "
                                 "controller settings and reference: they need separate laws")
        columns = [np.broadcast_to(law.p_model.reshape(len(law.p_model), -1), (len(law.p_model), law.size))
                   for law in laws]
        p_model = np.concatenate(columns, axis=1)
        if np.all(p_model == p_model[:, :1]):
            p_model = p_model[:, 0]
        return cls(first.plant, first.settings, agents=np.concatenate([law.agents for law in laws]),
                   pinning=np.concatenate([law.pinning for law in laws]),
                   in_degree=np.concatenate([law.in_degree for law in laws]),
                   reference=first.reference, p_model=p_model)

    def _check_finite(self, t: float, *arrays: np.ndarray) -> None:
        """Raise :class:`SimulationDivergedError` naming the first agent with a non-finite input."""
        for a in arrays:
            if not np.isfinite(a).all():
                break
        else:
            return
        finite = np.ones(self.size, dtype=bool)
        for a in arrays:
            finite &= np.isfinite(a.reshape(self.size, -1)).all(axis=1)
        if not finite.all():
            raise non_finite_signals(t, int(self.agents[np.argmin(finite)]))

    def own_terms(self, t: float, x: np.ndarray, w: np.ndarray, *, strict: bool = True) -> OwnTerms:
        """``f1``, ``Jf`` and ``Phi`` of every agent from its own state and model.

        Parameters
        ----------
        t : float
            Time (for error messages).
        x : ndarray, shape (N, 4n)
            Cascaded states.
        w : ndarray, shape (N, m)
            Measured signals.
        strict : bool, default True
            Raise :class:`~afsmc_blocks.errors.SimulationDivergedError` for a non-finite
            input (otherwise it propagates as NaN).

        Returns
        -------
        OwnTerms
        """
        st, n, N = self.settings, self.plant.n, self.size
        if strict:
            self._check_finite(t, x, w)
        if N == 1 and self.p_model.ndim == 1:  # numpy scalars are much faster than arrays of one
            terms = self.plant.controller_terms(x[0], w[0], self.p_model).reshape(1, -1)
        else:
            terms = self.plant.controller_terms(x.T, w.T, self.p_model).T.reshape(N, -1)
        if st.phi_mode == "model":
            phi = terms[:, 2 * n:2 * n + n * n].reshape(N, n, n)
        elif st.phi_mode == "exact":
            phi = (st.c3 * terms[:, 2 * n + n * n:2 * n + 2 * n * n].reshape(N, n, n)
                   + terms[:, 2 * n + 2 * n * n:].reshape(N, n, n))
        else:
            phi = np.broadcast_to(np.eye(n), (N, n, n))
        return OwnTerms(x=x, f1=terms[:, :n], jf=terms[:, n:2 * n], phi=phi)

    def sliding(self, t: float, own: OwnTerms, received: np.ndarray, *, strict: bool = True) -> Sliding:
        """Local errors ``e1..e4`` (eq. 5), the sliding variable ``s`` and ``W(s)``.

        Parameters
        ----------
        t : float
            Time, named in error messages.
        own : OwnTerms
            The agents' own terms (:meth:`own_terms`).
        received : ndarray, shape (N, 4, n)
            ``sum_j a_ij [x1, x2, f1, Jf]_j`` of the (delayed) packets each agent receives.
        strict : bool, default True
            Raise :class:`~afsmc_blocks.errors.SimulationDivergedError` for a non-finite input.

        Returns
        -------
        Sliding
        """
        st, N = self.settings, self.size
        if strict:
            self._check_finite(t, received)
        own_packet = own.packet_head().reshape(N, 4, -1)
        e = (self._b3 * self._reference_stack - self._total3 * own_packet) + received
        s = st.c1 * e[:, 0] + st.c2 * e[:, 1] + st.c3 * e[:, 2] + e[:, 3]
        return Sliding(e=e, s=s, W=st.basis(s))

    def control(self, t: float, own: OwnTerms, sliding: Sliding, received_s: np.ndarray, theta: np.ndarray,
                xi: np.ndarray, *, strict: bool = True) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The control ``u`` (eq. 15, 21, 22) and the adaptive derivatives (eq. 23, 24).

        Parameters
        ----------
        t : float
            Time (for error messages).
        own : OwnTerms
            What :meth:`own_terms` returned for the same agents.
        sliding : Sliding
            What :meth:`sliding` returned for them.
        received_s : ndarray, shape (N, n)
            ``sum_j a_ij s_j`` of the (delayed) packets each agent receives.
        theta, xi : ndarray, shape (N, n, n_mf)
            The adaptive consequents ``theta_hat`` and ``xi_hat``.
        strict : bool, default True
            Raise :class:`~afsmc_blocks.errors.SingularPhiError` for a singular ``Phi`` (and
            :class:`~afsmc_blocks.errors.SimulationDivergedError` for a non-finite input);
            otherwise use the pseudo-inverse.

        Returns
        -------
        u, dtheta, dxi : ndarray
            Shapes (N, n), (N, n, n_mf), (N, n, n_mf).
        """
        st, s, W = self.settings, sliding.s, sliding.W
        if strict:
            self._check_finite(t, received_s, theta, xi)
        u_fz = (theta * W).sum(axis=-1)
        k_robust = (xi * W).sum(axis=-1)
        if st.variant == "conventional_k":
            robust = k_robust
        elif self._all_leaders:
            robust = st.c * s + k_robust
        else:
            total = self._total2
            robust = (st.c / total) * s + k_robust
            if st.variant == "proposed":
                exchange = received_s - self._in_degree2 * s
                robust = robust - exchange / total
            if self._any_leader:
                robust = np.where(self.leader[:, None], st.c * s + k_robust, robust)
        u = u_fz + self._solve(t, own, robust, strict)
        phi_t_s = (s[:, None, :] @ own.phi)[:, 0, :]  # (Phi^T s) per agent
        dtheta = self._sign * st.gamma * W * (self._d_eff2 * phi_t_s)[:, :, None]
        dxi = self._sign * st.gamma_f * W * (self._d_eff2 * s)[:, :, None]
        return u, dtheta, dxi

    def _solve(self, t: float, own: OwnTerms, rhs: np.ndarray, strict: bool) -> np.ndarray:
        """``Phi^{-1} rhs`` per agent; a (near) singular ``Phi`` raises or falls back to the pseudo-inverse."""
        phi, (N, n) = own.phi, rhs.shape
        entries = phi.reshape(N, n * n).T  # rows: Phi_00, Phi_01, ... over the agents
        if n == 1:
            det = entries[0]
        elif n == 2:
            det = entries[0] * entries[3] - entries[1] * entries[2]
        else:
            det = np.linalg.det(phi)
        scale = np.abs(entries).max(axis=0)
        singular = ~np.isfinite(det) | (np.abs(det) <= self.settings.phi_singular_tol * scale**n)
        safe = np.where(singular, 1.0, det)
        if n == 1:
            out = rhs / safe[:, None]
        elif n == 2:
            r0, r1 = rhs.T
            out = np.empty_like(rhs)
            out[:, 0] = (entries[3] * r0 - entries[1] * r1) / safe
            out[:, 1] = (entries[0] * r1 - entries[2] * r0) / safe
        else:
            out = np.linalg.solve(np.where(singular[:, None, None], np.eye(n), phi), rhs[:, :, None])[:, :, 0]
        for k in np.flatnonzero(singular) if singular.any() else ():
            if strict:
                raise singular_phi(t, int(self.agents[k]), det[k], own.x[k])
            finite = np.isfinite(phi[k]).all() and np.isfinite(rhs[k]).all()
            out[k] = np.linalg.pinv(phi[k]) @ rhs[k] if finite else np.nan
        return out


def controller_state_names(n: int, basis: FuzzyBasis) -> list[str]:
    """State names ``theta_hat_<MF>[k]`` then ``xi_hat_<MF>[k]``, channel-major.

    Parameters
    ----------
    n : int
        Number of channels.
    basis : FuzzyBasis
        The membership functions (their count sets the names per channel).
    """
    labels = MF_LABELS if basis.size == len(MF_LABELS) else [f"MF{r}" for r in range(basis.size)]
    return [f"{name}_{lab}[{k}]" for name in ("theta_hat", "xi_hat") for k in range(n) for lab in labels]


def initial_controller_state(n: int, settings: ControllerSettings) -> np.ndarray:
    """``theta_hat(0) = 0`` and ``xi_hat(0) = eta sign(c_r)`` for every channel (SPEC §5.3).

    Parameters
    ----------
    n : int
        Number of channels.
    settings : ControllerSettings
        Supplies the basis and ``eta``.
    """
    xi0 = np.tile(settings.basis.sign_weights(settings.eta), n)
    return np.concatenate([np.zeros(n * settings.basis.size), xi0])


def afsmc_controller(plant: Plant, *, agent: int, neighbours: Mapping[int, float], pinning: float,
                     reference: Sequence[float], settings: ControllerSettings | None = None,
                     model_parameters: Mapping[str, float] | None = None,
                     name: str | None = None) -> ct.NonlinearIOSystem:
    """The synchronised AFSMC of one agent as a python-control block.

    Parameters
    ----------
    plant : Plant
        The agent's plant; the controller evaluates ``f1``, ``Jf`` and ``Phi`` from it.
    agent : int
        The agent's number (from 1), used in names and error messages.
    neighbours : mapping j -> a_ij
        In-neighbours whose delayed packets this agent receives.
    pinning : float
        ``b_i``; the agent uses the leader law (eq. 22/24) when it has no neighbours
        and ``b_i > 0``.
    reference : sequence of float
        The constant desired value ``x_d`` (length n); its derivatives are zero.
    settings : ControllerSettings, optional
        Gains and options; SPEC §12 defaults.
    model_parameters : mapping, optional
        Plant parameters as the controller assumes them (defaults: the plant's).
    name : str, optional
        Block name; default ``afsmc<agent>``.

    Returns
    -------
    control.NonlinearIOSystem
        Inputs ``x1[k]..x4[k]``, ``w[j]``, ``from<j>_<field>[k]``; outputs ``u[k]``,
        the packet ``x1[k], x2[k], f1[k], Jf[k], s[k]`` and the local synchronisation errors
        ``e1[k]..e4[k]`` (eq. 5); states
        :func:`controller_state_names`.

    Notes
    -----
    python-control's own simulators evaluate a diagram by fixed-point passes whose first
    pass feeds every block zeros (for the quadrotor: zero thrust, so ``Phi = 0``). Outside
    the afsmc engine the block therefore uses the pseudo-inverse where ``Phi`` is singular
    and returns NaN for non-finite inputs (which python-control reports as an "algebraic
    loop"). :func:`afsmc_blocks.simulate` sets ``block.strict = True`` for a run; the block
    then raises :class:`~afsmc_blocks.errors.SingularPhiError` or
    :class:`~afsmc_blocks.errors.SimulationDivergedError` with the time and the agent.
    """
    settings = settings or ControllerSettings()
    n, m, nmf = plant.n, len(plant.measured_names), settings.basis.size
    senders = sorted(neighbours)
    weights = np.array([neighbours[j] for j in senders], dtype=float)
    law = AFSMCLaw(plant, settings, agents=[agent], pinning=[float(pinning)], in_degree=[weights.sum()],
                   reference=reference, p_model=plant.parameter_vector(model_parameters))
    cache: dict = {}
    failed = (np.full(n * nmf * 2, np.nan), np.full(n * 6 + 4 * n, np.nan))
    no_packets = (np.zeros((1, 4, n)), np.zeros((1, n)))

    def evaluate(t, xc, u):
        key = (t, xc.tobytes(), u.tobytes(), block.strict)
        if cache.get("key") == key:
            return cache["value"]
        if not block.strict and not (np.all(np.isfinite(u)) and np.all(np.isfinite(xc))):
            return failed  # python-control reports the NaN as an algebraic loop; strict runs raise instead
        x = u[:4 * n]
        if senders:
            packets = u[4 * n + m:].reshape(len(senders), 5, n)
            received = (weights @ packets[:, :4, :].reshape(len(senders), 4 * n)).reshape(1, 4, n)
            received_s = (weights @ packets[:, 4, :]).reshape(1, n)
        else:
            received, received_s = no_packets
        own = law.own_terms(t, x.reshape(1, -1), u[4 * n:4 * n + m].reshape(1, m), strict=block.strict)
        sl = law.sliding(t, own, received, strict=block.strict)
        theta, xi = xc[:n * nmf].reshape(1, n, nmf), xc[n * nmf:].reshape(1, n, nmf)
        u_ctrl, dtheta, dxi = law.control(t, own, sl, received_s, theta, xi, strict=block.strict)
        value = (np.concatenate([dtheta.ravel(), dxi.ravel()]),
                 np.concatenate([u_ctrl[0], own.packet_head()[0], sl.s[0], sl.e.ravel()]))
        cache["key"], cache["value"] = key, value
        return value

    inputs = [f"x{k}[{c}]" for k in range(1, 5) for c in range(n)] + [f"w[{j}]" for j in range(m)]
    inputs += [f"from{j}_{fld}[{c}]" for j in senders for fld in PACKET_FIELDS for c in range(n)]
    outputs = [f"u[{c}]" for c in range(n)] + [f"{fld}[{c}]" for fld in PACKET_FIELDS for c in range(n)]
    outputs += [f"e{k}[{c}]" for k in range(1, 5) for c in range(n)]
    block = ct.nlsys(lambda t, xc, u, params: evaluate(t, xc, u)[0],
                     lambda t, xc, u, params: evaluate(t, xc, u)[1],
                     inputs=inputs, outputs=outputs, states=controller_state_names(n, settings.basis),
                     name=name or f"afsmc{agent}", params={})
    block.direct_feedthrough = True
    block.strict = False
    block.afsmc_agent = agent
    block.afsmc_role = "leader" if law.leader[0] else "follower"
    block.afsmc_law = law
    block.afsmc_initial_state = initial_controller_state(n, settings)
    return block
