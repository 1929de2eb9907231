"""Exact-delay simulation of a python-control diagram (method of steps, SPEC §10).

The diagram is integrated with the classical fixed-step RK4, on a step ``h`` that divides
every link delay (``h <= dt`` is chosen for that). A link with delay ``T = m h`` delivers,
at stage ``j`` of step ``n``, the value its input had at stage ``j`` of step ``n - m``, and
the constant value ``u(0)`` before ``t = 0``. That is exactly RK4 applied to the
method-of-steps system (the stacked ODE over ``[0, T], [T, 2T], ...``), so no history is
interpolated: the kinks at ``t = kT`` sit on the grid, and the scheme keeps order 4.
Memory per link is a ring of ``m + 1`` steps.

The diagram is evaluated as built: every block's own output and update functions, wired by
the interconnect's ``connect_map``, visited once per stage in an order that respects direct
feedthrough (python-control's own loop visits every block up to N+1 times per evaluation).
"""

from __future__ import annotations

import csv
import math
import warnings
from dataclasses import dataclass, field
from fractions import Fraction
from pathlib import Path

import control as ct
import numpy as np
from scipy.sparse.csgraph import connected_components

from .delay import ExactDelay
from .errors import AlgebraicLoopError, DelayError, SimulationDivergedError

__all__ = ["simulate", "SimulationResult", "DiagramEvaluator", "delay_step", "ENGINES"]

#: The simulation engines: the block diagram as built, and the flattened network (:mod:`afsmc_blocks.flat`).
ENGINES = ("blocks", "flat")


def _has_feedthrough(block) -> bool:
    flag = getattr(block, "direct_feedthrough", None)
    if flag is not None:
        return bool(flag)
    if isinstance(block, ct.StateSpace):
        return bool(np.any(block.D))
    return True  # an unknown block may use its input in its output


