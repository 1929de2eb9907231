"""The compiled kernel of the flat engine: generated C per kind of agent, compiled, cached, bound to a network.

:mod:`afsmc_blocks.engines.flat_c` (fixed-step RK4) and :mod:`afsmc_blocks.engines.flat_adaptive`
(embedded pairs) run the same network as the numpy backend, with the same semantics, through this
kernel; the loops are in the fixed file ``flat_engine.c`` (RK4 from ``fmus/afsmc_rk4.h``, the same
scheme the FMUs integrate with), and the functions of each kind of agent are generated from the
symbolic definitions by :mod:`afsmc_blocks.engines.kernel_source`. The generated source depends on
the plants and the settings structure only, never on N, the graph, the gains or the delays; so its
compile time does not grow with N, and a compiled kernel serves every network of the same kinds.

**What is in the C loop**: the exact-delay ring of ``m_max + 1`` steps with the four stage packets
of every sender over a delayed link (as :class:`~afsmc_blocks.engines.ring.DelayRing`); ``T = 0``
links delivering the current packet, with the packets exchanged in two phases (x-parts, then
``s``), which closes no algebraic loop even on cycles; the sums over neighbours as a loop over the
incoming links of each agent (CSR, link order); the samples; and the checks, in the order the
numpy engine makes them, so that :class:`~afsmc_blocks.errors.SimulationDivergedError` and
:class:`~afsmc_blocks.errors.SingularPhiError` name the same time and agent.

**The cache.** A kernel is kept in the cache folder (``$AFSMC_CACHE_DIR``, else
``~/.cache/afsmc_blocks``) as ``flat-<key>.so`` with its source (``.c``) and sizes (``.json``),
under a hash of its *inputs* (:func:`kernel_key`): each kind's fingerprint (the plant's definition,
the settings' structure, leader or follower), the text of the generator modules and of the two C
files, the sympy and numpy versions, and the compile command. A process that finds it loads it
without generating anything: no sympy, no gcc. Any change of an input gives another key (a new
kernel); concurrent first runs each write private files and rename them into place, the library last.

**Compilation.** ``gcc -O2 -ffp-contract=off -fno-math-errno -fopenmp`` (no fused multiply-adds, to
stay close to numpy's rounding; OpenMP for the threads, and without it when the compiler has none).

**Threads.** The loops over agents, links, taps and states run on ``threads`` threads (OpenMP) when
they have at least 2048 items; every item is computed by the same operations on any thread, each
agent sums its incoming links in link order, and the checks report the first bad item in evaluation
order, so the results are bit-identical for every number of threads (:func:`default_threads`: the
cores this process may use, or ``$OMP_NUM_THREADS``). Waiting threads spin for about the gap between two
loops of a step, then sleep (``GOMP_SPINCOUNT=10000``, unless the environment sets ``OMP_WAIT_POLICY`` or
``GOMP_SPINCOUNT`` before the first kernel is loaded).

Not supported (the dispatcher then uses numpy for ``backend="auto"`` and raises
:class:`~afsmc_blocks.errors.CompiledBackendError` for ``backend="c"``): networks built with Padé
links, and machines without a C compiler.
"""

from __future__ import annotations

import ctypes
import json
import os
import shutil
import tempfile
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..codegen.fingerprint import digest, source_digest
from ..errors import CompiledBackendError
from ..law.controllers import AFSMCLaw, non_finite_signals, singular_phi
from ..law.settings import GAIN_NAMES
from ..resources import FMU_TEMPLATES_PACKAGE, cache_dir, environment_threads, packaged_folder
from .flat_model import FlatNetwork
from .kinds import LANES, AgentKind
from .record import EVERY_STEP_SUMMARY, RecordPlan, every_step_columns, metric_agents, plan_record

__all__ = ["KernelNetwork", "CompiledKernel", "load_kernel", "kernel_key", "compile_kernel", "compiler",
           "default_threads", "COMPILE_FLAGS", "OPENMP_FLAG", "LONG", "TEMPLATE", "RK4_HEADER", "HEADERS",
           "GENERATOR_MODULES"]

#: gcc flags of the kernel: optimised, loops vectorised wherever it pays (gcc's -O2 alone vectorises only loops of a
#: known multiple of the vector length; the sums are not reordered, so the values are those of the scalar loops),
#: the ``omp simd`` loops of the block functions vectorised with or without OpenMP, no contraction of ``a * b + c``
#: into one rounding (to stay close to numpy), and libm calls that need not set ``errno`` (the same IEEE values).
COMPILE_FLAGS = ("-std=c99", "-O2", "-fvect-cost-model=dynamic", "-fopenmp-simd", "-ffp-contract=off",
                 "-fno-math-errno", "-fPIC", "-shared")
