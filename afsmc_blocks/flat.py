"""The flattened engine: a whole network as one vectorised right-hand side (ARCHITECTURE principle 4).

:func:`simulate_flat` runs the same network as :func:`afsmc_blocks.simulate` (the same plants,
controller law, links and graph) without visiting the diagram block by block. Agents that share a
plant and controller settings form a group, and each group is evaluated with numpy operations over
its agent axis. The controller law is the object the python-control block calls too
(:class:`~afsmc_blocks.controllers.AFSMCLaw`), and the plant functions are the lambdified ones of
its symbolic definition. The integration is the block engine's: fixed-step RK4 on a step that
divides every delay (:func:`~afsmc_blocks.simulate.delay_step`). A link of delay ``T = m h``
delivers at stage ``j`` of step ``n`` the packet recorded at stage ``j`` of step ``n - m``, and the
t = 0 packet before t = 0 (SPEC §10). So the two engines agree to rounding error, and their
results have the same columns.

Two backends run it (``backend=``): numpy, as above, and C (:mod:`afsmc_blocks.flat_compiled`): the
same steps, stages, ring and checks, compiled from C generated per kind of agent from the same
symbolic definitions, 100-1000 times faster. ``auto`` uses C when gcc is installed and the links
are exact (Padé networks stay on numpy). Both agree to rounding error.

The exact-delay history is one ring of ``m_max + 1`` steps. It holds the four stage packets of
every agent that sends over a delayed link, so its memory is set by the longest delay, not by
the horizon.

``method="bs23"`` or ``"dopri5"`` integrates with error-controlled steps instead
(:mod:`afsmc_blocks.flat_adaptive`, C backend only): the delayed packets are rebuilt from the
senders' plant states interpolated by the method's dense output, and the delays need no common
step. ``rk4`` stays the default: it is the block engine's semantics.

:func:`flat_system` builds the same network as one ``ct.NonlinearIOSystem``, with Padé links as
states, so every python-control tool (``input_output_response``, ``linearize``, ...) works on it.
"""

from __future__ import annotations

from dataclasses import dataclass

import control as ct
import numpy as np
import scipy.sparse as sparse

from .controllers import PACKET_FIELDS, AFSMCLaw
from .delay import pade_delay
from .errors import CompiledBackendError, SimulationDivergedError
from .network import AGENT_SIGNALS, Network, signal_label
from .plants.base import Plant
from .simulate import SimulationResult, _check_horizon, _drive, _initial_vector, _RK4Run, _run_rk4, _time_grid

__all__ = ["simulate_flat", "flat_system", "resolve_backend", "BACKENDS", "METHODS"]


class _Rows:
    """The rows ``X[index]`` of a state vector: a reshaped view when the agents' blocks are
    consecutive with a fixed stride (the layout of build_network), else fancy indexing."""

    def __init__(self, index: np.ndarray, block_start: int, stride: int):
        self.index = index
        rows, width = index.shape
        offset = int(index[0, 0]) - block_start if rows and width else 0
        regular = rows and width and np.array_equal(
            index, block_start + offset + stride * np.arange(rows)[:, None] + np.arange(width))
        self.view = (block_start, block_start + rows * stride, stride, offset, offset + width) if regular else None

    def get(self, x: np.ndarray) -> np.ndarray:
        if self.view is None:
            return x[self.index]
        start, stop, stride, first, last = self.view
        return x[start:stop].reshape(-1, stride)[:, first:last]

    def set(self, x: np.ndarray, values: np.ndarray) -> None:
        if self.view is None:
            x[self.index] = values
        else:
            start, stop, stride, first, last = self.view
            x[start:stop].reshape(-1, stride)[:, first:last] = values


@dataclass
class _Group:
    """Agents that share a plant and controller settings, evaluated together."""

    law: AFSMCLaw
    rows: np.ndarray  # 0-based agent indices
    z: _Rows  # plant states
    c: _Rows  # controller states (theta_hat, xi_hat)
    p_true: np.ndarray
    domain: list[tuple[int, float]]
    out_cols: np.ndarray  # (N_g, signals) positions among the diagram outputs

    @property
    def plant(self) -> Plant:
        return self.law.plant


