"""Where the flat kernel's time goes, per agent and evaluation, against this machine's limit for its arithmetic.

Run from the repository root::

    .venv/bin/python benchmarks/bench_kernel.py            # N = 1000 for the engine's figures
    .venv/bin/python benchmarks/bench_kernel.py --n 300

The network is ``bench_engines.swarm(N)`` (a star of quadrotors), the kind measured its followers'.

1. **Operations per agent and evaluation**, counted in the generated C of the kind's block function (one agent's
   whole evaluation: own terms, s, the fuzzy basis, control, z_dot): additions and subtractions, multiplications,
   divisions and square roots, compares and selects (max, fabs), and the calls of exp, sin and cos, each worth the
   operations of its ``flat_math.h`` body (:data:`MATH_OPERATIONS`; the sin and the cos of one value share one).
2. **The machine's limit for that mix**, from microkernels of our own built with the kernel's compiler flags:
   :data:`CHAINS` independent chains of ``x * m + c`` on vectors of ``AFSMC_LANES`` doubles held in registers (the
   peak of additions and multiplications, fused multiply-adds being off in the kernel), the same for divisions, and
   exp, sin and cos in vector loops. The limit of one agent's evaluation is the larger of its additions and
   multiplications (compares, selects and negations with them, and those of the exp, sin and cos bodies) at the
   add-multiply peak and its divisions at the divider's: what the pipelines could do if nothing else stood in the
   way, a lower bound. The *serial* figure beside it adds the classes up instead, each call at its vector loop's
   measured cost: the time if nothing overlapped.
3. **The block function alone**, timed on one block of 8 agents in the cache: its arithmetic as compiled.
4. **The whole evaluation in the engine**: bs23 and dopri5 at rtol = atol = 1e-8 over 20 s, one thread, integration
   CPU seconds / evaluations / N: what the stage sums, the received packets, the checks, the error control, the
   history and the metric signals add to the arithmetic, the runs that keep everything (the metric signals of every
   agent at every accepted step too) and those that keep the states at the samples only (as jitcdde does) taken in
   turn. Against two limits: the block function's arithmetic
   alone, and with the arithmetic of the step around it (:func:`method_operations`: the stage states, the error
   estimate and its ratio to the tolerance), which any implementation of the method does too.
5. **Memory**: a triad over arrays far beyond the caches (bytes per second), and the bytes an adaptive step moves
   per agent (its state, stages and derivatives read and written), to show whether the engine is bound by memory.

CPU seconds of this thread are the measure (``CLOCK_THREAD_CPUTIME_ID``, ``time.process_time``); the machine is
shared, so the load average is stored with the results (``benchmarks/results_kernel.json``).
"""

from __future__ import annotations

import argparse
import ast
import ctypes
import json
import os
import re
import sys
import tempfile
from pathlib import Path

# one thread: OpenBLAS's threads, woken before a run, would spin on the other core and count in the process's CPU
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))
sys.path.insert(0, str(HERE))

from bench_engines import swarm  # noqa: E402

from afsmc_blocks import simulate_flat  # noqa: E402
from afsmc_blocks.codegen.c_source import run_compiler  # noqa: E402
from afsmc_blocks.engines.flat_model import FlatNetwork  # noqa: E402
from afsmc_blocks.engines.kernel import (  # noqa: E402
    COMPILE_FLAGS,
    LANES,
    MATH_HEADER,
    NATIVE_FLAG,
    KernelNetwork,
    compiler,
)
from afsmc_blocks.engines.pairs import PAIRS  # noqa: E402
from afsmc_blocks.engines.record import Record  # noqa: E402

__all__ = ["count_operations", "method_operations", "MATH_OPERATIONS", "main"]