class DiagramEvaluator:
    """One-pass evaluation of a ``ct.InterconnectedSystem``: derivatives and every signal.

    Parameters
    ----------
    system : control.InterconnectedSystem
        The diagram. Blocks may declare ``direct_feedthrough = False``; StateSpace blocks
        are inspected (``D``); any other block is assumed to have feedthrough.

    Raises
    ------
    AlgebraicLoopError
        If a loop of feedthrough blocks has no state or delay to break it.
    """

    def __init__(self, system: ct.InterconnectedSystem):
        self.system = system
        self.blocks = list(system.syslist)
        self.connect_map = np.asarray(system.connect_map, dtype=float)
        self.input_map = np.asarray(system.input_map, dtype=float)
        self.output_map = np.asarray(system.output_map, dtype=float)
        self.n_block_outputs = self.connect_map.shape[1]
        xs = us = ys = 0
        self.slices = []
        for block in self.blocks:
            self.slices.append((slice(xs, xs + block.nstates), slice(us, us + block.ninputs),
                                slice(ys, ys + block.noutputs)))
            xs, us, ys = xs + block.nstates, us + block.ninputs, ys + block.noutputs
        self.order = self._evaluation_order()
        self.stateful = [k for k, b in enumerate(self.blocks) if b.nstates > 0]
        self.gathers = [self._gather(uk) for _, uk, _ in self.slices]
        feed = [_has_feedthrough(b) for b in self.blocks]
        # inputs of blocks without feedthrough are gathered after all outputs are known
        self.late_inputs = [k for k in range(len(self.blocks)) if not feed[k] and self.blocks[k].ninputs]
        self.feed = feed

    def _gather(self, uk: slice):
        """How a block's inputs come from block outputs: an index array when every input is
        one output with gain 1 (the usual wiring), else the dense rows of ``connect_map``."""
        rows = self.connect_map[uk]
        if rows.shape[0] and np.all((rows != 0).sum(axis=1) == 1) and np.all(rows[rows != 0] == 1):
            return np.argmax(rows != 0, axis=1)
        return rows

    def _evaluation_order(self) -> list[tuple[list[int], bool]]:
        """Groups of blocks in dependency order; a group is cyclic when its blocks feed each other
        directly (e.g. T = 0 links on a graph with cycles). Cyclic groups are evaluated by
        fixed-point passes: the packets converge in a few passes because ``s`` depends only on
        the x-parts of what a controller receives (SPEC §10)."""
        n_blocks = len(self.blocks)
        feed = [_has_feedthrough(b) for b in self.blocks]
        # block k depends directly on block q when one of k's inputs reads one of q's outputs and k has
        # feedthrough; from the nonzeros of connect_map at once (a loop over block pairs is O(blocks^2) calls)
        input_owner = np.repeat(np.arange(n_blocks), [b.ninputs for b in self.blocks])
        output_owner = np.repeat(np.arange(n_blocks), [b.noutputs for b in self.blocks])
        inputs, outputs = np.nonzero(self.connect_map)
        adjacency = np.zeros((n_blocks, n_blocks), dtype=bool)
        adjacency[input_owner[inputs], output_owner[outputs]] = True
        adjacency[~np.array(feed, dtype=bool)] = False
        _, labels = connected_components(adjacency, directed=True, connection="strong")
        members: dict[int, list[int]] = {}
        for k, label in enumerate(labels):
            members.setdefault(label, []).append(k)
        needs = {c: {labels[q] for k in ks for q in np.flatnonzero(adjacency[k])} - {c} for c, ks in members.items()}
        order, done = [], set()
        while len(done) < len(members):
            ready = [c for c in members if c not in done and needs[c] <= done]
            for c in ready:
                ks = members[c]
                order.append((ks, len(ks) > 1 or bool(adjacency[ks[0], ks[0]])))
            done.update(ready)
        return order

    def evaluate(self, t: float, x: np.ndarray, u_ext: np.ndarray | None = None):
        """Return ``(xdot, block_outputs, block_inputs)`` at ``(t, x)``."""
        y = np.zeros(self.n_block_outputs)
        ext = (self.input_map @ u_ext if u_ext is not None and u_ext.size
               else np.zeros(self.connect_map.shape[0]))
        u_all = ext.copy()

        def visit(k):
            xk, uk, yk = self.slices[k]
            if self.feed[k]:
                gather = self.gathers[k]
                u_all[uk] = ext[uk] + (y[gather] if gather.ndim == 1 else gather @ y)
            new = np.reshape(self.blocks[k]._out(t, x[xk], u_all[uk]), -1)
            changed = not np.array_equal(new, y[yk])
            y[yk] = new
            return changed

        for group, cyclic in self.order:
            if not cyclic:
                visit(group[0])
                continue
            for _ in range(len(group) + 2):
                if not any([visit(k) for k in group]):
                    break
            else:
                names = ", ".join(self.blocks[k].name for k in group)
                raise AlgebraicLoopError(
                    f"algebraic loop through blocks {names}: their outputs feed each other directly and do not "
                    "settle. Break the loop with a state or a delay > 0, or declare "
                    "block.direct_feedthrough = False where an output does not use the input")
        for k in self.late_inputs:
            uk, gather = self.slices[k][1], self.gathers[k]
            u_all[uk] = ext[uk] + (y[gather] if gather.ndim == 1 else gather @ y)
        xdot = np.empty_like(x)
        for k in self.stateful:
            xk, uk, _ = self.slices[k]
            xdot[xk] = np.reshape(self.blocks[k]._rhs(t, x[xk], u_all[uk]), -1)
        return xdot, y, u_all

    def system_outputs(self, y: np.ndarray, u_all: np.ndarray) -> np.ndarray:
        """The diagram's own outputs from all block outputs and inputs."""
        return self.output_map @ np.concatenate([y, u_all])