#: The instructions of this machine's processor (the width of its vectors: the block functions of a kind vectorise
#: over agents); the processor is part of the cache key. Left out when the compiler does not know it.
NATIVE_FLAG = "-march=native"
#: The flag that gives the kernel its threads (left out when the compiler does not know it).
OPENMP_FLAG = "-fopenmp"
#: Networks of fewer agents, and loops of fewer items, run on one thread: waking the threads of a parallel loop costs
#: tens of microseconds, an evaluation of 2000 agents about a millisecond. Smaller networks (or one thread) load the
#: kernel built without OpenMP: a loop compiled for threads costs about 2 us per evaluation even on one thread
#: (0.9 against 2.8 us per evaluation for 3 quadrotors).
THREAD_MIN = 2048
#: The fixed C loops of the kernel (the generated code goes in place of its ``AFSMC_KINDS`` line).
TEMPLATE = Path(__file__).with_name("flat_engine.c")
#: The RK4 step the kernel shares with the exported FMUs (in the FMU templates' folder).
RK4_HEADER = "afsmc_rk4.h"
#: The headers the kernel shares with the FMUs: the RK4 step and the link models (``fmus/afsmc_links.h``).
HEADERS = (RK4_HEADER, "afsmc_links.h")
#: The kernel's vectorisable exp, sin and cos (its own, beside ``flat_engine.c``).
MATH_HEADER = Path(__file__).with_name("flat_math.h")
#: The modules the kernel's source is generated by: their text is part of the cache key.
GENERATOR_MODULES = ("afsmc_blocks.engines.kernel_source", "afsmc_blocks.engines.kinds",
                     "afsmc_blocks.codegen.c_source", "afsmc_blocks.law.symbolic", "afsmc_blocks.law.settings",
                     "afsmc_blocks.law.fuzzy", "afsmc_blocks.signals", "afsmc_blocks.plants.base")
#: numpy's dtype of a C ``long`` (the kernel's index type).
LONG = np.dtype(f"i{ctypes.sizeof(ctypes.c_long)}")


def compiler() -> str | None:
    """The C compiler the backend would use (``$CC``, else ``gcc``), or None when it is not installed."""
    cc = os.environ.get("CC", "gcc")
    return cc if shutil.which(cc) else None


def default_threads() -> int:
    """The kernel's threads when a run does not say: ``$OMP_NUM_THREADS`` when it is set (a value that is no number of
    threads is refused, :func:`~afsmc_blocks.resources.environment_threads`), else the cores this process may run on."""
    chosen = environment_threads()
    if chosen is not None:
        return chosen
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):
        return max(1, os.cpu_count() or 1)


def _command(openmp: bool = True, native: bool = True) -> list[str]:
    cc = compiler()
    if cc is None:
        raise CompiledBackendError(f"no C compiler: '{os.environ.get('CC', 'gcc')}' is not installed "
                                   "(apt-get install gcc, or set CC); use backend='numpy'")
    return [cc, *COMPILE_FLAGS, *([NATIVE_FLAG] if native else []), f"-DAFSMC_THREAD_MIN={THREAD_MIN}",
            f"-DAFSMC_LANES={LANES}", *([OPENMP_FLAG] if openmp else [])]


def _processor() -> str:
    """What identifies this machine's processor for a kernel built with :data:`NATIVE_FLAG`: its model and
    features (Linux's /proc/cpuinfo), else what the platform module knows."""
    try:
        with open("/proc/cpuinfo") as handle:
            lines = []
            for line in handle:
                if not line.strip():
                    break  # the first processor is enough
                if line.split(":")[0].strip() in ("vendor_id", "model name", "cpu family", "model", "flags",
                                                  "Features", "CPU implementer", "CPU part"):
                    lines.append(line.strip())
            return "\n".join(lines)
    except OSError:
        import platform

        return f"{platform.machine()} {platform.processor()}"


def _c_files() -> tuple[str, dict[str, str]]:
    """The text of ``flat_engine.c`` and of the headers it includes, by name: those it shares with the FMUs
    (:data:`HEADERS`) and its math (:data:`MATH_HEADER`)."""
    folder = packaged_folder(FMU_TEMPLATES_PACKAGE, CompiledBackendError)
    headers = {name: (folder / name).read_text() for name in HEADERS}
    return TEMPLATE.read_text(), {**headers, MATH_HEADER.name: MATH_HEADER.read_text()}