@dataclass
class _Stage:
    """One evaluation: the derivative and what a sample needs."""

    xdot: np.ndarray
    delivered: np.ndarray  # (L, 5n) what every link delivers
    packets: np.ndarray  # (N, 5n) every agent's packet
    parts: list  # per group: [u, x, w, own, sliding] (Z stands in for u until the control is known)


def _stack_columns(vectors: list[np.ndarray]) -> np.ndarray:
    """Parameter vectors of a group: one vector if they are all equal, else one column per agent."""
    stacked = np.stack(vectors, axis=1)
    return stacked[:, 0].copy() if np.all(stacked == stacked[:, :1]) else stacked


class _FlatNetwork:
    """A network compiled for vectorised evaluation, with exact links (``pade_order=None``) or
    Padé links of the given order as states."""

    def __init__(self, network: Network, pade_order: int | None):
        self.network, self.n, self.n_agents = network, network.agents[0].plant.n, network.n_agents
        self.pade_order = pade_order
        # the layout of build_network's diagram: plant<i>, afsmc<i> in agent order, then the links
        # (derived from the blocks, so the flat engine never needs the python-control diagram)
        offsets, names, owners, initial = {}, [], [], []
        position = 0
        for block in network.blocks.values():
            if hasattr(block, "afsmc_link"):
                continue  # links: exact ones have no state, Padé states are laid out below
            offsets[block.name] = position
            names += [f"{block.name}_{label}" for label in block.state_labels]
            owners += [block.name] * block.nstates
            initial.append(block.afsmc_initial_state)
            position += block.nstates
        self.agent_states = position
        self._build_links(network, position, names, owners)
        self.state_labels, self.owners = names, owners
        self.initial_state = np.concatenate(initial + [np.zeros(len(names) - position)])
        outputs = [signal_label(i, name, c) for i, spec in enumerate(network.agents, start=1) for name in AGENT_SIGNALS
                   for c in range(len(spec.plant.measured_names) if name == "w" else self.n)]
        outputs += [f"link{j}to{i}_{fld}[{c}]" for j, i in self.links for fld in PACKET_FIELDS for c in range(self.n)]
        self.output_labels = outputs
        out_index = {label: k for k, label in enumerate(outputs)}
        self.link_cols = np.array([[out_index[f"link{j}to{i}_{fld}[{c}]"] for fld in PACKET_FIELDS
                                    for c in range(self.n)] for j, i in self.links], dtype=int).reshape(-1, 5 * self.n)
        self.groups = self._build_groups(network, offsets, out_index)

    def check_layout(self, network: Network) -> None:
        """Raise unless the network's diagram, if it has been built, has exactly this layout of states and
        outputs (a diagram not built yet is not built here: the flat engine does not need it)."""
        if not network.has_system:
            return
        system = network.system
        for what, ours, theirs in (("states", self.state_labels, system.state_labels),
                                   ("outputs", self.output_labels, system.output_labels)):
            if list(theirs) != ours:
                raise ValueError(f"the network's diagram does not have the {what} of build_network's layout "
                                 "(plant<i>, afsmc<i>, then the links); the flat engine cannot map them")

    def _build_groups(self, network: Network, offsets: dict, out_index: dict) -> list[_Group]:
        members: dict = {}
        for i, spec in enumerate(network.agents, start=1):
            law = network.blocks[f"afsmc{i}"].afsmc_law
            members.setdefault(law.key, []).append((i, spec, law))
        groups = []
        for agents in members.values():
            law = AFSMCLaw.stack([law for _, _, law in agents])
            plant = law.plant
            nz, nc = len(plant.state_names), 2 * plant.n * law.settings.basis.size
            z_index = np.array([offsets[f"plant{i}"] + np.arange(nz) for i, _, _ in agents]).reshape(-1, nz)
            c_index = np.array([offsets[f"afsmc{i}"] + np.arange(nc) for i, _, _ in agents]).reshape(-1, nc)
            start = int(z_index[0, 0])  # agent blocks plant<i>, afsmc<i> back to back: one (N_g, nz + nc) view
            counts = {name: len(plant.measured_names) if name == "w" else plant.n for name in AGENT_SIGNALS}
            out_cols = np.array([[out_index[signal_label(i, name, c)] for name in AGENT_SIGNALS
                                  for c in range(counts[name])] for i, _, _ in agents], dtype=int)
            domain = [(plant.state_names.index(b.state), b.limit) for b in plant.definition.domain]
            groups.append(_Group(law=law, rows=np.array([i - 1 for i, _, _ in agents]),
                                 z=_Rows(z_index, start, nz + nc), c=_Rows(c_index, start, nz + nc),
                                 domain=domain, out_cols=out_cols,
                                 p_true=_stack_columns([plant.parameter_vector(spec.parameters)
                                                        for _, spec, _ in agents])))
        return groups

    def _build_links(self, network: Network, position: int, names: list, owners: list) -> None:
        n = self.n
        self.links = list(network.delays)
        L = len(self.links)
        self.sender = np.array([j - 1 for j, _ in self.links], dtype=int)
        self.receiver = np.array([i - 1 for _, i in self.links], dtype=int)
        self.weight = np.array([network.graph.adjacency[i - 1, j - 1] for j, i in self.links], dtype=float)
        self.delay = np.array([network.delays[link] for link in self.links], dtype=float)
        self.unique_receivers = len(set(self.receiver.tolist())) == L
        self.incidence = sparse.csr_array((self.weight, (self.receiver, np.arange(L))), shape=(self.n_agents, L))
        self.feed = (self.delay == 0.0).astype(float)  # a T = 0 link passes the current packet
        self.pade_links = np.flatnonzero(self.delay > 0) if self.pade_order else np.zeros(0, dtype=int)
        if self.pade_order:
            signals = [f"{fld}[{c}]" for fld in PACKET_FIELDS for c in range(n)]
            realisations = [pade_delay(float(T), self.pade_order, ["u"]) for T in self.delay[self.pade_links]]
            q = self.pade_order
            self.pade_A = np.array([r.A for r in realisations]).reshape(-1, q, q)
            self.pade_B = np.array([r.B[:, 0] for r in realisations]).reshape(-1, q)
            self.pade_C = np.array([r.C[0] for r in realisations]).reshape(-1, q)
            self.feed[self.pade_links] = [r.D[0, 0] for r in realisations]
            self.pade_rest = -np.linalg.solve(self.pade_A, self.pade_B[:, :, None])[:, :, 0]
            self.pade_start = position
            for k in self.pade_links:
                name = "link{}to{}".format(*self.links[k])
                names += [f"{name}_{sig}_pade{r}" for sig in signals for r in range(q)]
                owners += [name] * (5 * n * q)
        self.any_feed = bool(np.any(self.feed))

    # ------------------------------------------------------------------ evaluation
    def receive(self, delivered: np.ndarray) -> np.ndarray:
        """``sum_j a_ij delivered_j`` per receiving agent, shape (N, k)."""
        if self.unique_receivers:
            out = np.zeros((self.n_agents, delivered.shape[1]))
            out[self.receiver] = self.weight[:, None] * delivered
            return out
        return self.incidence @ delivered

    def evaluate(self, t: float, X: np.ndarray, base: np.ndarray, feed: np.ndarray | None,
                 strict: bool = True) -> _Stage:
        """The network's derivative at ``(t, X)`` when the links deliver ``base + feed * packet``."""
        n, N = self.n, self.n_agents
        xdot = np.empty_like(X)
        head = np.empty((N, 4 * n))
        parts = []
        for g in self.groups:
            law, plant = g.law, g.plant
            Z = g.z.get(X)
            x = plant.to_cascaded(Z.T, law.p_model).T
            m = len(plant.measured_names)
            w = plant.measured(Z.T, law.p_model).T if m else np.empty((len(g.rows), 0))
            own = law.own_terms(t, x, w, strict=strict)
            head[g.rows] = own.packet_head()
            parts.append([Z, x, w, own])
        delivered_head = base[:, :4 * n]
        if feed is not None:
            delivered_head = delivered_head + feed[:, None] * head[self.sender]
        received = self.receive(delivered_head)
        s_all = np.empty((N, n))
        for g, part in zip(self.groups, parts):
            sl = g.law.sliding(t, part[3], received[g.rows].reshape(-1, 4, n), strict=strict)
            s_all[g.rows] = sl.s
            part.append(sl)
        delivered_s = base[:, 4 * n:]
        if feed is not None:
            delivered_s = delivered_s + feed[:, None] * s_all[self.sender]
        received_s = self.receive(delivered_s)
        for g, part in zip(self.groups, parts):
            Z, x, w, own, sl = part
            C = g.c.get(X)
            half = C.shape[1] // 2
            shape = (len(g.rows), n, half // n)
            u, dtheta, dxi = g.law.control(t, own, sl, received_s[g.rows], C[:, :half].reshape(shape),
                                           C[:, half:].reshape(shape), strict=strict)
            g.z.set(xdot, g.plant.dynamics(Z.T, u.T, g.p_true, g.law.p_model).T)
            g.c.set(xdot, np.concatenate([dtheta.reshape(len(g.rows), -1), dxi.reshape(len(g.rows), -1)], axis=1))
            part[0] = u
        packets = np.concatenate([head, s_all], axis=1)
        delivered = np.concatenate([delivered_head, delivered_s], axis=1)
        if len(self.pade_links):
            xl = self.pade_states(X)
            inputs = packets[self.sender[self.pade_links]]
            xdot[self.pade_start:] = (xl @ self.pade_A.transpose(0, 2, 1)
                                      + inputs[:, :, None] * self.pade_B[:, None, :]).reshape(-1)
        return _Stage(xdot=xdot, delivered=delivered, packets=packets, parts=parts)

    def pade_states(self, X: np.ndarray) -> np.ndarray:
        """The Padé link states, shape (L_pade, 5n, order)."""
        return X[self.pade_start:].reshape(len(self.pade_links), 5 * self.n, self.pade_order)

    def pade_base(self, X: np.ndarray) -> np.ndarray:
        """What the links deliver from their Padé states (``C x``), shape (L, 5n)."""
        base = np.zeros((len(self.links), 5 * self.n))
        if len(self.pade_links):
            base[self.pade_links] = (self.pade_states(X) @ self.pade_C[:, :, None])[:, :, 0]
        return base

    def current(self, t: float, X: np.ndarray) -> _Stage:
        """Evaluate with every link delivering the current packet (the t = 0 fixed point, SPEC §10)."""
        return self.evaluate(t, X, np.zeros((len(self.links), 5 * self.n)), np.ones(len(self.links)))

    def rest(self, X: np.ndarray, packets: np.ndarray) -> None:
        """Put the Padé states at the steady state of constant link inputs ``packets``."""
        if len(self.pade_links):
            inputs = packets[self.sender[self.pade_links]]
            X[self.pade_start:] = (inputs[:, :, None] * self.pade_rest[:, None, :]).reshape(-1)

    def sample(self, stage: _Stage) -> np.ndarray:
        """The diagram outputs ``agent<i>_<signal>[k]`` and ``link<j>to<i>_<field>[k]``."""
        n = self.n
        out = np.empty(len(self.output_labels))
        for g, (u, x, w, own, sl) in zip(self.groups, stage.parts):
            values = {"x1": x[:, :n], "x2": x[:, n:2 * n], "x3": x[:, 2 * n:3 * n], "x4": x[:, 3 * n:], "w": w,
                      "u": u, "f1": own.f1, "Jf": own.jf, "s": sl.s,
                      **{f"e{k + 1}": sl.e[:, k] for k in range(4)}}
            out[g.out_cols] = np.concatenate([values[name] for name in AGENT_SIGNALS], axis=1)
        out[self.link_cols] = stage.delivered
        return out

    def check(self, t: float, X: np.ndarray) -> None:
        """Raise :class:`SimulationDivergedError` for a non-finite state or a plant out of its domain."""
        if not np.isfinite(X).all():
            name = self.owners[int(np.argmin(np.isfinite(X)))]
            raise SimulationDivergedError(t, getattr(self.network.blocks[name], "afsmc_agent", None),
                                          f"non-finite state in block '{name}'")
        worst = None
        for g in self.groups:
            if not g.domain:
                continue
            Z = g.z.get(X)
            inside = np.ones(len(g.rows), dtype=bool)
            for col, limit in g.domain:
                inside &= np.abs(Z[:, col]) < limit
            if not inside.all():
                k = int(np.argmin(inside))
                if worst is None or g.rows[k] < worst[0]:
                    worst = (int(g.rows[k]), g, Z[k])
        if worst is not None:
            row, g, z = worst
            raise SimulationDivergedError(t, row + 1, g.plant.domain_violation(z))


def _pade_order_of(network: Network) -> int | None:
    """The Padé order of a network's links (``None`` for exact links)."""
    if network.delay_model != "pade":
        return None
    for (j, i), T in network.delays.items():
        if T > 0:
            return network.blocks[f"link{j}to{i}"].nstates // (5 * network.agents[j - 1].plant.n)
    return 1  # every link has T = 0: Padé or exact, they are identities


#: The backends of :func:`simulate_flat`: ``auto`` (C when it can, else numpy), ``numpy`` and ``c``.
BACKENDS = ("auto", "numpy", "c")
#: The integration methods of :func:`simulate_flat`: fixed-step ``rk4`` and the adaptive pairs of
#: :mod:`afsmc_blocks.flat_adaptive`.
METHODS = ("rk4", "bs23", "dopri5")


def resolve_backend(network: Network, backend: str = "auto") -> str:
    """The backend :func:`simulate_flat` runs a network with: ``numpy`` or ``c``.

    Parameters
    ----------
    network : Network
        From :func:`~afsmc_blocks.network.build_network`.
    backend : {"auto", "numpy", "c"}
        ``auto`` is ``c`` when gcc is installed and the network has exact links, else ``numpy``.

    Returns
    -------
    str

    Raises
    ------
    CompiledBackendError
        For ``c`` when the network has Padé links or there is no C compiler.
    ValueError
        For an unknown backend.
    """
    if backend not in BACKENDS:
        raise ValueError(f"unknown flat-engine backend '{backend}'; choose one of: {', '.join(BACKENDS)}")
    if backend == "numpy":
        return backend
    from .flat_compiled import unsupported_reason

    reason = unsupported_reason(pade=_pade_order_of(network) is not None)
    if reason is None:
        return "c"
    if backend == "c":
        raise CompiledBackendError(f"backend='c' cannot run this network: {reason}; use backend='numpy'")
    return "numpy"


def simulate_flat(network: Network, t_final: float, *, dt: float = 1e-3, x0=None, output_step: float | None = None,
                  progress: bool = False, consistent_start: bool | None = None,
                  backend: str = "auto", method: str = "rk4", rtol: float | None = None,
                  atol: float | None = None, max_step: float | None = None) -> SimulationResult:
    """Simulate a network with the flattened engine.

    Same semantics, step and samples as :func:`afsmc_blocks.simulate` (exact delays by the
    method of steps, RK4, constant pre-history ``P(0)``; Padé links as states for a network
    built with ``delay_model="pade"``), so the results compare column by column. The numpy
    backend evaluates the agents that share a plant and settings together (its cost grows
    with the number of such groups, not with N); the C backend
    (:mod:`afsmc_blocks.flat_compiled`) runs the whole integration in C generated from the
    symbolic definitions, and compiles it once per kind of agent, whatever N is.

    Parameters
    ----------
    network : Network
        A network from :func:`~afsmc_blocks.network.build_network`.
    t_final : float
        Horizon in seconds.
    dt : float, default 1e-3
        ``rk4``: largest integration step; the step used divides every delay (``result.step``).
        Adaptive methods: the first step tried, and the default sample spacing.
    x0 : array_like, optional
        Initial state in the order of ``network.system.state_labels`` (default: the network's; the
        diagram is not built for that, the order is known from the blocks).
    output_step : float, optional
        Spacing of the stored samples (rounded to a multiple of the step; default: every step).
    progress : bool, default False
        Show a tqdm progress bar.
    consistent_start : bool, optional
        Put Padé link states at the steady state of the constant pre-history (default: True
        unless ``x0`` is given).
    backend : {"auto", "numpy", "c"}, default "auto"
        ``c`` compiles the network's kinds of agents with gcc (cached; see
        :mod:`afsmc_blocks.flat_compiled`) and runs in C; it supports exact links only, so
        Padé networks stay on numpy. ``auto`` uses ``c`` when gcc is installed and the network
        is supported, else ``numpy``.
    method : {"rk4", "bs23", "dopri5"}, default "rk4"
        ``rk4``: classical RK4 on a fixed step with the stage-exact delay ring (the block
        engine's semantics, to rounding). ``bs23`` (Bogacki–Shampine 3(2)) and ``dopri5``
        (Dormand–Prince 5(4)): error-controlled steps with a delay history from their dense output, on
        the C backend only; the delays need no common step (:mod:`afsmc_blocks.flat_adaptive`).
    rtol, atol : float, optional
        Tolerances of an adaptive method's local error, ``atol + rtol * |x|`` per state
        (default 1e-7 and 1e-9).
    max_step : float, optional
        Largest step of an adaptive method (it never exceeds the shortest positive delay;
        default: no other limit).

    Returns
    -------
    SimulationResult
        With the labels of ``network.system``; ``history_bytes`` is the size of the delay ring.

    Raises
    ------
    SimulationDivergedError
        When a state becomes non-finite, a plant leaves its domain or ``Phi`` becomes
        singular (with time and agent).
    CompiledBackendError
        For ``backend="c"`` on a network it does not support (Padé links) or without a C compiler.
    DelayError
        If the delays have no common step.
    ValueError
        For an unknown backend, a bad horizon or an ``x0`` of the wrong size.
    TypeError
        If ``network`` is not a :class:`~afsmc_blocks.network.Network`.

    Examples
    --------
    >>> from afsmc_blocks import paper
    >>> result = simulate_flat(paper.rip_network(), 0.1, output_step=0.05)
    >>> result.t.round(3).tolist(), result.output_labels[0]
    ([0.0, 0.05, 0.1], 'agent1_x1[0]')
    """
    if not isinstance(network, Network):
        raise TypeError(f"simulate_flat() takes a Network from build_network, got {type(network).__name__}")
    _check_horizon(t_final, dt)
    tolerances = _adaptive_options(method, backend, rtol, atol, max_step, output_step)
    backend = resolve_backend(network, backend)
    model = _FlatNetwork(network, _pade_order_of(network))
    model.check_layout(network)
    exact = model.pade_order is None
    if tolerances is not None:
        from .flat_adaptive import run_adaptive
        from .flat_compiled import unsupported_reason

        if backend != "c":
            raise CompiledBackendError(f"method='{method}' runs on the C backend, which cannot run this network: "
                                       f"{unsupported_reason(pade=not exact)}; use method='rk4'")
        X, _ = _initial_vector(len(model.state_labels), model.initial_state, x0, False)
        return run_adaptive(model, X, float(t_final), method=method, first_step=float(dt), max_step=max_step,
                            output_step=output_step, progress=progress, **tolerances)
    h, n_steps, stride = _time_grid(t_final, dt, model.delay if exact else [], output_step)
    X, consistent_start = _initial_vector(len(model.state_labels), model.initial_state, x0, consistent_start)
    if backend == "c":
        return _run_compiled(model, X, h, n_steps, stride, progress)

    L, n = len(model.links), model.n
    steps = np.rint(model.delay / h).astype(int) if exact else np.zeros(L, dtype=int)
    delayed = np.flatnonzero(steps > 0)
    senders = np.unique(model.sender[delayed])
    slot = np.searchsorted(senders, model.sender[delayed])
    ring_len = int(steps.max(initial=0)) + 1
    ring = np.zeros((ring_len, 4, len(senders), 5 * n))
    delayed_steps = steps[delayed]
    all_delayed = len(delayed) == L
    feed = model.feed if model.any_feed else None
    zeros = np.zeros((L, 5 * n))

    def stage(step: int, j: int, t: float, x: np.ndarray):
        if exact:
            past = ring[(step - delayed_steps) % ring_len, j, slot]
            if all_delayed:
                base = past
            else:
                base = zeros.copy()
                base[delayed] = past
        else:
            base = model.pade_base(x)
        result = model.evaluate(t, x, base, feed)
        if exact and len(senders):
            ring[step % ring_len, j] = result.packets[senders]
        return result.xdot, result

    passes = 0
    with np.errstate(all="ignore"):
        if exact or consistent_start:
            start = model.current(0.0, X)  # the t = 0 packets (SPEC §10: the pre-history is P(0))
            passes = 1
            ring[...] = start.packets[senders]
            if consistent_start:
                model.rest(X, start.packets)
        run = _run_rk4(stage, X, h, n_steps, stride, sample=model.sample, check=model.check, progress=progress)
    return run.result(model, h, rhs_evaluations=run.evaluations + passes, history_bytes=ring.nbytes,
                      backend="numpy")


def _adaptive_options(method: str, backend: str, rtol: float | None, atol: float | None,
                      max_step: float | None, output_step: float | None) -> dict | None:
    """The tolerances of an adaptive ``method`` (None for ``rk4``), after checking every option.

    Raises
    ------
    ValueError
        For an unknown method, an adaptive method with ``backend="numpy"``, tolerances given to
        ``rk4``, or a tolerance, ``max_step`` or ``output_step`` that is not positive (and finite,
        but for ``max_step``).
    """
    if method not in METHODS:
        raise ValueError(f"unknown integration method '{method}'; choose one of: {', '.join(METHODS)}")
    options = {"rtol": rtol, "atol": atol, "max_step": max_step}
    if method == "rk4":
        given = [name for name, value in options.items() if value is not None]
        if given:
            raise ValueError(f"{', '.join(given)} set the adaptive methods' error control; method='rk4' takes a "
                             "fixed step dt (choose method='bs23' or 'dopri5', or drop them)")
        return None
    if backend == "numpy":
        raise ValueError(f"method='{method}' runs on the C backend; the numpy backend integrates with "
                         "method='rk4' only (use backend='auto' or 'c')")
    for name, value in {**options, "output_step": output_step}.items():
        if value is not None and not (value > 0 and (np.isfinite(value) or name == "max_step")):
            raise ValueError(f"{name} must be positive and finite{' (or inf)' if name == 'max_step' else ''}, "
                             f"got {value}")
    from .flat_adaptive import DEFAULT_ATOL, DEFAULT_RTOL

    return {"rtol": DEFAULT_RTOL if rtol is None else float(rtol),
            "atol": DEFAULT_ATOL if atol is None else float(atol)}


def _run_compiled(model: _FlatNetwork, X: np.ndarray, h: float, n_steps: int, stride: int,
                  progress: bool) -> SimulationResult:
    """:func:`simulate_flat`'s run with the C backend (exact links): the same start, steps and samples."""
    from .flat_compiled import CompiledRun, chunk_planner

    run = CompiledRun(model, h, stride)
    run.allocate(n_steps)
    run.start(X)  # the t = 0 packets fill the ring (SPEC §10: the pre-history is P(0))

    class Position:
        """The kernel's own step count: right even when Ctrl-C lands between two Python lines."""

        @property
        def step(self) -> int:
            return run.step

        @step.setter
        def step(self, value: int) -> None:
            pass  # the kernel keeps it

    steps, interrupted = _drive(lambda n0, n1, _: run.advance(X, n0, n1, final=False),
                                lambda: run.advance(X, n_steps, n_steps, final=True), n_steps, h,
                                progress=progress, chunk=chunk_planner(), position=Position())
    k = run.samples
    samples = _RK4Run(run.t_out[:k], run.y_out[:k], run.x_out[:k], interrupted,
                      4 * steps + (1 if not interrupted else 0))
    return samples.result(model, h, rhs_evaluations=samples.evaluations + 1, history_bytes=run.history_bytes,
                          backend="c")


def flat_system(network: Network, *, pade_order: int | None = None, strict: bool = True,
                name: str | None = None) -> ct.NonlinearIOSystem:
    """The whole network as one python-control system, with Padé links as states.

    Parameters
    ----------
    network : Network
        A network from :func:`~afsmc_blocks.network.build_network` (exact or Padé links).
    pade_order : int, optional
        Order of the Padé approximation of every link with ``T > 0``. Default: the
        network's own order for ``delay_model="pade"``, else 3 (as ``build_network``).
    strict : bool, default True
        Raise :class:`~afsmc_blocks.errors.SingularPhiError` for a singular ``Phi`` and
        :class:`~afsmc_blocks.errors.SimulationDivergedError` for non-finite signals
        (False: pseudo-inverse and NaN, like the block outside the afsmc engine).
    name : str, optional
        System name (default ``<network name>_flat``).

    Returns
    -------
    control.NonlinearIOSystem
        No inputs; the outputs of ``network.system`` (``agent<i>_<signal>[k]`` and
        ``link<j>to<i>_<field>[k]``); states ``plant<i>_*``, ``afsmc<i>_*`` and
        ``link<j>to<i>_<field>[k]_pade<r>``, the layout of the same network built with
        ``delay_model="pade"``. ``system.afsmc_initial_state`` is the network's initial
        state with the Padé states at rest (SPEC §10).

    Examples
    --------
    >>> import control as ct, numpy as np
    >>> from afsmc_blocks import paper
    >>> sys = flat_system(paper.rip_network(), pade_order=2)
    >>> sys.nstates, sys.noutputs
    (68, 46)
    >>> response = ct.input_output_response(sys, np.linspace(0, 0.1, 3), 0, X0=sys.afsmc_initial_state)
    >>> bool(np.all(np.isfinite(response.outputs)))
    True
    """
    if not isinstance(network, Network):
        raise TypeError(f"flat_system() takes a Network from build_network, got {type(network).__name__}")
    order = pade_order if pade_order is not None else (_pade_order_of(network) or 3)
    if int(order) != order or order < 1:
        raise ValueError(f"pade_order must be an integer >= 1, got {pade_order!r}")
    model = _FlatNetwork(network, int(order))
    feed = model.feed if model.any_feed else None
    cache: dict = {}

    def evaluate(t, x):
        key = (t, x.tobytes())
        if cache.get("key") != key:
            with np.errstate(all="ignore") if not strict else np.errstate():
                cache["value"] = model.evaluate(t, x, model.pade_base(x), feed, strict=strict)
            cache["key"] = key
        return cache["value"]

    system = ct.nlsys(lambda t, x, u, params: evaluate(t, np.asarray(x, dtype=float)).xdot,
                      lambda t, x, u, params: model.sample(evaluate(t, np.asarray(x, dtype=float))),
                      inputs=0, outputs=model.output_labels, states=model.state_labels,
                      name=name or f"{network.name}_flat", params={})
    x0 = model.initial_state.copy()
    with np.errstate(all="ignore"):
        model.rest(x0, model.current(0.0, x0).packets)
    system.afsmc_initial_state = x0
    return system