def delay_step(delays, dt: float) -> float:
    """The largest step ``h <= dt`` of which every positive delay is a whole multiple.

    Raises
    ------
    DelayError
        If the delays have no common step of at least ``dt / 1000`` (incommensurate).
    """
    positive = sorted({float(T) for T in delays if T > 0})
    if not positive:
        return float(dt)
    fractions = [Fraction(T).limit_denominator(10**9) for T in positive]
    num = math.gcd(*[f.numerator for f in fractions])
    den = math.lcm(*[f.denominator for f in fractions])
    common = num / den
    h = common / math.ceil(common / dt - 1e-9)
    exact = all(abs(T / h - round(T / h)) < 1e-6 for T in positive)
    if not exact or h < dt / 1000:
        raise DelayError(
            f"the link delays {positive} have no common step >= dt/1000 = {dt / 1000:g} s; "
            "round them to a common grid (e.g. multiples of dt)")
    return h


class _LinkHistory:
    """Stage values of one exact link over the last ``m + 1`` steps."""

    def __init__(self, block: ExactDelay, in_slice: slice, h: float):
        self.block, self.in_slice = block, in_slice
        self.m = int(round(block.delay / h))
        self.ring = np.zeros((self.m + 1, 4, block.ninputs))
        self.initial = np.zeros(block.ninputs)
        self.step = self.stage = 0

    def lookup(self, t: float) -> np.ndarray:
        past = self.step - self.m
        return self.initial if past < 0 else self.ring[past % (self.m + 1), self.stage]

    def record(self, u_all: np.ndarray) -> None:
        self.ring[self.step % (self.m + 1), self.stage] = u_all[self.in_slice]


@dataclass
class SimulationResult:
    """Trajectories of every diagram output and state on the output grid.

    Attributes
    ----------
    t : ndarray, shape (K,)
    outputs : ndarray, shape (K, n_outputs)
        Columns named by :attr:`output_labels` (diagram labels ``agent<i>_<signal>[k]``).
    states : ndarray, shape (K, n_states)
    step : float
        Integration step used.
    interrupted : bool
        True if the run was stopped with Ctrl-C; the trajectories end where it stopped.
    rhs_evaluations : int
        Right-hand-side evaluations of the whole network (four per RK4 step, plus the start).
    history_bytes : int
        Memory held by the exact-delay history (bounded by the longest delay, not the horizon).
    backend : str or None
        The flat engine's backend that ran (``numpy`` or ``c``); None for the block engine.
    method : str
        The integration method: ``rk4`` (fixed step), or an adaptive pair of the flat engine
        (``bs23``, ``dopri5``; then :attr:`step` is the mean accepted step).
    steps : int
        Steps taken (accepted steps for an adaptive method).
    rejected_steps : int
        Steps an adaptive method tried and rejected (0 for ``rk4``).
    """

    t: np.ndarray
    outputs: np.ndarray
    states: np.ndarray
    output_labels: list[str]
    state_labels: list[str]
    step: float
    interrupted: bool = False
    rhs_evaluations: int = 0
    history_bytes: int = 0
    backend: str | None = None
    method: str = "rk4"
    steps: int = 0
    rejected_steps: int = 0
    _index: dict = field(default_factory=dict, repr=False)

    def __post_init__(self):
        from .network import display_name

        for k, label in enumerate(self.output_labels):
            self._index[label] = ("outputs", k)
            self._index[display_name(label)] = ("outputs", k)
        for k, label in enumerate(self.state_labels):
            self._index.setdefault(label, ("states", k))

    def __getitem__(self, name: str) -> np.ndarray:
        """One signal or state by name (``agent1.x1[0]``, ``agent1_x1[0]`` or a state label)."""
        try:
            where, k = self._index[name]
        except KeyError:
            raise KeyError(f"no signal or state '{name}'; outputs are e.g. "
                           f"{', '.join(self.output_labels[:4])}, ...") from None
        return getattr(self, where)[:, k]

    def agent_signal(self, agent: int, signal: str) -> np.ndarray:
        """All channels of an agent's signal, shape (K, n)."""
        prefix = f"agent{agent}_{signal}["
        cols = [k for k, lab in enumerate(self.output_labels) if lab.startswith(prefix)]
        if not cols:
            raise KeyError(f"agent {agent} has no signal '{signal}'")
        return self.outputs[:, cols]

    @property
    def columns(self) -> list[str]:
        """CSV column names: ``t``, every output (``agent<i>.<signal>[k]``), every state."""
        from .network import display_name

        return ["t", *map(display_name, self.output_labels), *self.state_labels]

    def to_csv(self, path) -> Path:
        """Write ``t``, every output and every state as CSV; return the path."""
        path = Path(path)
        with path.open("w", newline="") as handle:
            writer = csv.writer(handle)
            writer.writerow(self.columns)
            writer.writerows(np.column_stack([self.t, self.outputs, self.states]).tolist())
        return path