# --------------------------------------------------------------------------- compilation and the cache
@dataclass
class CompiledKernel:
    """A compiled kernel, loaded.

    Attributes
    ----------
    path : Path
        The shared library in the cache folder.
    digest : str
        The cache key (:func:`kernel_key`, or a hash of the source for :func:`compile_kernel`).
    cached : bool
        True when the library was found in the cache (nothing was generated, gcc did not run).
    generate_seconds, compile_seconds : float
        Wall time of the code generation (sympy; 0 when cached or remembered in this process) and of
        gcc (0 when cached).
    library : ctypes.CDLL
    shared : tuple of int
        Per kind: the functions of the state its ``own`` computes for its ``dyn`` (the kernel's work layout).
    threaded : bool
        Compiled with OpenMP (else every run has one thread).
    """

    path: Path
    digest: str
    cached: bool
    generate_seconds: float
    compile_seconds: float
    library: ctypes.CDLL
    shared: tuple = ()
    threaded: bool = False


_LOADED: dict[str, ctypes.CDLL] = {}


def _load(path: Path, key: str) -> ctypes.CDLL:
    if key not in _LOADED:
        # waiting threads spin briefly, then sleep (unless the environment says otherwise): a thread that spins
        # until the next loop (OMP_WAIT_POLICY=ACTIVE) waits on a shared machine for one the system has
        # descheduled, and two threads ran ten times slower than one; one that sleeps at once (PASSIVE) is woken
        # between every two loops of a step, 1.54x from 2 threads at 10^4 agents on a star where 10^4 spins
        # (microseconds, the gap between two loops) give 1.75x
        if "OMP_WAIT_POLICY" not in os.environ:
            os.environ.setdefault("GOMP_SPINCOUNT", "10000")
        library = ctypes.CDLL(str(path))
        for name in ("afsmc_flat_start", "afsmc_flat_run", "afsmc_adaptive_start", "afsmc_adaptive_run"):
            getattr(library, name).restype = ctypes.c_int
        library.afsmc_adaptive_history_bytes.restype = ctypes.c_long
        library.afsmc_adaptive_free.restype = None
        _LOADED[key] = library
    return _LOADED[key]


def _build(path: Path, key: str, source: str, command: list[str], meta: dict | None) -> float:
    """Compile ``source`` into ``path`` (and write ``meta`` beside it): private names, then atomic renames, the
    library last, so that concurrent runs never read a half-written entry. Returns gcc's wall time."""
    from ..codegen.c_source import run_compiler

    folder = path.parent
    folder.mkdir(parents=True, exist_ok=True)
    fd, c_partial = tempfile.mkstemp(suffix=".c", prefix=f"flat-{key}-", dir=folder)
    with os.fdopen(fd, "w") as handle:
        handle.write(source)
    fd, partial = tempfile.mkstemp(suffix=".so.part", dir=folder)
    os.close(fd)
    try:
        seconds = run_compiler(command, c_partial, partial, CompiledBackendError,
                               shown_as=f"{' '.join(command)} {c_partial}")
        os.replace(c_partial, path.with_suffix(".c"))  # kept next to the library, for reading
        if meta is not None:
            fd, meta_partial = tempfile.mkstemp(suffix=".json.part", dir=folder)
            with os.fdopen(fd, "w") as handle:
                json.dump(meta, handle)
            os.replace(meta_partial, path.with_suffix(".json"))
        os.replace(partial, path)
    finally:
        if os.path.exists(partial):  # a failed build keeps its source, named in the error
            os.remove(partial)
    return seconds


def _build_first(path: Path, key: str, source, threaded: bool) -> tuple[float, bool]:
    """Build the kernel with the first command the compiler takes: with OpenMP (when ``threaded``) and this
    processor's instructions, then without what it lacks. Returns gcc's seconds and whether it has OpenMP."""
    attempts = [(True, True), (True, False)] if threaded else []
    attempts += [(False, True), (False, False)]
    for k, (openmp, native) in enumerate(attempts):
        try:
            meta = {"shared": list(source.shared), "threaded": openmp}
            return _build(path, key, source.text, _command(openmp=openmp, native=native), meta), openmp
        except CompiledBackendError as exc:
            text = str(exc).lower()
            lacks = ("omp" in text) if openmp else False
            lacks = lacks or (native and "march" in text)
            if not lacks or k == len(attempts) - 1:
                raise
    raise AssertionError("unreachable")


def compile_kernel(source: str, *, generate_seconds: float = 0.0) -> CompiledKernel:
    """Compile (or find in the cache, under a hash of the source and the command) and load a kernel's C source.

    Parameters
    ----------
    source : str
        A whole translation unit (e.g. ``kernel_source(...).text``).
    generate_seconds : float
        Time it took to generate (recorded on the result).

    Returns
    -------
    CompiledKernel

    Raises
    ------
    CompiledBackendError
        If there is no C compiler or it fails (with its diagnostics).
    """
    command = _command()
    key = digest(*command, source)
    path = cache_dir() / f"flat-{key}.so"
    cached, seconds = path.is_file(), 0.0
    if not cached:
        seconds = _build(path, key, source, command, None)
    return CompiledKernel(path=path, digest=key, cached=cached, generate_seconds=generate_seconds,
                          compile_seconds=seconds, library=_load(path, key))