#: The operations of flat_math.h's functions (counted in its source): additions and subtractions, multiplications,
#: compares and selects. sin and cos are one body (``afsmc_sin_turns``): the reduction by pi/2 and both polynomials
#: (``afsmc_sin_body``), which the compiler computes once for the sin and the cos of one value, and each call's
#: quadrant and selects (``afsmc_sin_call``).
MATH_OPERATIONS = {
    # clamp (2 selects), k (mul, add, sub), r (2 mul, 2 sub), the polynomial by Estrin's scheme (r^2, r^4, r^8; six
    # pairs a + r b; three, one and one combinations: 14 mul, 11 add), e (mul, 2 add), the halves of k (mul, add,
    # sub; sub), two powers of 2 (2 add each), the product (2 mul), 2 selects
    "afsmc_exp": {"add": 2 + 2 + 11 + 2 + 3 + 4, "mul": 1 + 2 + 14 + 1 + 1 + 2, "div": 0, "select": 4},
    # the reduction (mul, add, sub; 3 mul, 3 sub), r^2, r^4, r^8 (3 mul), sin's polynomial (three pairs, three
    # combinations: 6 mul, 6 add; then r + r (r^2 p): 2 mul, add; -0 kept: a select), cos's (6 mul, 6 add; half,
    # r^4 p: 2 mul; 1 - r^2/2 and its rounding error: 5 add)
    "afsmc_sin_body": {"add": 2 + 3 + 6 + 1 + 6 + 5, "mul": 1 + 3 + 3 + 6 + 2 + 6 + 2, "div": 0, "select": 1},
    # the quadrant (add), the selects of the quadrant and the sign, the negation
    "afsmc_sin_call": {"add": 1, "mul": 0, "div": 0, "select": 3},
}
#: Independent chains in the peak microkernels (as many as the registers hold with room for the constants).
CHAINS = 12


def count_operations(c_source: str, function: str) -> dict:
    """Operations of one lane of a generated block function (``block_<k>``), by class.

    Parameters
    ----------
    c_source : str
        The kernel's C source.
    function : str
        The block function's name.

    Returns
    -------
    dict
        ``add``, ``mul``, ``div``, ``sqrt``, ``select`` (max, fabs, compares), ``neg``, the calls ``exp``, ``sin``,
        ``cos`` and the distinct arguments of sin and cos (``trig_arguments``); ``flops``: add + mul + div + sqrt
        with the calls' operations (:data:`MATH_OPERATIONS`) included.
    """
    body = c_source[c_source.index(f"static void {function}("):]
    body = body[:body.index("\n}\n")]
    counts = dict.fromkeys(("add", "mul", "div", "sqrt", "select", "neg", "exp", "sin", "cos"), 0)
    trig_arguments = set()
    calls = {"afsmc_exp": "exp", "afsmc_sin": "sin", "afsmc_cos": "cos", "sqrt": "sqrt", "afsmc_max": "select",
             "fabs": "select", "afsmc_min": "select"}
    for line in body.splitlines():
        match = re.match(r"\s*const double (\w+) = (.*);(\s*/\*.*\*/)?$", line)
        if not match or "AFSMC_LANES" in match.group(2):  # the loads of the inputs
            continue
        for node in ast.walk(ast.parse(match.group(2), mode="eval")):
            if isinstance(node, ast.BinOp):
                counts[{ast.Add: "add", ast.Sub: "add", ast.Mult: "mul", ast.Div: "div"}[type(node.op)]] += 1
            elif isinstance(node, ast.UnaryOp) and isinstance(node.op, ast.USub):
                counts["neg"] += 1
            elif isinstance(node, ast.Call):
                counts[calls[node.func.id]] += 1
                if node.func.id in ("afsmc_sin", "afsmc_cos"):
                    trig_arguments.add(ast.unparse(node.args[0]))
    counts["trig_arguments"] = len(trig_arguments)
    counts["flops"] = counts["add"] + counts["mul"] + counts["div"] + counts["sqrt"] + sum(
        times * (MATH_OPERATIONS[name]["add"] + MATH_OPERATIONS[name]["mul"]) for name, times in _math_uses(counts))
    return counts


def _math_uses(counts: dict) -> list[tuple[str, int]]:
    """How many times each body of :data:`MATH_OPERATIONS` runs in an evaluation with these ``counts``."""
    return [("afsmc_exp", counts["exp"]), ("afsmc_sin_body", counts["trig_arguments"]),
            ("afsmc_sin_call", counts["sin"] + counts["cos"])]


def method_operations(pair, width: int) -> dict:
    """The arithmetic an embedded pair's step does around the block function, per agent and evaluation.

    Per step and state: each stage state's terms ``(h a_ji) K_i`` (a multiplication and an addition for each
    non-zero ``a_ji``), the error estimate's ``(h e_i) K_i`` likewise, and its ratio to the tolerance
    ``|err| / (atol + rtol max(|x0|, |x|))`` with the search for the largest (three absolute values, a max, a
    multiplication, an addition, a compare and a select: eight; one division). A step makes ``stages - 1``
    evaluations (FSAL), over which these are shared.

    Parameters
    ----------
    pair : EmbeddedPair
        The method's tableau (:data:`afsmc_blocks.engines.pairs.PAIRS`).
    width : int
        An agent's states (plant and controller).

    Returns
    -------
    dict
        ``addmul`` (additions, multiplications, compares and selects) and ``div``, per agent and evaluation.
    """
    terms = sum(1 for j, row in enumerate(pair.a) for value in row[:j] if value != 0)
    errors = sum(1 for b, b_hat in zip(pair.b, pair.b_hat) if b != b_hat)
    evaluations = pair.stages - 1
    return {"addmul": width * (2 * terms + 2 * errors + 8) / evaluations, "div": width / evaluations}