def _network_parts(model):
    from .network import Network

    if isinstance(model, Network):
        return model.system, model.initial_state()
    if isinstance(model, ct.InterconnectedSystem):
        return model, None
    raise TypeError("simulate() takes a Network from build_network or a ct.InterconnectedSystem, "
                    f"got {type(model).__name__}")


def simulate(model, t_final: float, *, dt: float = 1e-3, x0=None, output_step: float | None = None,
             progress: bool = False, consistent_start: bool | None = None,
             engine: str = "blocks", backend: str = "auto", method: str = "rk4", rtol: float | None = None,
             atol: float | None = None, max_step: float | None = None) -> SimulationResult:
    """Simulate a diagram with exact transport delays.

    Parameters
    ----------
    model : Network or control.InterconnectedSystem
        A network from :func:`~afsmc_blocks.network.build_network`, or any diagram without
        external inputs (exact delay blocks, Padé blocks and ordinary blocks all work).
    t_final : float
        Horizon in seconds.
    dt : float, default 1e-3
        Largest integration step; the step used divides every delay (``result.step``).
    x0 : array_like, optional
        Initial diagram state (default: the network's; zeros for a bare diagram).
    output_step : float, optional
        Spacing of the stored samples (rounded to a multiple of the step; default: every step).
    progress : bool, default False
        Show a tqdm progress bar.
    consistent_start : bool, optional
        Put Padé link states at the steady state of the constant pre-history ``u(0)``
        (SPEC §10). Default: True unless ``x0`` is given.
    engine : {"blocks", "flat"}, default "blocks"
        ``blocks`` evaluates the diagram block by block, as built (any diagram);
        ``flat`` runs the same network as one vectorised right-hand side
        (:func:`afsmc_blocks.flat.simulate_flat`; needs a Network). Both use the same
        step, the same delay semantics and the same samples, so their results compare
        column by column.
    backend : {"auto", "numpy", "c"}, default "auto"
        The flat engine's backend (:func:`afsmc_blocks.flat.simulate_flat`): ``c`` runs the
        whole integration in C generated from the symbolic definitions, ``numpy`` in numpy;
        ``auto`` uses C when gcc is installed and the network has exact links. The block
        engine takes only ``auto``.
    method : {"rk4", "bs23", "dopri5"}, default "rk4"
        ``rk4``: the fixed step of both engines. ``bs23`` and ``dopri5``: the flat engine's
        error-controlled steps (C backend; see :func:`afsmc_blocks.flat.simulate_flat`).
    rtol, atol : float, optional
        Tolerances of an adaptive method.
    max_step : float, optional
        Largest step of an adaptive method.

    Returns
    -------
    SimulationResult

    Raises
    ------
    SimulationDivergedError
        When a state becomes non-finite or a plant leaves its domain (with time and agent).
    DelayError
        If the delays have no common step.
    CompiledBackendError
        For ``backend="c"`` on a network with Padé links, or without a C compiler.
    ValueError
        For an unknown engine or backend, a bad horizon or step, or an ``x0`` of the wrong size.
    TypeError
        If ``model`` is not a diagram, or the flat engine is given a bare diagram.
    """
    if engine not in ENGINES:
        raise ValueError(f"unknown engine '{engine}'; choose one of: {', '.join(ENGINES)}")
    if engine == "blocks" and backend != "auto":
        raise ValueError(f"backend='{backend}' selects how the flat engine runs; the block engine has no backends "
                         "(use engine='flat', or leave backend='auto')")
    if engine == "blocks" and (method != "rk4" or rtol is not None or atol is not None or max_step is not None):
        raise ValueError(f"method='{method}' (and rtol, atol, max_step) select the flat engine's adaptive steps; "
                         "the block engine integrates with method='rk4' (use engine='flat')")
    if engine == "flat":
        from .flat import simulate_flat
        from .network import Network

        if not isinstance(model, Network):
            raise TypeError("engine='flat' compiles a Network from build_network (its plants, controllers and "
                            f"graph); got {type(model).__name__}. Run a bare diagram with engine='blocks'")
        return simulate_flat(model, t_final, dt=dt, x0=x0, output_step=output_step, progress=progress,
                             consistent_start=consistent_start, backend=backend, method=method, rtol=rtol, atol=atol,
                             max_step=max_step)
    system, default_x0 = _network_parts(model)
    if system.ninputs:
        raise ValueError(f"diagram '{system.name}' has {system.ninputs} external inputs; "
                         "simulate() runs closed diagrams (connect or remove them)")
    _check_horizon(t_final, dt)
    ev = DiagramEvaluator(system)
    links = [(b, ev.slices[k][1]) for k, b in enumerate(ev.blocks) if isinstance(b, ExactDelay)]
    h, n_steps, stride = _time_grid(t_final, dt, [b.delay for b, _ in links], output_step)
    histories = [_LinkHistory(b, us, h) for b, us in links if b.delay > 0]
    x, consistent_start = _initial_vector(system.nstates, default_x0, x0, consistent_start)
    checks = [(getattr(b, "afsmc_agent", None), ev.slices[k][0], b.afsmc_domain_check)
              for k, b in enumerate(ev.blocks) if getattr(b, "afsmc_domain_check", None)]

    def stage(n, j, t, xs):
        for hist in histories:
            hist.step, hist.stage = n, j
        xdot, y, u_all = ev.evaluate(t, xs)
        for hist in histories:
            hist.record(u_all)
        return xdot, (y, u_all)

    strict = [b for b in ev.blocks if hasattr(b, "strict")]
    for hist in histories:
        hist.block.attach(hist.lookup)
    for block in strict:
        block.strict = True
    try:
        with np.errstate(all="ignore"):
            x, passes = _initialise(ev, x, histories, consistent_start)
            run = _run_rk4(stage, x, h, n_steps, stride, sample=lambda aux: ev.system_outputs(*aux),
                          check=lambda t, xs: _diverged(ev, t, xs, checks), progress=progress)
    finally:
        for hist in histories:
            hist.block.attach(None)
        for block in strict:
            block.strict = False
    return run.result(system, h, rhs_evaluations=run.evaluations + passes,
                      history_bytes=sum(hist.ring.nbytes for hist in histories))