def kernel_key(kinds: Sequence[AgentKind], threaded: bool = True) -> str:
    """The cache key of the kernel of ``kinds``: a hash of everything its source and library are made from.

    Parameters
    ----------
    kinds : sequence of AgentKind
        In the order of their indices in the kernel's table.
    threaded : bool, default True
        The build with OpenMP (else the one-thread build).

    Returns
    -------
    str
    """
    template, headers = _c_files()
    return digest("flat kernel", *[kind.fingerprint for kind in kinds], *_command(openmp=threaded), template,
                  *headers.values(), source_digest(*GENERATOR_MODULES), _processor())


_GENERATED: dict[str, tuple] = {}


def load_kernel(kinds: Sequence[AgentKind], threaded: bool = True) -> CompiledKernel:
    """The compiled kernel of ``kinds``: from the cache when it is there (no sympy, no gcc), else generated,
    compiled and stored under :func:`kernel_key`.

    Parameters
    ----------
    kinds : sequence of AgentKind
        In the order of their indices in the kernel's table.
    threaded : bool, default True
        Build it with OpenMP (when the compiler has it); False: the one-thread build, faster for networks
        below :data:`THREAD_MIN` agents.

    Returns
    -------
    CompiledKernel

    Raises
    ------
    CompiledBackendError
        If there is no C compiler, it fails, or the generated code needs a value the kernel does not have.
    """
    key = kernel_key(kinds, threaded)
    path = cache_dir() / f"flat-{key}.so"
    if path.is_file():
        try:
            meta = json.loads(path.with_suffix(".json").read_text())
            shared, threaded = tuple(int(k) for k in meta["shared"]), bool(meta["threaded"])
        except (OSError, ValueError, KeyError, TypeError):
            shared = None  # an entry without its sizes (an interrupted writer): make it again
        if shared is not None and len(shared) == len(kinds):
            return CompiledKernel(path=path, digest=key, cached=True, generate_seconds=0.0, compile_seconds=0.0,
                                  library=_load(path, key), shared=shared, threaded=threaded)
    start = time.perf_counter()
    if key not in _GENERATED:
        from .kernel_source import kernel_source

        template, headers = _c_files()
        _GENERATED[key] = (kernel_source(kinds, template, headers), kinds)  # the kinds keep their plants' ids valid
    source = _GENERATED[key][0]
    generate = time.perf_counter() - start
    seconds, threaded = _build_first(path, key, source, threaded)
    return CompiledKernel(path=path, digest=key, cached=False, generate_seconds=generate, compile_seconds=seconds,
                          library=_load(path, key), shared=source.shared, threaded=threaded)


# --------------------------------------------------------------------------- the run
#: ctypes pointers to the kernel's index and value arrays (for the engines that call it; not in ``__all__``:
#: ctypes types carry no docstring).
P_LONG = ctypes.POINTER(ctypes.c_long)
P_DOUBLE = ctypes.POINTER(ctypes.c_double)


class _Net(ctypes.Structure):
    """The ``Net`` structure of ``flat_engine.c``, field by field."""

    _fields_ = [*[(k, ctypes.c_long) for k in ("N", "L", "n", "n_state", "n_senders", "ring_len", "ws")],
                ("h", ctypes.c_double),
                *[(k, P_LONG) for k in ("kind", "z_off", "c_off", "out_off", "prm_off", "order", "group_ptr")],
                ("n_groups", ctypes.c_long),
                *[(k, P_LONG) for k in ("link_sender", "link_steps", "link_slot")],
                ("link_weight", P_DOUBLE),
                *[(k, P_LONG) for k in ("in_ptr", "in_link", "slot_row")],
                ("link_out", ctypes.c_long),
                *[(k, P_DOUBLE) for k in ("prm", "ring", "work")],
                *[(k, ctypes.c_long) for k in ("w_x", "w_w", "w_terms", "w_sh", "w_packet", "w_R", "w_Rs", "w_u",
                                               "w_e", "w_ds")],
                ("dl", ctypes.c_void_p),
                *[(k, P_DOUBLE) for k in ("k1", "k2", "k3", "k4", "xs")],
                *[(k, ctypes.c_long) for k in ("n_out_full", "n_rec_out", "n_rec_state", "summary")],
                *[(k, P_LONG) for k in ("rec_out", "rec_state")],
                ("row", P_DOUBLE), ("threads", ctypes.c_long), ("flag", ctypes.c_void_p),
                ("n_contrib", ctypes.c_long), ("c_step", P_LONG), ("c_sample", P_LONG),
                *[(k, P_DOUBLE) for k in ("c_wy", "c_wx", "c_wf", "tmp_y", "tmp_x")],
                *[(k, ctypes.c_long) for k in ("n_fine", "fine_summary", "f_cap")], ("fine_rows", P_LONG),
                *[(k, P_DOUBLE) for k in ("f_out", "scratch", "f_t")],
                ("delayed_only", ctypes.c_long), ("agent_err", P_DOUBLE), ("gathered", P_DOUBLE),
                ("n_blocks", ctypes.c_long), ("blk_ptr", P_LONG), ("blk_prm", P_DOUBLE), ("blk_prm_off", P_LONG),
                ("ml", ctypes.c_void_p)]