HARNESS = r"""
#include <time.h>
static double thread_seconds(void) {
    struct timespec t;
    clock_gettime(CLOCK_THREAD_CPUTIME_ID, &t);
    return t.tv_sec + 1e-9 * t.tv_nsec;
}
/* the kind's block function on one block, reps times (its inputs nudged so that nothing is hoisted) */
double bench_block(long reps, double *in, const double *p, double *out) {
    double start = thread_seconds();
    for (long r = 0; r < reps; r++) {
        BLOCK(0, AFSMC_LANES, in, p, out);
        in[0] += 1e-300 * out[0];
    }
    return thread_seconds() - start;
}
/* The peaks, in registers: GCC's vector type of AFSMC_LANES doubles (split into the machine's vectors as the
 * kernel's loops are), CHAINS independent chains so that the pipelines, not the latencies, bound the rate. */
typedef double lanes_t __attribute__((vector_size(8 * AFSMC_LANES)));
/* x * m + c in each chain: a multiply and an add (not fused: -ffp-contract=off) */
double bench_addmul(long reps, double *x) {
    lanes_t v[CHAINS], m, c;
    for (int l = 0; l < AFSMC_LANES; l++) { m[l] = 0.9999999; c[l] = 1e-7; }
    for (int j = 0; j < CHAINS; j++) for (int l = 0; l < AFSMC_LANES; l++) v[j][l] = x[l] + j;
    double start = thread_seconds();
    for (long r = 0; r < reps; r++) {
#pragma GCC unroll 16
        for (int j = 0; j < CHAINS; j++) v[j] = v[j] * m + c;
    }
    double t = thread_seconds() - start;
    for (int j = 0; j < CHAINS; j++) for (int l = 0; l < AFSMC_LANES; l++) x[l] += v[j][l];
    return t;
}
/* c / x in each chain */
double bench_div(long reps, double *x) {
    lanes_t v[CHAINS], c;
    for (int l = 0; l < AFSMC_LANES; l++) c[l] = 1.0000001;
    for (int j = 0; j < CHAINS; j++) for (int l = 0; l < AFSMC_LANES; l++) v[j][l] = 1.5 + x[l] + j;
    double start = thread_seconds();
    for (long r = 0; r < reps; r++) {
#pragma GCC unroll 16
        for (int j = 0; j < CHAINS; j++) v[j] = c / v[j];
    }
    double t = thread_seconds() - start;
    for (int j = 0; j < CHAINS; j++) for (int l = 0; l < AFSMC_LANES; l++) x[l] += v[j][l];
    return t;
}
#define MATH_LOOP(name) \
    double bench_##name(long reps, long n, const double *restrict x, double *restrict y) { \
        double start = thread_seconds(); \
        for (long r = 0; r < reps; r++) { \
            _Pragma("omp simd") for (long i = 0; i < n; i++) y[i] = afsmc_##name(x[i]); \
        } \
        return thread_seconds() - start; }
MATH_LOOP(exp)
MATH_LOOP(sin)
MATH_LOOP(cos)
/* a[i] = b[i] + s c[i] over arrays beyond the caches: 24 bytes moved per element */
double bench_triad(long reps, long n, double *restrict a, const double *restrict b, const double *restrict c) {
    double start = thread_seconds();
    for (long r = 0; r < reps; r++)
        for (long i = 0; i < n; i++) a[i] = b[i] + 1.0000001 * c[i];
    return thread_seconds() - start;
}
"""