def _check_horizon(t_final: float, dt: float) -> None:
    """Raise ``ValueError`` unless the horizon and the step are positive and finite.

    Parameters
    ----------
    t_final : float
        Horizon in seconds.
    dt : float
        Largest step in seconds.
    """
    if not (np.isfinite(t_final) and t_final > 0):
        raise ValueError(f"t_final must be positive and finite, got {t_final}")
    if not (np.isfinite(dt) and dt > 0):
        raise ValueError(f"dt must be positive and finite, got {dt}")


def _time_grid(t_final: float, dt: float, delays, output_step: float | None) -> tuple[float, int, int]:
    """The step ``h`` (:func:`delay_step`), the number of steps and the output stride of a run.

    Parameters
    ----------
    t_final : float
        Horizon in seconds (the last step ends at or just after it).
    dt : float
        Largest step.
    delays : iterable of float
        The exact link delays.
    output_step : float or None
        Spacing of the stored samples (``None``: every step).
    """
    h = delay_step(delays, dt)
    n_steps = max(1, math.ceil(t_final / h - 1e-9))
    stride = 1 if output_step is None else max(1, int(round(output_step / h)))
    return h, n_steps, stride


def _initial_vector(nstates: int, default, x0, consistent_start: bool | None) -> tuple[np.ndarray, bool]:
    """The initial state of a run and whether Padé states start at rest (default: unless ``x0`` is given).

    Parameters
    ----------
    nstates : int
        Expected size.
    default : ndarray or None
        The model's own initial state (``None``: zeros).
    x0 : array_like or None
        The caller's initial state.
    consistent_start : bool or None
        The caller's choice.

    Raises
    ------
    ValueError
        If ``x0`` has the wrong size.
    """
    if x0 is None:
        x = np.zeros(nstates) if default is None else np.asarray(default, dtype=float).copy()
    else:
        x = np.asarray(x0, dtype=float).reshape(-1).copy()
    if x.shape != (nstates,):
        raise ValueError(f"x0 needs {nstates} values, got {x.size}")
    return x, (x0 is None) if consistent_start is None else bool(consistent_start)