def _contiguous_start(index: np.ndarray, what: str) -> np.ndarray:
    """The first entry of each row of ``index``, checking that every row is consecutive."""
    index = np.asarray(index).reshape(len(index), -1)
    if index.shape[1] and not np.array_equal(index, index[:, :1] + np.arange(index.shape[1])):
        raise CompiledBackendError(f"the {what} of an agent are not consecutive; the compiled backend needs "
                                   "build_network's layout")
    return index[:, 0] if index.shape[1] else np.zeros(len(index), dtype=int)


def _columns(values: np.ndarray, count: int) -> np.ndarray:
    """A group's parameter vector (P,) or columns (P, count) as one row per agent, shape (count, P)."""
    values = np.asarray(values, dtype=float)
    return np.broadcast_to(values[:, None], (len(values), count)).T if values.ndim == 1 else values.T


def _grown(rows: np.ndarray, shape: tuple[int, ...]) -> np.ndarray:
    """``rows`` (the kernel's own array: nothing else views it) grown to ``shape``, more rows of the same columns, the
    rows it holds kept and the new ones zero, in place: ``realloc`` moves a large block's pages without copying them
    (doubling by copies took 5-9 % of a bs23 run that keeps every agent's metric signals)."""
    rows.resize(shape, refcheck=False)
    return rows