def _harness(kernel_c: str, block: str) -> ctypes.CDLL:
    folder = Path(tempfile.mkdtemp(prefix="bench_kernel_"))
    source = folder / "harness.c"
    posix = "#define _POSIX_C_SOURCE 200809L\n"  # clock_gettime under -std=c99
    source.write_text(posix + kernel_c + f"\n#define BLOCK {block}\n" + HARNESS)
    output = folder / "harness.so"
    flags = [*COMPILE_FLAGS, NATIVE_FLAG, f"-DAFSMC_LANES={LANES}", f"-DCHAINS={CHAINS}", f"-I{MATH_HEADER.parent}"]
    run_compiler([compiler(), *flags], source, output, RuntimeError)
    library = ctypes.CDLL(str(output))
    for name in ("bench_block", "bench_addmul", "bench_div", "bench_exp", "bench_sin", "bench_cos", "bench_triad"):
        getattr(library, name).restype = ctypes.c_double
    return library


def _pointer(a: np.ndarray):
    return a.ctypes.data_as(ctypes.c_void_p)


def _rates(library) -> dict:
    x = np.linspace(0.1, 0.2, LANES)
    reps = 2_000_000
    addmul = CHAINS * LANES * 2 * reps / library.bench_addmul(ctypes.c_long(reps), _pointer(x))
    div = CHAINS * LANES * (reps // 4) / library.bench_div(ctypes.c_long(reps // 4), _pointer(x))
    values = np.random.default_rng(0).uniform(-3.0, 0.0, 4096)
    out = np.empty_like(values)
    per_value = {}
    for name in ("exp", "sin", "cos"):
        seconds = getattr(library, f"bench_{name}")(ctypes.c_long(2000), ctypes.c_long(len(values)), _pointer(values),
                                                     _pointer(out))
        per_value[name] = seconds / (2000 * len(values))
    big = 8_000_000  # 3 arrays of 64 MB
    a, b, c = np.zeros(big), np.ones(big), np.ones(big)
    library.bench_triad(ctypes.c_long(1), ctypes.c_long(big), _pointer(a), _pointer(b), _pointer(c))  # pages touched
    triad = 24 * big * 3 / library.bench_triad(ctypes.c_long(3), ctypes.c_long(big), _pointer(a), _pointer(b),
                                               _pointer(c))
    return {"addmul_flops_per_s": addmul, "div_per_s": div, "seconds_per_value": per_value,
            "memory_bytes_per_s": triad}


def _limit_seconds(addmul: float, div: float, rates: dict) -> float:
    """The machine's limit for ``addmul`` add-multiply-class operations and ``div`` divisions: each class at its
    peak (:func:`_rates`), the two overlapping (the larger of the two times)."""
    return max(addmul / rates["addmul_flops_per_s"], div / rates["div_per_s"])


#: What the engine's runs keep: everything (the metric signals of every agent at every accepted step too, as the
#: comparison with jitcdde keeps up to N = 1000), and the states at the samples only (what jitcdde keeps).
RECORDS = {"everything": None, "states_only": Record(signals=(), links=False)}


def _engine(network, method: str) -> dict:
    """The least integration CPU time of three runs of each record (:data:`RECORDS`), taken in turn (the machine's
    pace drifts over minutes), per agent and evaluation; the keys without a suffix are the runs that keep
    everything."""
    simulate_flat(network, 0.5, output_step=0.5, method=method, threads=1)
    runs = {name: [] for name in RECORDS}
    for _ in range(3):
        for name, record in RECORDS.items():
            runs[name].append(simulate_flat(network, 20.0, output_step=0.5, method=method, rtol=1e-8, atol=1e-8,
                                            threads=1, record=record))
    report = {}
    for name, results in runs.items():
        best = min(results, key=lambda r: r.timing["integrate_cpu_s"])
        suffix = "" if name == "everything" else f"_{name}"
        report |= {f"integrate_cpu_s{suffix}": best.timing["integrate_cpu_s"],
                   f"us_per_agent_eval{suffix}": 1e6 * best.timing["integrate_cpu_s"] / best.rhs_evaluations
                   / network.n_agents}
        if not suffix:
            report |= {"rhs_evaluations": best.rhs_evaluations, "accepted": best.steps,
                       "rejected": best.rejected_steps}
    return report


def main(argv: list[str] | None = None) -> dict:
    """Measure, print and write ``benchmarks/results_kernel.json``.

    Parameters
    ----------
    argv : list of str, optional
        Command-line arguments (``--n``, ``--out``).
    """
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n", type=int, default=1000)
    parser.add_argument("--out", default=str(HERE / "results_kernel.json"))
    args = parser.parse_args(argv)
    load_before = os.getloadavg()
    network = swarm(args.n)
    bound = KernelNetwork(FlatNetwork(network, None), 1e-3)
    kernel_c = bound.kernel.path.with_suffix(".c").read_text()
    follower = int(re.search(r"/\* kind (\d+): [^*]*follower \*/", kernel_c).group(1))
    block = f"block_{follower}"
    counts = count_operations(kernel_c, block)
    library = _harness(kernel_c, block)
    rates = _rates(library)
    per_value = rates["seconds_per_value"]
    own_ops = counts["add"] + counts["mul"] + counts["select"] + counts["neg"]  # the block function's, calls aside
    addmul_ops = own_ops + sum(times * sum(MATH_OPERATIONS[name][c] for c in ("add", "mul", "select"))
                               for name, times in _math_uses(counts))
    div_ops = counts["div"] + counts["sqrt"]
    limit = _limit_seconds(addmul_ops, div_ops, rates)
    # each exp, and each value's sin and cos (one body), at its vector loop's cost
    serial = (own_ops / rates["addmul_flops_per_s"] + div_ops / rates["div_per_s"] + counts["exp"] * per_value["exp"]
              + counts["trig_arguments"] * max(per_value["sin"], per_value["cos"]))
    # one block of followers: their inputs from the start of a run, the block's parameters
    b1 = 1 if bound.blk_ptr[1] - bound.blk_ptr[0] == 1 else 0  # the leader is a block of its own
    p = bound.blk_prm[bound.blk_prm_off[b1]:]
    size = 64 * LANES * 8
    inputs, outputs = np.zeros(size), np.zeros(size)
    x0 = network.initial_state()
    width = len(x0) // args.n  # an agent's plant state and weights, agent after agent
    for lane in range(LANES):
        agent = bound.order[bound.blk_ptr[b1] + lane]
        inputs[np.arange(width) * LANES + lane] = x0[agent * width:(agent + 1) * width]
    reps = 200_000
    block_s = library.bench_block(ctypes.c_long(reps), _pointer(inputs), _pointer(np.ascontiguousarray(p)),
                                  _pointer(outputs)) / (reps * LANES)
    engine = {m: _engine(network, m) for m in ("bs23", "dopri5")}
    # the limit of the whole evaluation: the block function's arithmetic and the step's around it
    with_method = {}
    for m in engine:
        extra = method_operations(PAIRS[m], width)
        with_method[m] = 1e6 * _limit_seconds(addmul_ops + extra["addmul"], div_ops + extra["div"], rates)
    # an adaptive step of a block moves per agent: its start state and first stage in, its last stage and new
    # state out (the inner stages only at the steps with a sample), then the acceptance reads the new state and
    # the last stage and writes the first stage (the state's buffers are swapped)
    step_bytes = {m: 8 * width * 7 for m in engine}
    report = {
        "N": args.n, "kind": block, "operations_per_agent_eval": counts,
        "machine": {**rates, "addmul_GFLOPs": rates["addmul_flops_per_s"] / 1e9},
        "addmul_operations_per_agent_eval": addmul_ops,
        "limit_us_per_agent_eval": 1e6 * limit,
        "serial_us_per_agent_eval": 1e6 * serial,
        "block_function_us_per_agent_eval": 1e6 * block_s,
        "block_function_GFLOPs": counts["flops"] / block_s / 1e9,
        "block_function_addmul_Gops": addmul_ops / block_s / 1e9,
        "block_over_limit": block_s / limit,
        "engine": {m: {**e, "over_limit": e["us_per_agent_eval"] / (1e6 * limit),
                       "limit_with_method_us_per_agent_eval": with_method[m],
                       "over_limit_with_method": e["us_per_agent_eval"] / with_method[m],
                       "over_limit_with_method_states_only": e["us_per_agent_eval_states_only"] / with_method[m],
                       "over_block_function": e["us_per_agent_eval"] / (1e6 * block_s),
                       "GFLOPs": counts["flops"] / (e["us_per_agent_eval"] * 1e-6) / 1e9,
                       "bytes_per_agent_step": step_bytes[m],
                       "memory_us_per_agent_eval": 1e6 * step_bytes[m] / rates["memory_bytes_per_s"]
                       / (e["rhs_evaluations"] / max(e["accepted"] + e["rejected"], 1))}
                   for m, e in engine.items()},
        "load_average": [list(load_before), list(os.getloadavg())]}
    Path(args.out).write_text(json.dumps(report, indent=1))
    print(json.dumps(report, indent=1))
    return report


if __name__ == "__main__":
    main()