@dataclass
class _RK4Run:
    """What :func:`_run_rk4` collected: samples, and how much work it took.

    Attributes
    ----------
    times, outputs, states : list or ndarray
        One entry (row) per stored sample.
    interrupted : bool
        True if Ctrl-C stopped the run.
    evaluations : int
        Right-hand-side evaluations made.
    """

    times: list
    outputs: list
    states: list
    interrupted: bool
    evaluations: int

    def result(self, system, step: float, **extra) -> SimulationResult:
        """The samples as a :class:`SimulationResult` labelled like ``system``.

        Parameters
        ----------
        system : control.InputOutputSystem
            Supplies ``output_labels`` and ``state_labels``.
        step : float
            The step used.
        **extra
            Further fields of :class:`SimulationResult`.
        """
        extra.setdefault("steps", self.evaluations // 4)  # RK4: four evaluations a step (plus the start)
        return SimulationResult(t=np.asarray(self.times), outputs=np.asarray(self.outputs),
                                states=np.asarray(self.states),
                                output_labels=list(system.output_labels), state_labels=list(system.state_labels),
                                step=step, interrupted=self.interrupted, **extra)


class _Position:
    """The step a run has reached (read when Ctrl-C stops it)."""

    step = 0


def _drive(advance, finish, n_steps: int, h: float, *, progress: bool, chunk, position=None) -> tuple[int, bool]:
    """Run the steps of an engine in chunks, with a progress bar and Ctrl-C; shared by all engines.

    Parameters
    ----------
    advance : callable
        ``advance(n0, n1, position)`` makes steps ``n0 .. n1 - 1`` and keeps ``position.step`` at the
        step it is making.
    finish : callable
        ``finish()`` after the last step (the final sample).
    n_steps : int
        Number of steps.
    h : float
        Step, for the message of an interrupted run.
    progress : bool
        Show a tqdm progress bar.
    chunk : callable
        ``chunk(n0) -> steps`` of the next call of ``advance``.
    position : object, optional
        Where ``advance`` keeps its step (attribute ``step``; default a new :class:`_Position`).

    Returns
    -------
    steps, interrupted : int, bool
        The step reached (``n_steps`` when the run finished) and whether Ctrl-C stopped it.
    """
    position = position if position is not None else _Position()
    bar = None
    if progress:
        from tqdm.auto import tqdm

        bar = tqdm(total=n_steps, unit="step", desc="simulate", mininterval=0.5)
    interrupted = False
    try:
        n0 = 0
        while n0 < n_steps:
            n1 = min(n_steps, n0 + max(1, int(chunk(n0))))
            advance(n0, n1, position)
            if bar is not None:
                bar.update(n1 - n0)
            n0 = n1
        position.step = n_steps
        finish()
    except KeyboardInterrupt:
        interrupted = True
        warnings.warn(f"simulation interrupted at t = {position.step * h:.4g} s; returning the samples so far",
                      stacklevel=4)
    finally:
        if bar is not None:
            bar.close()
    return position.step, interrupted


def _run_rk4(stage, x: np.ndarray, h: float, n_steps: int, stride: int, *, sample, check,
            progress: bool = False) -> _RK4Run:
    """Classical fixed-step RK4 with stage callbacks, shared by the block engine and the numpy flat engine.

    Parameters
    ----------
    stage : callable
        ``stage(n, j, t, x) -> (xdot, aux)`` for stage ``j`` (0..3) of step ``n``; an exact
        delay engine records the stage values it needs here.
    x : ndarray
        Initial state.
    h : float
        Step.
    n_steps : int
        Number of steps.
    stride : int
        A sample every ``stride`` steps (from the stage-0 ``aux``), and one at the end.
    sample : callable
        ``sample(aux) -> outputs`` of the stored sample.
    check : callable
        ``check(t, x)`` after every step; raises when the run diverged.
    progress : bool, default False
        Show a tqdm progress bar.

    Returns
    -------
    _RK4Run
    """
    times, outs, states = [], [], []
    current = [x]

    def advance(n0: int, n1: int, position: _Position) -> None:
        x = current[0]
        for n in range(n0, n1):
            position.step = n
            t = n * h
            k1, aux = stage(n, 0, t, x)
            if n % stride == 0:
                times.append(t)
                outs.append(sample(aux))
                states.append(x.copy())
            k2 = stage(n, 1, t + h / 2, x + h / 2 * k1)[0]
            k3 = stage(n, 2, t + h / 2, x + h / 2 * k2)[0]
            k4 = stage(n, 3, t + h, x + h * k3)[0]
            x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
            current[0] = x
            check(t + h, x)

    def finish() -> None:
        # final sample: the packets at t_final need the stage-0 history of step n_steps
        x = current[0]
        _, aux = stage(n_steps, 0, n_steps * h, x)
        times.append(n_steps * h)
        outs.append(sample(aux))
        states.append(x.copy())

    position = _Position()
    n, interrupted = _drive(advance, finish, n_steps, h, progress=progress, chunk=lambda n0: 100, position=position)
    evaluations = 4 * n + (1 if not interrupted else 0)
    return _RK4Run(times, outs, states, interrupted, evaluations)


def _initialise(ev: DiagramEvaluator, x, histories, consistent_start: bool) -> tuple[np.ndarray, int]:
    """Fixed point of the t = 0 packets (SPEC §10: the constant pre-history is u(0))."""
    pade = [(k, b) for k, b in enumerate(ev.blocks)
            if consistent_start and isinstance(b, ct.StateSpace) and b.nstates]
    for passes in range(1, len(ev.blocks) + 3):
        _, _, u_all = ev.evaluate(0.0, x)
        changed = False
        for hist in histories:
            new = u_all[hist.in_slice]
            changed |= not np.array_equal(new, hist.initial)
            hist.initial = new.copy()
        for k, block in pade:
            xk, uk, _ = ev.slices[k]
            rest = -np.linalg.solve(block.A, block.B @ u_all[uk])
            changed |= not np.allclose(rest, x[xk], rtol=0, atol=1e-15)
            x[xk] = rest
        if not changed:
            return x, passes
    raise AlgebraicLoopError("the t = 0 packets do not reach a fixed point: the packets depend on "
                             "their own delayed values at t = 0 through a feedthrough loop")


def _diverged(ev: DiagramEvaluator, t: float, x: np.ndarray, checks) -> None:
    bad = ~np.isfinite(x)
    if bad.any():
        k = next(k for k, (xk, _, _) in enumerate(ev.slices) if bad[xk].any())
        block = ev.blocks[k]
        raise SimulationDivergedError(t, getattr(block, "afsmc_agent", None),
                                      f"non-finite state in block '{block.name}'")
    for agent, xk, check in checks:
        problem = check(x[xk])
        if problem:
            raise SimulationDivergedError(t, agent, problem)