class KernelNetwork:
    """A flattened network bound to a compiled kernel: the ``Net`` structure of ``flat_engine.c`` and its arrays.

    Parameters
    ----------
    model : FlatNetwork
        The flattened network (exact links).
    h : float
        The fixed step (an adaptive run: its first step).
    ring_steps : ndarray of int, optional
        Each link's delay in steps of ``h`` for the fixed-step ring (:func:`~afsmc_blocks.engines.grid.delay_steps`);
        None for the adaptive methods, which keep their own history.
    plan : RecordPlan, optional
        What a sample keeps (:func:`~afsmc_blocks.engines.record.plan_record`; default everything).
    threads : int, optional
        Threads of the kernel's loops (default :func:`default_threads`; 1 when it has no OpenMP).
    links : KernelLinks, optional
        The network's modelled links (:mod:`~afsmc_blocks.engines.kernel_links`; their ``ring_steps`` are -1).

    Attributes
    ----------
    kernel : CompiledKernel
    plan : RecordPlan
    net : ctypes.Structure
        The ``Net`` the C functions take.
    info : ndarray
        Where the kernel reports the time, agent and values of an error.
    progress : ndarray
        The step reached, the stored steps (samples of an adaptive run) and the rows of metric signals written.
    every_step_labels : list of str
        The metric signals kept at every step (:func:`~afsmc_blocks.engines.record.every_step_columns`, and the
        summary's ``sync_error`` and ``tracking_error`` with a summary).
    history_bytes : int
        Size of the fixed-step delay ring.
    """

    def __init__(self, model: FlatNetwork, h: float, ring_steps: np.ndarray | None = None,
                 plan: RecordPlan | None = None, threads: int | None = None, links=None):
        self.model, self.h = model, float(h)
        self.plan = plan = plan if plan is not None else plan_record(model, None)
        N, n, L = model.n_agents, model.n, len(model.links)
        self.n = n
        kinds: dict = {}
        agent_kind = np.zeros(N, dtype=LONG)
        z_off, c_off, out_off, c_end = (np.zeros(N, dtype=LONG) for _ in range(4))
        lengths = np.zeros(N, dtype=LONG)
        blocks = []
        for g in model.groups:
            law: AFSMCLaw = g.law
            settings, size = law.settings, len(g.rows)
            z_off[g.rows] = _contiguous_start(g.z.index, "plant states")
            c_off[g.rows] = _contiguous_start(g.c.index, "controller states")
            c_end[g.rows] = c_off[g.rows] + np.asarray(g.c.index).reshape(size, -1).shape[1]
            out_off[g.rows] = _contiguous_start(g.out_cols, "outputs")
            pm, pt = _columns(law.p_model, size), _columns(g.p_true, size)
            gains = np.broadcast_to(settings.gains, (size, len(GAIN_NAMES)))
            reference = np.broadcast_to(law.reference, (size, n))
            parts = [pm, pt, gains, reference, law.pinning[:, None], law.in_degree[:, None],
                     np.full((size, 1), settings.phi_singular_tol)]
            block, at = np.empty((size, sum(part.shape[1] for part in parts))), 0  # row-major (np.hstack of these
            for part in parts:                                                     # broadcasts is not, and slow)
                block[:, at:at + part.shape[1]], at = part, at + part.shape[1]
            blocks.append((g.rows, block))
            lengths[g.rows] = block.shape[1]
            for leader in (True, False):
                rows = g.rows[law.leader == leader]
                if len(rows):
                    spec = AgentKind(law.plant, settings, leader)
                    kinds.setdefault(spec.key, spec)
                    agent_kind[rows] = list(kinds).index(spec.key)
        # a deterministic kind order, so that the same kinds give the same source (and cache entry)
        specs = list(kinds.values())
        ranking = sorted(range(len(specs)), key=lambda k: specs[k].label)
        renumber = np.empty(len(specs), dtype=LONG)
        renumber[ranking] = np.arange(len(specs))
        self.kind = renumber[agent_kind]
        specs = [specs[k] for k in ranking]
        threads = threads or default_threads()
        self.kernel = load_kernel(specs, threaded=threads > 1 and N >= THREAD_MIN)

        self.prm_off = np.zeros(N, dtype=LONG)
        self.prm_off[1:] = np.cumsum(lengths)[:-1]
        if N and np.all(lengths == lengths[0]):  # one row of parameters per agent, in row order: row by row
            table = np.zeros((N, int(lengths[0])))
            for rows, block in blocks:
                table[rows[:, None], np.arange(table.shape[1])] = block  # (numpy: 30x faster than table[rows])
            self.prm = table.ravel()
        else:
            self.prm = np.zeros(int(lengths.sum()))
            for rows, block in blocks:
                self.prm[self.prm_off[rows][:, None] + np.arange(block.shape[1])] = block
        # the kernel works on each agent's states X[z_off .. c_end) and finds the first of equals in state order
        # agent by agent: the agents' plant and controller states follow each other, agent after agent
        if not (np.array_equal(np.r_[0, c_end[:-1]], z_off) and np.all(c_off >= z_off)
                and (N == 0 or c_end[-1] == model.n_states)):
            raise CompiledBackendError("the states of the agents, plant then controller, do not follow each other in "
                                       "agent order; the compiled backend needs build_network's layout")
        self.z_off, self.c_off, self.out_off = z_off, c_off, out_off
        self.order = np.concatenate([g.rows for g in model.groups]).astype(LONG)
        self.group_ptr = np.concatenate([[0], np.cumsum([len(g.rows) for g in model.groups])]).astype(LONG)
        # the blocks of the one-pass evaluation: runs of agents of one kind in evaluation order, LANES at most
        kind_in_order = self.kind[self.order]
        bounds = np.concatenate([[0], np.flatnonzero(np.diff(kind_in_order)) + 1, [N]])
        starts = [np.arange(a, b, LANES) for a, b in zip(bounds[:-1], bounds[1:])]
        self.blk_ptr = np.append(np.concatenate(starts) if starts else np.zeros(0), N).astype(LONG)

        steps = np.zeros(L, dtype=LONG) if ring_steps is None else np.asarray(ring_steps, dtype=LONG)
        delayed = np.flatnonzero(steps > 0)
        senders = np.unique(model.sender[delayed])
        self.slot_row = senders.astype(LONG)
        self.link_slot = np.full(L, -1, dtype=LONG)
        self.link_slot[delayed] = np.searchsorted(senders, model.sender[delayed])
        self.link_steps, self.link_sender = steps, model.sender.astype(LONG)
        self.link_weight = model.weight.astype(float)
        by_receiver = np.argsort(model.receiver, kind="stable")  # link order within each receiver
        self.in_link = by_receiver.astype(LONG)
        self.in_ptr = np.concatenate([[0], np.cumsum(np.bincount(model.receiver, minlength=N))]).astype(LONG)
        self.ring = np.zeros((int(steps.max(initial=0)) + 1, 4, len(senders), 5 * n))
        self.link_out = model.link_out

        layout = {"w_x": 4 * n, "w_w": max(spec.measured for spec in specs), "w_terms": 2 * n + 3 * n * n,
                  "w_sh": max(self.kernel.shared), "w_packet": 5 * n, "w_R": 4 * n, "w_Rs": n, "w_u": n,
                  "w_e": 4 * n, "w_ds": 2}
        offsets, position = {}, 0
        for name, size in layout.items():
            offsets[name], position = position, position + size
        self.ws = position
        self.work = np.zeros((N, self.ws))
        S = model.n_states
        self.stages = np.zeros((5, S))
        self.info = np.zeros(4 + 4 * n)
        self.progress = np.zeros(3, dtype=LONG)
        self.delivered = np.zeros(max(L, 1), dtype=np.uintp)  # the kernel's pointers to what each link delivers
        self.net = _Net(N=N, L=L, n=n, n_state=S, n_senders=len(senders), ring_len=self.ring.shape[0],
                        ws=self.ws, h=self.h, n_groups=len(model.groups), link_out=self.link_out,
                        **offsets)
        self.net.n_blocks = len(self.blk_ptr) - 1
        self.blk_prm, self.blk_prm_off = self._block_parameters(lengths)
        self.net.blk_prm = self.blk_prm.ctypes.data_as(P_DOUBLE)
        for name in ("kind", "z_off", "c_off", "out_off", "prm_off", "order", "group_ptr", "link_sender",
                     "link_steps", "link_slot", "in_ptr", "in_link", "slot_row", "blk_ptr", "blk_prm_off"):
            setattr(self.net, name, getattr(self, name).ctypes.data_as(P_LONG))
        for name in ("link_weight", "prm", "ring", "work"):
            setattr(self.net, name, getattr(self, name).ctypes.data_as(P_DOUBLE))
        self.net.dl = self.delivered.ctypes.data
        # what a sample keeps
        picked = plan.output_columns is not None
        self.rec_out = np.ascontiguousarray(plan.output_columns if picked else np.zeros(1), dtype=LONG)
        self.rec_state = np.ascontiguousarray(plan.state_columns if plan.state_columns is not None else np.zeros(1),
                                              dtype=LONG)
        agents = metric_agents(plan.record, N)
        # no agent's metric signals (the summary only): the labels of every output (millions at 10^5 agents) are
        # not made
        fine, fine_labels = (every_step_columns(model.output_labels, agents) if agents
                             else (np.zeros(0, dtype=int), []))
        if len(fine) != 2 * n * len(agents):
            raise CompiledBackendError("every agent of the compiled backend has outputs x1 and x2 (build_network's "
                                       "layout)")
        self.fine_rows = np.ascontiguousarray(np.asarray(agents, dtype=LONG) - 1 if agents else np.zeros(1), dtype=LONG)
        self.every_step_labels = fine_labels + (list(EVERY_STEP_SUMMARY) if plan.n_summary else [])
        self.row = np.zeros(model.n_outputs if picked else 1)
        self.scratch = np.zeros(3 * n + 4)
        self.agent_err = np.zeros(2 * N)
        self.net.agent_err = self.agent_err.ctypes.data_as(P_DOUBLE)
        self.gathered = np.zeros(5 * n * N if plan.n_summary else 1)  # what the summary's sums read
        self.net.gathered = self.gathered.ctypes.data_as(P_DOUBLE)
        self.net.n_out_full, self.net.summary = model.n_outputs, int(plan.n_summary > 0)
        self.net.n_rec_out = plan.n_outputs - plan.n_summary
        self.net.n_rec_state = plan.n_states
        self.net.rec_out = self.rec_out.ctypes.data_as(P_LONG) if picked else None
        self.net.rec_state = self.rec_state.ctypes.data_as(P_LONG) if plan.state_columns is not None else None
        self.net.row = self.row.ctypes.data_as(P_DOUBLE)
        self.net.n_fine, self.net.fine_summary = len(fine), int(plan.n_summary > 0)
        self.net.fine_rows = self.fine_rows.ctypes.data_as(P_LONG)
        self.net.scratch = self.scratch.ctypes.data_as(P_DOUBLE)
        self.every_step = np.zeros((0, len(self.every_step_labels)))
        self.every_step_t = np.zeros(0)
        self.threads = threads if self.kernel.threaded else 1
        self.net.threads = self.threads
        self.links = links
        if links is not None:
            self.net.ml = ctypes.addressof(links.structure)
        self.flags(max(N, links.count if links is not None else 0))

    def _block_parameters(self, lengths: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Each block's parameter rows as its block function reads them, lane by lane (value ``k`` of lane ``l`` at
        ``k * LANES + l``; the lanes past a short block repeat its last agent), and where each block's start."""
        starts, ends = self.blk_ptr[:-1], self.blk_ptr[1:]
        lanes = np.minimum(starts[:, None] + np.arange(LANES), ends[:, None] - 1)  # (blocks, LANES) positions
        rows = self.order[lanes] if len(starts) else np.zeros((0, LANES), dtype=LONG)
        size = lengths[rows[:, 0]] if len(starts) else np.zeros(0, dtype=LONG)
        offsets = np.concatenate([[0], np.cumsum(size * LANES)]).astype(LONG)
        table = np.zeros(max(int(offsets[-1]), 1))
        for width in np.unique(size):  # the blocks of each row length at once
            picked = np.flatnonzero(size == width)
            values = self.prm[self.prm_off[rows[picked]][:, :, None] + np.arange(width)]  # (blocks, LANES, width)
            at = offsets[picked][:, None] + np.arange(width * LANES)
            table[at] = values.transpose(0, 2, 1).reshape(len(picked), -1)
        return table, offsets[:-1].copy() if len(starts) else np.zeros(1, dtype=LONG)

    def flags(self, count: int) -> None:
        """Make room for the flags of the kernel's checks of ``count`` items (agents, links or taps).

        Parameters
        ----------
        count : int
        """
        if len(getattr(self, "flag", ())) < count:
            self.flag = np.zeros(max(count, 1), dtype=np.uint8)
            self.net.flag = self.flag.ctypes.data
        for k, name in enumerate(("k1", "k2", "k3", "k4", "xs")):
            setattr(self.net, name, self.stages[k].ctypes.data_as(P_DOUBLE))

    def sample_on(self, plan) -> None:
        """Make the samples of ``plan`` (fixed step): each step adds its contributions to them.

        Parameters
        ----------
        plan : SamplePlan
            The output grid (:class:`~afsmc_blocks.engines.grid.SamplePlan`); the sample rows the kernel adds to
            are the caller's, zeroed.
        """
        self.contributions = {name: np.ascontiguousarray(getattr(plan, name), dtype=LONG if name in ("step", "sample")
                                                         else float)
                              for name in ("step", "sample", "output_weight", "state_weight", "slope_weight")}
        self.net.n_contrib = len(plan.step)
        for name, field in (("step", "c_step"), ("sample", "c_sample")):
            setattr(self.net, field, self.contributions[name].ctypes.data_as(P_LONG))
        for name, field in (("output_weight", "c_wy"), ("state_weight", "c_wx"), ("slope_weight", "c_wf")):
            setattr(self.net, field, self.contributions[name].ctypes.data_as(P_DOUBLE))
        self.step_row = np.zeros(max(self.plan.n_outputs, 1))
        self.step_state = np.zeros(max(self.plan.n_states, 1))
        self.net.tmp_y = self.step_row.ctypes.data_as(P_DOUBLE)
        self.net.tmp_x = self.step_state.ctypes.data_as(P_DOUBLE)

    def keep_every_step(self, rows: int, times: bool = False) -> None:
        """Room for ``rows`` rows of the metric signals (:attr:`every_step`), the rows written so far kept.

        Parameters
        ----------
        rows : int
            Rows in all.
        times : bool, default False
            Keep the time of each row too (the adaptive methods' accepted steps).
        """
        if not self.every_step_labels:
            return
        self.every_step = _grown(self.every_step, (rows, len(self.every_step_labels)))
        self.net.f_out, self.net.f_cap = self.every_step.ctypes.data_as(P_DOUBLE), rows
        if times:
            self.every_step_t = _grown(self.every_step_t, (rows,))
            self.net.f_t = self.every_step_t.ctypes.data_as(P_DOUBLE)

    @property
    def every_step_full(self) -> bool:
        """True when the rows of the metric signals are all written (make room with :meth:`keep_every_step`)."""
        return bool(self.every_step_labels) and int(self.progress[2]) >= len(self.every_step)

    @property
    def history_bytes(self) -> int:
        """Memory of the exact-delay ring."""
        return self.ring.nbytes

    def raise_error(self, code: int, X: np.ndarray) -> None:
        """Raise the error a kernel call reported with ``code`` (the numpy engine's error, same time and agent).

        Parameters
        ----------
        code : int
            The kernel's return code (1: non-finite signals, 2: singular ``Phi``, 3: a state left its domain
            or is not finite).
        X : ndarray
            The state the kernel stopped at.
        """
        t, row = float(self.info[1]), int(self.info[2])
        if code == 1:
            raise non_finite_signals(t, row + 1)
        if code == 2:
            raise singular_phi(t, row + 1, float(self.info[3]), self.info[4:].copy())
        if code == 3:
            self.model.check(t, X)  # raises the numpy engine's error: the first bad state, the first agent
        if code == 6:
            raise CompiledBackendError(f"a packet link sent a packet between two steps at t = {t:g} s (the step "
                                       "divides every sample period and offset); this is a bug, please report it "
                                       "(backend='numpy' works)")
        raise CompiledBackendError(f"the compiled kernel stopped with code {code} at t = {t:g} s and no error "
                                   "could be reproduced; this is a bug, please report it (backend='numpy' works)")

    @property
    def samples(self) -> int:
        """Samples written so far."""
        return int(self.progress[1])
