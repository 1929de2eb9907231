/* The network loops of afsmc_blocks' compiled flat engine (afsmc_blocks/engines/kernel.py).
 *
 * This file is fixed; afsmc_blocks/engines/kernel.py generates, from the symbolic definitions, the part
 * that depends on the plants and the controller settings, and puts it in place of the line
 * AFSMC_KINDS below: the functions of every kind and the table
 *
 *   static const Kind KINDS[] = {...};
 *
 * A kind is one (plant, controller settings structure, leader or follower) combination. Its five
 * functions evaluate one agent: `own` (cascaded state x, measured signals w and the model terms
 * f1, Jf, Phi/G4/H4 from the plant state, and the functions of the state that the plant's
 * derivative needs too, `sh`), `slide` (errors e and sliding variable s from the
 * received x-parts), `control` (u, the adaptive derivatives, det Phi and max |Phi_ij|), `dyn` (the
 * plant's derivative) and `domain` (1 outside the model's domain). Everything specific to an
 * agent (parameters, gains, reference, pinning, in-degree) is a run-time argument, so one kind
 * serves any number of agents and the code does not grow with N.
 *
 * The semantics are those of the numpy flat engine (afsmc_blocks/engines/flat_numpy.py): classical RK4
 * (fmus/afsmc_rk4.h, the FMUs' step too; kernel.py inlines it where it is included) on a
 * step h that divides every delay; a link of delay T = m h delivers at stage j of step n the
 * packet its sender had at stage j of step n - m, and P(0) before t = 0 (docs/theory.md §10); a T = 0 link
 * delivers the current packet. Packets are exchanged in two phases (x-parts, then s), so T = 0
 * links close no algebraic loop on any graph. Errors are found in the order numpy finds them:
 * agents in the order of the numpy engine's groups, and within an evaluation the checks of
 * own_terms, sliding and control in turn.
 *
 * Threads (OpenMP, when the kernel is compiled with -fopenmp): the loops over agents, links, taps and
 * states run on net->threads threads in networks of at least AFSMC_THREAD_MIN agents. Every item is
 * computed by the same operations whichever thread takes it, each agent sums its incoming links in
 * link order, the checks record a flag per item and the first flagged item in evaluation order is
 * reported, the adaptive methods' largest error ratio is taken per agent and then over the agents in
 * state order, and the summary is summed by one thread: the results are bit-identical to one thread.
 *
 * Memory: at 10^5 agents the stage vectors and work rows are hundreds of MiB, and a pass over them is
 * bound by the memory's bandwidth, which a second core hardly raises. So an evaluation in which no link
 * delivers a packet of the same evaluation (every link delayed: the adaptive methods' steps, RK4 without
 * T = 0 links) is one pass over the agents, each evaluated whole (own terms, received x-parts and s,
 * control, derivative) while its rows are in the cache, its work row on the stack unless something reads
 * it after the evaluation; an adaptive step, whose stages then read no other agent's stages of the step,
 * makes all the stages of an agent in a row (adaptive_stages), each stage state formed just before the
 * agent's own terms and the error ratio just after its last derivative; and an accepted step takes its
 * new state by swapping the state's two buffers, copies its last derivative (FSAL) and checks the state in
 * passes over the whole vector.
 */

#include <math.h>
#include <stddef.h>
#include <stdlib.h>
#include <string.h>

/* the four vector updates of the RK4 step run on the kernel's threads too (see PARALLEL below) */
#define AFSMC_RK4_PARALLEL AFSMC_PRAGMA(omp parallel for schedule(dynamic, 4096) num_threads(afsmc_rk4_threads) \
                                        if (afsmc_rk4_threads > 1))
#define AFSMC_PRAGMA(x) _Pragma(#x)
/* Networks of fewer agents, and loops of fewer items, run on one thread (kernel.py's THREAD_MIN, which it
 * passes as -DAFSMC_THREAD_MIN; it loads the build without OpenMP for smaller networks) */
#ifndef AFSMC_THREAD_MIN
#define AFSMC_THREAD_MIN 2048
#endif
static int afsmc_rk4_threads = 1;  /* the threads of the RK4 step's vector updates (set per run) */

#include "afsmc_rk4.h"
#include "afsmc_links.h"
#include "flat_math.h"

/* Agents of one kind evaluated together by the kind's block function, one per SIMD lane (kernel.py's LANES, which
 * it passes as -DAFSMC_LANES) */
#ifndef AFSMC_LANES
#define AFSMC_LANES 8
#endif

/* A loop over `count` items on the network's threads when there are enough of them, else a plain loop:
 * PARALLEL(net, count) for (...) { ... } */
#define PARALLEL(net, count) \
    AFSMC_PRAGMA(omp parallel for schedule(dynamic, 256) num_threads((net)->threads) \
                 if ((net)->threads > 1 && (net)->N >= AFSMC_THREAD_MIN && (count) >= AFSMC_THREAD_MIN))
/* the same, for a loop that sets `var` when any item is bad: of cheap items (PARALLEL_ANY), of the blocks of agents
 * of the one-pass evaluation (`count`: the agents) */
#define PARALLEL_ANY(net, count, var) \
    AFSMC_PRAGMA(omp parallel for schedule(dynamic, 4096) num_threads((net)->threads) reduction(|| : var) \
                 if ((net)->threads > 1 && (net)->N >= AFSMC_THREAD_MIN && (count) >= AFSMC_THREAD_MIN))
#define PARALLEL_BLOCKS_ANY(net, count, var) \
    AFSMC_PRAGMA(omp parallel for schedule(dynamic, 32) num_threads((net)->threads) reduction(|| : var) \
                 if ((net)->threads > 1 && (net)->N >= AFSMC_THREAD_MIN && (count) >= AFSMC_THREAD_MIN))

/* a block's rows of lanes on the stack: aligned to a cache line, so that a vector of 8 doubles never spans two */
#define AFSMC_ROWS __attribute__((aligned(64)))

/* Max and Min of the generated code: fmax and fmin (the non-NaN argument wins) without a library call */
static inline double afsmc_max(double a, double b) { return (a > b || b != b) ? a : b; }
static inline double afsmc_min(double a, double b) { return (a < b || b != b) ? a : b; }

typedef struct {
    void (*own)(const double *z, const double *pm, double *x, double *w, double *terms, double *sh);
    void (*slide)(const double *x, const double *terms, const double *R, const double *g, double *s, double *e);
    void (*control)(const double *x, const double *terms, const double *R, const double *Rs, const double *th,
                    const double *g, double *u, double *dth, double *ds);
    void (*dyn)(const double *z, const double *u, const double *pt, const double *pm, const double *sh,
                double *zdot);
    int (*domain)(const double *z);
    /* the whole evaluation of lanes lo .. hi of a block (kernel_source.py's block_layout; exact: libm's sin, cos) */
    void (*block)(long lo, long hi, const double *in, const double *p, double *out);
    void (*block_exact)(long lo, long hi, const double *in, const double *p, double *out);
    long m, nc, np, nz;  /* measured signals, controller states, plant parameters, plant states */
} Kind;

AFSMC_KINDS

/* The network, laid out by kernel.py (ctypes structure _Net there, field by field). */
typedef struct {
    long N, L, n, n_state, n_senders, ring_len, ws;
    double h;
    const long *kind, *z_off, *c_off, *out_off, *prm_off;  /* per agent (0-based row) */
    const long *order, *group_ptr;  /* agents in evaluation order; group g is order[group_ptr[g] .. group_ptr[g + 1]) */
    long n_groups;
    const long *link_sender, *link_steps, *link_slot;  /* per link */
    const double *link_weight;
    const long *in_ptr, *in_link;  /* incoming links of each receiver (CSR, in link order) */
    const long *slot_row;  /* the agent of each ring slot */
    long link_out;  /* position of the first link output in an output row */
    const double *prm;  /* per agent: p_model, p_true, constants (gains, reference, b, d), phi_singular_tol */
    double *ring;  /* (ring_len, 4, n_senders, 5n) */
    double *work;  /* (N, ws) */
    long w_x, w_w, w_terms, w_sh, w_packet, w_R, w_Rs, w_u, w_e, w_ds;
    const double **dl;  /* (L) what each link delivers in the current evaluation */
    double *k1, *k2, *k3, *k4, *xs;  /* (n_state) each */
    /* what a sample keeps (engines/record.py): the outputs at rec_out of the full row (all of them when rec_out
     * is NULL), the summary over the agents after them (when summary is set), the states at rec_state (all when
     * NULL); row is the full output row (n_out_full) when outputs are picked */
    long n_out_full, n_rec_out, n_rec_state, summary;
    const long *rec_out, *rec_state;
    double *row;
    long threads;  /* threads of the loops (1: none) */
    unsigned char *flag;  /* (max(N, L, taps)) the checks' flag of each item of a parallel loop */
    /* fixed step: the contributions of the steps to the samples (engines/grid.py, SamplePlan), ordered by step:
     * contribution c adds c_wy[c] * (the kept outputs of step c_step[c]) to the outputs of sample c_sample[c], and
     * c_wx[c] * (its kept states) + c_wf[c] * (their derivatives) to its states; tmp_y, tmp_x hold the step's row */
    long n_contrib;
    const long *c_step, *c_sample;
    const double *c_wy, *c_wx, *c_wf;
    double *tmp_y, *tmp_x;
    /* the metric signals kept at every step (engines/record.py): x1 and x2 (the first 2n of the cascaded state in
     * the work row) of the agent rows fine_rows (n_fine = 2n x their number), then with fine_summary the summary's sync_error and tracking_error (from scratch,
     * 3n + 4 values) and d(E^2)/dt; f_out (steps + 1, n_fine + 3 fine_summary), progress[2] its rows; NULL: none */
    long n_fine, fine_summary, f_cap;
    const long *fine_rows;
    double *f_out, *scratch;
    double *f_t;  /* the time of each metric row (the adaptive methods' accepted steps; NULL: the fixed steps) */
    long delayed_only;  /* no link delivers a packet of the current evaluation (set with net->dl) */
    double *agent_err;  /* (2N) an adaptive step's error ratio per agent row and where (Stage) */
    double *gathered;   /* (N, 5n) with the summary: each agent's x1, x2, x_d, u and s, gathered for the sums */
    /* the blocks of the one-pass evaluation: block b is the agents order[blk_ptr[b] .. blk_ptr[b + 1]), at most
     * AFSMC_LANES of one kind */
    long n_blocks;
    const long *blk_ptr;
    const double *blk_prm;      /* each block's parameter rows, lane by lane (value k of lane l at k AFSMC_LANES + l) */
    const long *blk_prm_off;    /* where each block's are */
    struct ModelLinks *ml;  /* the links with a model (NULL: every link is one constant delay); see below */
} Net;

/* LINK_OFF_GRID: a packet link sent a packet at a time that is not a step (kernel.py reports it as a bug: the step
 * divides every sample period and offset, engines/grid.py's link_step) */
enum { OK = 0, NONFINITE_SIGNALS = 1, SINGULAR_PHI = 2, BAD_STATE = 3, LINK_OFF_GRID = 6 };

/* info[0] code, info[1] time, info[2] agent row, info[3] det Phi, info[4 ...] the agent's x (4n) */
static int fail(double *info, int code, double t, long row) {
    info[0] = code;
    info[1] = t;
    info[2] = (double)row;
    return code;
}

static int all_finite(const double *v, long count) {
    int finite = 1; /* no early exit: a vector loop (the counts are an agent's values) */
    for (long k = 0; k < count; k++) finite &= isfinite(v[k]) != 0;
    return finite;
}

/* What every link delivers in this evaluation: the current packet of its sender (T = 0, or every
 * link at the start), else the ring's packet of m steps earlier at the same stage. */
static void deliver(Net *net, long step, int stage, int current) {
    const long size = 5 * net->n, now = step % net->ring_len;
    int now_packets = current && net->L > 0;
    PARALLEL_ANY(net, net->L, now_packets)
    for (long l = 0; l < net->L; l++) {
        long m = net->link_steps[l];
        if (m < 0 && !current) continue;  /* a modelled link: model_deliver points it */
        if (current || m == 0) {
            now_packets = 1;
            net->dl[l] = net->work + net->link_sender[l] * net->ws + net->w_packet;
        } else {
            long slot = now - m < 0 ? now - m + net->ring_len : now - m;
            net->dl[l] = net->ring + ((slot * 4 + stage) * net->n_senders + net->link_slot[l]) * size;
        }
    }
    net->delayed_only = !now_packets;
}

/* sum_j a_ij delivered_j[first .. first + count) for receiver row i, each delivered packet read `shift` values
 * after where net->dl points (an adaptive stage's own copy of the taps; 0 otherwise) */
static void receive(const Net *net, long i, long first, long count, long shift, double *restrict out) {
    for (long k = 0; k < count; k++) out[k] = 0.0;
    for (long q = net->in_ptr[i]; q < net->in_ptr[i + 1]; q++) {
        long l = net->in_link[q];
        const double *restrict p = net->dl[l] + shift + first;
        double a = net->link_weight[l];
        for (long k = 0; k < count; k++) out[k] += a * p[k];
    }
}

/* the first flagged item of flag[0 .. count), or -1 */
static long first_flag(const unsigned char *flag, long count) {
    for (long q = 0; q < count; q++)
        if (flag[q]) return q;
    return -1;
}

/* one past the last state of agent row i: its states are X[z_off[i] .. agent_end), plant then controller, and the
 * agents' ranges tile the state in row order (kernel.py checks it) */
static inline long agent_end(const Net *net, long i) { return net->c_off[i] + KINDS[net->kind[i]].nc; }

/* What an adaptive method's stage does around its evaluation, agent by agent, while the agent's rows are in the
 * cache (an agent's states are X[z_off .. agent_end)): before
 * its own terms its stage state X = x0 + sum_{i < terms} (h a_i) K_i (the terms in the order of i, those of
 * h a_i = 0 left out), and, when err is set, after its derivative the ratio of the error estimate
 * sum_{i < n_err} (h e_i) K_i to the tolerance atol + rtol max(|x0|, |X|): the largest over its states (the first
 * of equals; the first NaN ends the search) into err[row] and where, as a double, into err[N + row]. Unless `kept`,
 * the stage state and the agents' work are needed by the evaluation only (an inner stage; a kept one is the step's
 * new state or a sample's, whose outputs, summary and metric signals are read from the work rows after it): a
 * one-pass evaluation keeps them with the agent, on the stack. With
 * deg > 0 the state is a sample's: the dense output of the step at theta (the terms: its stages). */
typedef struct {
    long S, terms, n_err, kept;
    long deg;  /* > 0: the state is the step's dense output x0 + sum_j theta^j (span sum_i P_ij K_i) instead */
    const double *P;
    double span, theta;
    double h;
    const double *x0, *K, *a, *e;
    double *X;
    double atol, rtol;
    double *err;
} Stage;

/* The non-zero terms (h w_i) K_i, i < count, of a stage state or error estimate: their coefficients into c and where
 * each K_i starts into terms (K_i at K + i stride); how many. The terms of h w_i = 0 are left out. */
static inline long nonzero_terms(double h, const double *w, long count, const double *K, long stride,
                                 const double **terms, double *c) {
    long n = 0;
    for (long i = 0; i < count; i++)
        if ((c[n] = h * w[i]) != 0.0) terms[n++] = K + i * stride;
    return n;
}

/* out = start + sum_t c[t] terms[t] over `count` values (start NULL: 0.0 + c[0] terms[0] + ...), term after term
 * in the order given, in passes of up to four terms (each value's sum in one expression, in that order: the same
 * bits as one pass per term, in fewer passes) */
static inline void terms_sum(const double *start, const double *const *terms, const double *c, long n_terms,
                             long count, double *out) {
    long t = 0;
    const double *from = start;
    if (!from && n_terms == 0) {
        for (long e = 0; e < count; e++) out[e] = 0.0;
    } else if (!from) {
        const double c0 = c[0], *restrict T0 = terms[0];
        for (long e = 0; e < count; e++) out[e] = 0.0 + c0 * T0[e];
        from = out, t = 1;
    } else if (n_terms == 0) {
        for (long e = 0; e < count; e++) out[e] = from[e];
    }
    for (; t < n_terms; from = out) {
        const long k = n_terms - t < 4 ? n_terms - t : 4;
        const double *restrict T0 = terms[t], *restrict T1 = terms[t + (k > 1)], *restrict T2 = terms[t + 2 * (k > 2)];
        const double *restrict T3 = terms[t + 3 * (k > 3)];
        const double c0 = c[t], c1 = c[t + (k > 1)], c2 = c[t + 2 * (k > 2)], c3 = c[t + 3 * (k > 3)];
        if (k == 4)
            for (long e = 0; e < count; e++) out[e] = (((from[e] + c0 * T0[e]) + c1 * T1[e]) + c2 * T2[e]) + c3 * T3[e];
        else if (k == 3)
            for (long e = 0; e < count; e++) out[e] = ((from[e] + c0 * T0[e]) + c1 * T1[e]) + c2 * T2[e];
        else if (k == 2)
            for (long e = 0; e < count; e++) out[e] = (from[e] + c0 * T0[e]) + c1 * T1[e];
        else
            for (long e = 0; e < count; e++) out[e] = from[e] + c0 * T0[e];
        t += k;
    }
}

/* the error estimate err[k] (overwritten) as its ratio to the tolerance atol + rtol max(|x0|, |x|) */
static inline void error_ratios(double atol, double rtol, const double *restrict x0, const double *restrict x,
                                long count, double *restrict err) {
    for (long k = 0; k < count; k++) err[k] = fabs(err[k]) / (atol + rtol * afsmc_max(fabs(x0[k]), fabs(x[k])));
}

/* the stage state of the states lo .. hi into out[0 .. hi - lo) */
static inline void stage_state(const Stage *st, long lo, long hi, double *restrict out) {
    const double *restrict x0 = st->x0, *restrict K = st->K;
    if (st->deg > 0) {
        for (long k = lo; k < hi; k++) {
            double acc = 0.0;
            for (long j = st->deg - 1; j >= 0; j--) {
                double d = 0.0;
                for (long i = 0; i < st->terms; i++) d += st->P[i * st->deg + j] * K[i * st->S + k];
                acc = (acc + st->span * d) * st->theta;
            }
            out[k - lo] = x0[k] + acc;
        }
        return;
    }
    const double *terms[st->terms > 0 ? st->terms : 1]; /* x0 + sum_i (h a_i) K_i, term after term */
    double c[st->terms > 0 ? st->terms : 1];
    const long n = nonzero_terms(st->h, st->a, st->terms, K + lo, st->S, terms, c);
    terms_sum(x0 + lo, terms, c, n, hi - lo, out);
}

static inline void stage_error(const Stage *st, long row, long N, long lo, long hi) {
    const double *restrict x0 = st->x0, *restrict K = st->K, *restrict X = st->X;
    const long count = hi - lo;
    double ratio[count > 0 ? count : 1]; /* the error estimate, then its ratio to the tolerance (vector loops) */
    const double *terms[st->n_err > 0 ? st->n_err : 1];
    double c[st->n_err > 0 ? st->n_err : 1];
    const long n = nonzero_terms(st->h, st->e, st->n_err, K + lo, st->S, terms, c);
    terms_sum(NULL, terms, c, n, count, ratio);
    error_ratios(st->atol, st->rtol, x0 + lo, X + lo, count, ratio);
    double largest = 0.0, at = -1.0;
    for (long k = 0; k < count; k++) {
        const double r = ratio[k];
        if (r != r) {
            largest = r, at = (double)(lo + k);
            break;
        }
        if (r > largest) largest = r, at = (double)(lo + k);
    }
    st->err[row] = largest;
    st->err[N + row] = at;
}

/* The evaluation of one agent (evaluation position q, plant state z, controller states c) in three parts, each 0
 * when its checks pass: its own terms (x, w, f1, Jf, Phi; the x-parts of its packet); its received x-parts and s
 * (slide writes the s part of its packet); its received s, control and derivative (1: non-finite inputs,
 * 2: singular Phi), then its error ratio. `a` is where the agent's work goes: its work row, which the samples,
 * the summary, the ring and the failure reports read after the evaluation, or a row of its own on the stack when
 * nothing reads it after (an adaptive method's inner stages); `shift` is receive's. */
static int agent_own(Net *net, long q, const double *z, double *a) {
    const long n = net->n, i = net->order[q];
    const Kind *K = &KINDS[net->kind[i]];
    const double *pm = net->prm + net->prm_off[i];
    K->own(z, pm, a + net->w_x, a + net->w_w, a + net->w_terms, a + net->w_sh);
    int bad = !all_finite(a + net->w_x, 4 * n) || !all_finite(a + net->w_w, K->m);
    double *packet = a + net->w_packet;
    for (long k = 0; k < 2 * n; k++) packet[k] = a[net->w_x + k];
    for (long k = 0; k < 2 * n; k++) packet[2 * n + k] = a[net->w_terms + k];
    return bad;
}

static int agent_slide(Net *net, long q, double *a, long shift) {
    const long n = net->n, i = net->order[q];
    receive(net, i, 0, 4 * n, shift, a + net->w_R);
    if (!all_finite(a + net->w_R, 4 * n)) return 1;
    const Kind *K = &KINDS[net->kind[i]];
    const double *g = net->prm + net->prm_off[i] + 2 * K->np;
    K->slide(a + net->w_x, a + net->w_terms, a + net->w_R, g, a + net->w_packet + 4 * n, a + net->w_e);
    return 0;
}

static int agent_control(Net *net, long q, const double *z, const double *c, double *xdot, const Stage *st,
                         double *a, long shift) {
    const long n = net->n, i = net->order[q];
    const Kind *K = &KINDS[net->kind[i]];
    receive(net, i, 4 * n, n, shift, a + net->w_Rs);
    if (!all_finite(a + net->w_Rs, n) || !all_finite(c, K->nc)) return 1;
    const double *pm = net->prm + net->prm_off[i], *pt = pm + K->np, *g = pm + 2 * K->np;
    double tol = g[8 + n];
    double *ds = a + net->w_ds;
    K->control(a + net->w_x, a + net->w_terms, a + net->w_R, a + net->w_Rs, c, g, a + net->w_u,
               xdot + net->c_off[i], ds);
    double scale = 1.0;  /* max |Phi_ij| ** n */
    for (long k = 0; k < n; k++) scale *= ds[1];
    if (!isfinite(ds[0]) || fabs(ds[0]) <= tol * scale) return 2;
    K->dyn(z, a + net->w_u, pt, pm, a + net->w_sh, xdot + net->z_off[i]);
    if (st && st->err) stage_error(st, i, net->N, net->z_off[i], agent_end(net, i));
    return 0;
}

/* Moving agents into and out of a block's lanes (structure of arrays): lane_in gathers value c < count of the
 * AFSMC_LANES rows src[l] (c consecutive in each) into lanes[c AFSMC_LANES + l], lane_out scatters them back. With
 * AVX-512 and 8 lanes, eight values of the eight rows at a time by an 8 x 8 transpose in registers, the last fewer
 * than eight by the same transpose with masked loads or stores (moves only: the values of the scalar loop, which
 * does it all without AVX-512). */
#if defined(__AVX512F__) && AFSMC_LANES == 8
#include <immintrin.h>
/* the 8 x 8 transpose of the rows v0 .. v7 in place (written out, so that the values stay in registers) */
#define AFSMC_TRANSPOSE8(v0, v1, v2, v3, v4, v5, v6, v7)                                                     \
    do {                                                                                                    \
        const __m512d t0 = _mm512_unpacklo_pd(v0, v1), t1 = _mm512_unpackhi_pd(v0, v1);                     \
        const __m512d t2 = _mm512_unpacklo_pd(v2, v3), t3 = _mm512_unpackhi_pd(v2, v3);                     \
        const __m512d t4 = _mm512_unpacklo_pd(v4, v5), t5 = _mm512_unpackhi_pd(v4, v5);                     \
        const __m512d t6 = _mm512_unpacklo_pd(v6, v7), t7 = _mm512_unpackhi_pd(v6, v7);                     \
        /* u0: columns 0 and 4 of rows 0-3, u1: 2 and 6, u2: 1 and 5, u3: 3 and 7; u4 .. u7: rows 4-7 */    \
        const __m512d u0 = _mm512_shuffle_f64x2(t0, t2, 0x88), u1 = _mm512_shuffle_f64x2(t0, t2, 0xDD);     \
        const __m512d u2 = _mm512_shuffle_f64x2(t1, t3, 0x88), u3 = _mm512_shuffle_f64x2(t1, t3, 0xDD);     \
        const __m512d u4 = _mm512_shuffle_f64x2(t4, t6, 0x88), u5 = _mm512_shuffle_f64x2(t4, t6, 0xDD);     \
        const __m512d u6 = _mm512_shuffle_f64x2(t5, t7, 0x88), u7 = _mm512_shuffle_f64x2(t5, t7, 0xDD);     \
        v0 = _mm512_shuffle_f64x2(u0, u4, 0x88), v4 = _mm512_shuffle_f64x2(u0, u4, 0xDD);                   \
        v1 = _mm512_shuffle_f64x2(u2, u6, 0x88), v5 = _mm512_shuffle_f64x2(u2, u6, 0xDD);                   \
        v2 = _mm512_shuffle_f64x2(u1, u5, 0x88), v6 = _mm512_shuffle_f64x2(u1, u5, 0xDD);                   \
        v3 = _mm512_shuffle_f64x2(u3, u7, 0x88), v7 = _mm512_shuffle_f64x2(u3, u7, 0xDD);                   \
    } while (0)
#endif

static inline __attribute__((always_inline)) void lane_in(const double *const *src, long count,
                                                          double *restrict lanes) {
    long c = 0;
#if defined(__AVX512F__) && AFSMC_LANES == 8
    for (; c + 8 <= count; c += 8) {
        __m512d v0 = _mm512_loadu_pd(src[0] + c), v1 = _mm512_loadu_pd(src[1] + c), v2 = _mm512_loadu_pd(src[2] + c),
                v3 = _mm512_loadu_pd(src[3] + c), v4 = _mm512_loadu_pd(src[4] + c), v5 = _mm512_loadu_pd(src[5] + c),
                v6 = _mm512_loadu_pd(src[6] + c), v7 = _mm512_loadu_pd(src[7] + c);
        AFSMC_TRANSPOSE8(v0, v1, v2, v3, v4, v5, v6, v7);
        double *to = lanes + c * 8;
        _mm512_storeu_pd(to, v0), _mm512_storeu_pd(to + 8, v1), _mm512_storeu_pd(to + 16, v2);
        _mm512_storeu_pd(to + 24, v3), _mm512_storeu_pd(to + 32, v4), _mm512_storeu_pd(to + 40, v5);
        _mm512_storeu_pd(to + 48, v6), _mm512_storeu_pd(to + 56, v7);
    }
    if (c < count) { /* the last r < 8 values of each row: masked loads (nothing read past a row), r rows stored */
        const long r = count - c;
        const __mmask8 m = (__mmask8)((1u << r) - 1u);
        __m512d v0 = _mm512_maskz_loadu_pd(m, src[0] + c), v1 = _mm512_maskz_loadu_pd(m, src[1] + c),
                v2 = _mm512_maskz_loadu_pd(m, src[2] + c), v3 = _mm512_maskz_loadu_pd(m, src[3] + c),
                v4 = _mm512_maskz_loadu_pd(m, src[4] + c), v5 = _mm512_maskz_loadu_pd(m, src[5] + c),
                v6 = _mm512_maskz_loadu_pd(m, src[6] + c), v7 = _mm512_maskz_loadu_pd(m, src[7] + c);
        AFSMC_TRANSPOSE8(v0, v1, v2, v3, v4, v5, v6, v7);
        double *to = lanes + c * 8;
        _mm512_storeu_pd(to, v0);
        if (r > 1) _mm512_storeu_pd(to + 8, v1);
        if (r > 2) _mm512_storeu_pd(to + 16, v2);
        if (r > 3) _mm512_storeu_pd(to + 24, v3);
        if (r > 4) _mm512_storeu_pd(to + 32, v4);
        if (r > 5) _mm512_storeu_pd(to + 40, v5);
        if (r > 6) _mm512_storeu_pd(to + 48, v6);
        c = count;
    }
#endif
    for (; c < count; c++)
        for (long l = 0; l < AFSMC_LANES; l++) lanes[c * AFSMC_LANES + l] = src[l][c];
}

static inline __attribute__((always_inline)) void lane_out(const double *restrict lanes, long count,
                                                           double *const *dst) {
    long c = 0;
#if defined(__AVX512F__) && AFSMC_LANES == 8
    for (; c + 8 <= count; c += 8) {
        const double *from = lanes + c * 8;
        __m512d v0 = _mm512_loadu_pd(from), v1 = _mm512_loadu_pd(from + 8), v2 = _mm512_loadu_pd(from + 16),
                v3 = _mm512_loadu_pd(from + 24), v4 = _mm512_loadu_pd(from + 32), v5 = _mm512_loadu_pd(from + 40),
                v6 = _mm512_loadu_pd(from + 48), v7 = _mm512_loadu_pd(from + 56);
        AFSMC_TRANSPOSE8(v0, v1, v2, v3, v4, v5, v6, v7);
        _mm512_storeu_pd(dst[0] + c, v0), _mm512_storeu_pd(dst[1] + c, v1), _mm512_storeu_pd(dst[2] + c, v2);
        _mm512_storeu_pd(dst[3] + c, v3), _mm512_storeu_pd(dst[4] + c, v4), _mm512_storeu_pd(dst[5] + c, v5);
        _mm512_storeu_pd(dst[6] + c, v6), _mm512_storeu_pd(dst[7] + c, v7);
    }
    if (c < count) { /* the last r < 8 values: r rows loaded (the rest zeros), masked stores (nothing written past) */
        const long r = count - c;
        const __mmask8 m = (__mmask8)((1u << r) - 1u);
        const double *from = lanes + c * 8;
        const __m512d zero = _mm512_setzero_pd();
        __m512d v0 = _mm512_loadu_pd(from), v1 = r > 1 ? _mm512_loadu_pd(from + 8) : zero,
                v2 = r > 2 ? _mm512_loadu_pd(from + 16) : zero, v3 = r > 3 ? _mm512_loadu_pd(from + 24) : zero,
                v4 = r > 4 ? _mm512_loadu_pd(from + 32) : zero, v5 = r > 5 ? _mm512_loadu_pd(from + 40) : zero,
                v6 = r > 6 ? _mm512_loadu_pd(from + 48) : zero, v7 = zero;
        AFSMC_TRANSPOSE8(v0, v1, v2, v3, v4, v5, v6, v7);
        _mm512_mask_storeu_pd(dst[0] + c, m, v0), _mm512_mask_storeu_pd(dst[1] + c, m, v1);
        _mm512_mask_storeu_pd(dst[2] + c, m, v2), _mm512_mask_storeu_pd(dst[3] + c, m, v3);
        _mm512_mask_storeu_pd(dst[4] + c, m, v4), _mm512_mask_storeu_pd(dst[5] + c, m, v5);
        _mm512_mask_storeu_pd(dst[6] + c, m, v6), _mm512_mask_storeu_pd(dst[7] + c, m, v7);
        c = count;
    }
#endif
    for (; c < count; c++)
        for (long l = 0; l < AFSMC_LANES; l++) dst[l][c] = lanes[c * AFSMC_LANES + l];
}

/* Where a kind's block function finds its inputs and puts its outputs (kernel_source.py's block_layout): the first
 * value of each part; value k of lane l of a part is at (first + k) * AFSMC_LANES + l. */
typedef struct {
    long z, th, R, Rs, in_size;
    long x, w, terms, s, e, u, dth, ds, zdot, big, out_size;
} BlockLayout;

static BlockLayout block_layout(const Kind *K, long n) {
    BlockLayout b;
    b.z = 0, b.th = b.z + K->nz, b.R = b.th + K->nc, b.Rs = b.R + 4 * n, b.in_size = b.Rs + n;
    b.x = 0, b.w = b.x + 4 * n, b.terms = b.w + K->m, b.s = b.terms + 2 * n, b.e = b.s + n, b.u = b.e + 4 * n;
    b.dth = b.u + n, b.ds = b.dth + K->nc, b.zdot = b.ds + 2, b.big = b.zdot + K->nz, b.out_size = b.big + 1;
    return b;
}

/* The block's received sums R and Rs into its inputs (each receiver's links in link order, as receive), its block
 * function on them (z and th already in `in`), and the checks of each lane into flag[l]: 0, or the first that fails,
 * 1 its own terms (x, w), 2 its received x-parts, 3 its received s or controller states, 4 a singular Phi
 * (fused_failure's flags); whether any lane failed. The lanes of an argument of sin or cos beyond AFSMC_TRIG_MAX are
 * made again with libm's. `shift` is receive's. */
static int block_run(Net *net, long block, const Kind *K, BlockLayout b, double *restrict in, double *restrict out,
                     long shift, unsigned char *flag) {
    const long n = net->n, L = AFSMC_LANES, q0 = net->blk_ptr[block], count = net->blk_ptr[block + 1] - q0;
    const double *p = net->blk_prm + net->blk_prm_off[block]; /* the block's parameters, lane by lane */
    int single = count == L; /* every lane receives one link: its packet moved in, then weighed in the lanes */
    for (long l = 0; l < count && single; l++) {
        const long i = net->order[q0 + l];
        single = net->in_ptr[i + 1] - net->in_ptr[i] == 1;
    }
    if (single) {
        const double *packets[AFSMC_LANES];
        double weight[AFSMC_LANES];
        for (long l = 0; l < L; l++) {
            const long link = net->in_link[net->in_ptr[net->order[q0 + l]]];
            packets[l] = net->dl[link] + shift, weight[l] = net->link_weight[link];
        }
        double *restrict R = in + b.R * L; /* R, then Rs: b.Rs = b.R + 4n */
        lane_in(packets, 5 * n, R);
        for (long k = 0; k < 5 * n; k++)
            for (long l = 0; l < L; l++) R[k * L + l] = 0.0 + weight[l] * R[k * L + l];
    } else {
        /* each lane's sums in a row of its own (vector loops), then into its lane */
        AFSMC_ROWS double sums[AFSMC_LANES * 5 * n];
        const double *rows[AFSMC_LANES];
        for (long l = 0; l < L; l++) {
            double *restrict sum = sums + l * 5 * n;
            rows[l] = sum;
            const long i = l < count ? net->order[q0 + l] : -1; /* the lanes past a short block: zeros */
            const long q1 = i < 0 ? 0 : net->in_ptr[i], q2 = i < 0 ? 0 : net->in_ptr[i + 1];
            if (q1 == q2) {
                for (long k = 0; k < 5 * n; k++) sum[k] = 0.0;
                continue;
            }
            for (long q = q1; q < q2; q++) { /* 0 + the first link's term (not stored first: no store to reload) */
                const long link = net->in_link[q];
                const double *restrict packet = net->dl[link] + shift, weight = net->link_weight[link];
                if (q == q1)
                    for (long k = 0; k < 5 * n; k++) sum[k] = 0.0 + weight * packet[k];
                else
                    for (long k = 0; k < 5 * n; k++) sum[k] += weight * packet[k];
            }
        }
        lane_in(rows, 5 * n, in + b.R * L); /* R, then Rs: b.Rs = b.R + 4n */
    }
    K->block(0, count, in, p, out);
    for (long l = 0; l < count; l++)
        if (!(out[b.big * L + l] < AFSMC_TRIG_MAX)) K->block_exact(l, l + 1, in, p, out);
    /* The checks, in the lanes: v * 0 is NaN exactly when v is not finite (else +-0, whose sums stay +-0), so a sum
     * of them is NaN exactly when one of its values is not finite. */
    double own[AFSMC_LANES], received[AFSMC_LANES], states[AFSMC_LANES], scale[AFSMC_LANES];
    int bad[AFSMC_LANES];
    for (long l = 0; l < L; l++) own[l] = received[l] = states[l] = 0.0, scale[l] = 1.0;
    for (long k = 0; k < 4 * n + K->m; k++) /* x then w: b.w = b.x + 4n */
        for (long l = 0; l < L; l++) own[l] += out[(b.x + k) * L + l] * 0.0;
    for (long k = 0; k < 4 * n; k++)
        for (long l = 0; l < L; l++) received[l] += in[(b.R + k) * L + l] * 0.0;
    for (long k = 0; k < n; k++)
        for (long l = 0; l < L; l++) states[l] += in[(b.Rs + k) * L + l] * 0.0;
    for (long k = 0; k < K->nc; k++)
        for (long l = 0; l < L; l++) states[l] += in[(b.th + k) * L + l] * 0.0;
    for (long k = 0; k < n; k++) /* max |Phi_ij| ** n */
        for (long l = 0; l < L; l++) scale[l] *= out[(b.ds + 1) * L + l];
    int any = 0;
    for (long l = 0; l < L; l++) {
        const double det = out[b.ds * L + l];
        const int singular = !isfinite(det) || fabs(det) <= p[(2 * K->np + 8 + n) * L + l] * scale[l];
        bad[l] = own[l] != own[l]             ? 1
                 : received[l] != received[l] ? 2
                 : states[l] != states[l]     ? 3
                 : singular                   ? 4
                                              : 0;
        any |= l < count ? bad[l] : 0;
    }
    for (long l = 0; l < count; l++) flag[l] = (unsigned char)bad[l];
    return any;
}

/* The work rows of the block's lanes: into rows[l] when that is set (rows NULL: none), and into the agent's own work
 * row when its checks failed (the failure's report reads it). */
static void block_rows(Net *net, long block, const Kind *K, BlockLayout b, const double *in, const double *out,
                       double *const *rows, const unsigned char *flag) {
    const long n = net->n, L = AFSMC_LANES, q0 = net->blk_ptr[block], count = net->blk_ptr[block + 1] - q0;
    const struct { const double *from; long count, to; } part[] = { /* a part of the lanes -> a field of the row */
        {out + b.x * L, 4 * n, net->w_x}, {out + b.w * L, K->m, net->w_w}, {out + b.terms * L, 2 * n, net->w_terms},
        {out + b.x * L, 2 * n, net->w_packet}, {out + b.terms * L, 2 * n, net->w_packet + 2 * n},
        {out + b.s * L, n, net->w_packet + 4 * n}, {in + b.R * L, 4 * n, net->w_R}, {in + b.Rs * L, n, net->w_Rs},
        {out + b.u * L, n, net->w_u}, {out + b.e * L, 4 * n, net->w_e}, {out + b.ds * L, 2, net->w_ds}};
    const size_t parts = sizeof part / sizeof part[0];
    int whole = rows && count == L; /* every lane has its row: the parts move lane_out's way */
    for (long l = 0; l < count && whole; l++) whole = rows[l] != NULL;
    if (whole) {
        double *to[AFSMC_LANES];
        for (size_t p = 0; p < parts; p++) {
            for (long l = 0; l < L; l++) to[l] = rows[l] + part[p].to;
            lane_out(part[p].from, part[p].count, to);
        }
        return;
    }
    for (long l = 0; l < count; l++) {
        double *a = rows && rows[l] ? rows[l] : flag[l] ? net->work + net->order[q0 + l] * net->ws : NULL;
        if (!a) continue;
        for (size_t p = 0; p < parts; p++)
            for (long k = 0; k < part[p].count; k++) a[part[p].to + k] = part[p].from[k * L + l];
    }
}

/* a whole block whose agents' states follow each other in X (plant then controller, agent after agent, from X + lo):
 * then the lanes' states are moved in loops of fixed length */
static int block_tiled(const Net *net, long block, long width) {
    const long q0 = net->blk_ptr[block], count = net->blk_ptr[block + 1] - q0;
    if (count != AFSMC_LANES) return 0;
    const long first = net->order[q0];
    for (long l = 0; l < count; l++) {
        const long i = net->order[q0 + l];
        if (net->z_off[i] != net->z_off[first] + l * width || net->c_off[i] - net->z_off[i] != KINDS[net->kind[i]].nz)
            return 0;
    }
    return 1;
}

/* The one-pass evaluation of the agents of a block, order[blk_ptr[block] ..] (one kind, AFSMC_LANES at most), by their
 * kind's block function, one agent per SIMD lane: agent l's plant state at z[l] and controller states at c[l], its
 * derivative into xdot (at its z_off and c_off), its work row into rows[l] when that is set, flag[l] as block_run's;
 * then, with a stage that has err, its error ratio. `shift` is receive's. */
static void block_evaluate(Net *net, long block, const double *const *z, const double *const *c, double *xdot,
                           double *const *rows, const Stage *st, long shift, unsigned char *flag) {
    const long n = net->n, L = AFSMC_LANES, q0 = net->blk_ptr[block], count = net->blk_ptr[block + 1] - q0;
    const Kind *K = &KINDS[net->kind[net->order[q0]]];
    const BlockLayout b = block_layout(K, n);
    const long nz = K->nz, nc = K->nc, width = nz + nc;
    AFSMC_ROWS double in[b.in_size * L], out[b.out_size * L];
    int tiled = block_tiled(net, block, width);
    for (long l = 0; l < count && tiled; l++) tiled = z[l] == z[0] + l * width && c[l] == z[l] + nz;
    const double *from[AFSMC_LANES];
    double *to[AFSMC_LANES];
    if (tiled) {
        for (long l = 0; l < L; l++) from[l] = z[0] + l * width;
        lane_in(from, width, in + b.z * L); /* z, then th: b.th = nz */
    } else {
        for (long l = 0; l < count; l++) {
            for (long k = 0; k < nz; k++) in[(b.z + k) * L + l] = z[l][k];
            for (long k = 0; k < nc; k++) in[(b.th + k) * L + l] = c[l][k];
        }
    }
    const int any = block_run(net, block, K, b, in, out, shift, flag);
    block_rows(net, block, K, b, in, out, rows, flag);
    const long first = net->order[q0];
    if (tiled && !any) { /* the derivatives of the whole block: z_dot then the adaptive derivatives, agent by agent */
        double *dst = xdot + net->z_off[first];
        for (long l = 0; l < L; l++) to[l] = dst + l * width;
        lane_out(out + b.zdot * L, nz, to);
        for (long l = 0; l < L; l++) to[l] = dst + l * width + nz;
        lane_out(out + b.dth * L, nc, to);
    } else {
        for (long l = 0; l < count; l++) {
            if (flag[l]) continue;
            const long i = net->order[q0 + l];
            for (long k = 0; k < nz; k++) xdot[net->z_off[i] + k] = out[(b.zdot + k) * L + l];
            for (long k = 0; k < nc; k++) xdot[net->c_off[i] + k] = out[(b.dth + k) * L + l];
        }
    }
    if (st && st->err)
        for (long l = 0; l < count; l++) {
            const long i = net->order[q0 + l];
            if (!flag[l]) stage_error(st, i, net->N, net->z_off[i], agent_end(net, i));
        }
}

static int singular_phi(const Net *net, double t, long q, double *info) {
    const long i = net->order[q];
    const double *a = net->work + i * net->ws;
    info[3] = a[net->w_ds];
    for (long k = 0; k < 4 * net->n; k++) info[4 + k] = a[net->w_x + k];
    return fail(info, SINGULAR_PHI, t, i);
}

/* The failure of a fused evaluation from its flags (1: own terms, 2: received x-parts, 3: received s or
 * controller states, 4: singular Phi), in the order of the three-pass evaluation: the first agent whose own terms
 * failed, else the first whose received x-parts did, else in the first group with a failed control its first
 * non-finite input, else its first singular Phi. */
static int fused_failure(const Net *net, double t, double *info) {
    const unsigned char *flag = net->flag;
    long first[5] = {-1, -1, -1, -1, -1};
    for (long q = 0; q < net->N; q++)
        if (flag[q] && first[flag[q]] < 0) first[flag[q]] = q;
    if (first[1] >= 0) return fail(info, NONFINITE_SIGNALS, t, net->order[first[1]]);
    if (first[2] >= 0) return fail(info, NONFINITE_SIGNALS, t, net->order[first[2]]);
    long q = first[3] >= 0 && (first[4] < 0 || first[3] < first[4]) ? first[3] : first[4];
    long grp = 0;
    while (net->group_ptr[grp + 1] <= q) grp++;
    for (long r = q; r < net->group_ptr[grp + 1]; r++)
        if (flag[r] == 3) return fail(info, NONFINITE_SIGNALS, t, net->order[r]);
    return singular_phi(net, t, q, info);
}

/* The network's derivative at (t, X) into xdot, with what every link delivers already in net->dl (and, with st,
 * the stage's work of each agent around its evaluation; X is then st->X). When no link delivers a packet of this
 * evaluation (net->delayed_only) each agent is evaluated whole in one pass, in its work row unless the stage is not
 * kept (then on the stack; without a stage the rows are read after: the ring, the samples, the summary); otherwise
 * in three passes (own terms, received x-parts and s, then group by group received s, control and derivative), the
 * checks of a group's inputs before its control as the numpy engine makes them. */
static int evaluate(Net *net, double t, const double *X, double *xdot, double *info, const Stage *st) {
    const long N = net->N;
    unsigned char *flag = net->flag;
    long bad;
    if (net->delayed_only) {
        const int keep = !st || st->kept;
        int any = 0;
        PARALLEL_BLOCKS_ANY(net, N, any)
        for (long bk = 0; bk < net->n_blocks; bk++) {
            const long q0 = net->blk_ptr[bk], count = net->blk_ptr[bk + 1] - q0, first = net->order[q0];
            const long width = agent_end(net, first) - net->z_off[first]; /* the states of an agent of the kind */
            double own_states[AFSMC_LANES * width];                           /* the stage states when not kept */
            const double *z[AFSMC_LANES], *c[AFSMC_LANES];
            double *rows[AFSMC_LANES];
            for (long l = 0; l < count; l++) {
                const long i = net->order[q0 + l], lo = net->z_off[i];
                const double *state = X + lo;
                if (st) {
                    double *target = keep ? st->X + lo : own_states + l * width;
                    stage_state(st, lo, agent_end(net, i), target);
                    state = target;
                }
                z[l] = state, c[l] = state + (net->c_off[i] - lo);
                rows[l] = keep ? net->work + i * net->ws : NULL;
            }
            block_evaluate(net, bk, z, c, xdot, rows, st, 0, flag + q0);
            for (long l = 0; l < count; l++)
                if (flag[q0 + l]) any = 1;
        }
        return any ? fused_failure(net, t, info) : OK;
    }
    PARALLEL(net, N)
    for (long q = 0; q < N; q++) {
        const long i = net->order[q], lo = net->z_off[i];
        if (st) stage_state(st, lo, agent_end(net, i), st->X + lo);
        flag[q] = (unsigned char)agent_own(net, q, X + lo, net->work + net->order[q] * net->ws);
    }
    if ((bad = first_flag(flag, N)) >= 0) return fail(info, NONFINITE_SIGNALS, t, net->order[bad]);
    PARALLEL(net, N)
    for (long q = 0; q < N; q++) flag[q] = (unsigned char)agent_slide(net, q, net->work + net->order[q] * net->ws, 0);
    if ((bad = first_flag(flag, N)) >= 0) return fail(info, NONFINITE_SIGNALS, t, net->order[bad]);
    for (long grp = 0; grp < net->n_groups; grp++) {
        const long first = net->group_ptr[grp], count = net->group_ptr[grp + 1] - first;
        PARALLEL(net, count)
        for (long q = first; q < first + count; q++) {
            const long i = net->order[q];
            flag[q - first] = (unsigned char)agent_control(net, q, X + net->z_off[i], X + net->c_off[i], xdot, st,
                                                            net->work + i * net->ws, 0);
        }
        long singular = -1;
        for (long q = 0; q < count; q++) {
            if (flag[q] == 1) return fail(info, NONFINITE_SIGNALS, t, net->order[first + q]);
            if (flag[q] == 2 && singular < 0) singular = q;
        }
        if (singular >= 0) return singular_phi(net, t, first + singular, info);
    }
    return OK;
}

static void record(Net *net, long step, int stage) {
    long size = 5 * net->n;
    double *row = net->ring + ((step % net->ring_len) * 4 + stage) * net->n_senders * size;
    PARALLEL(net, net->n_senders)
    for (long slot = 0; slot < net->n_senders; slot++) {
        const double *packet = net->work + net->slot_row[slot] * net->ws + net->w_packet;
        for (long k = 0; k < size; k++) row[slot * size + k] = packet[k];
    }
}

/* ======================================================================================= modelled links
 * The links whose delay is not one constant (docs/theory.md §10.9): streaming links whose delay varies (sinusoid,
 * table) and packet links (sampled, random delays, losses). What each delivers is stated once, in
 * afsmc_blocks/links/models.py (its C twin afsmc_links.h computes the packets); how a fixed-step run reads it is
 * afsmc_blocks/engines/link_history.py, whose operations these are, in its order, so that the numpy engine and this
 * kernel agree to rounding:
 *
 *  - a streaming varying link delivers its sender's packet at sigma = t - T(t) (P(0) for sigma <= 0) as the cubic
 *    through the sender's stage-0 packets at four steps (model_stencil), kept in `hist` for the longest such delay;
 *    the four steps keep clear of the sender's kinks (kink_times, computed in Python);
 *  - a packet link delivers the content it holds (`held`): the sender's packet at the send instant, a step's stage
 *    0, captured after that evaluation (model_finish) and copied into `held` when it arrives; a packet that arrives
 *    the instant it is sent is the sender's packet of this evaluation (`current`). The links of one sender that send
 *    at the same instants (one sample period and offset) share the contents of their packets: a *send group*, whose
 *    ring of contents holds the packets any of its links may have in flight (a star of 10^4 links at 1 kHz keeps
 *    700 packets once, not 10^4 times).
 *
 * Memory: hist spans the longest varying delay; each send group's ring and each packet link's schedule the packets in
 * flight (LinkModel.in_flight); `held` one packet per link. */
typedef struct ModelLinks {
    long count, width;                 /* modelled links, values of a packet (5n) */
    const long *link;                  /* (count) each one's index among the links */
    const AfsmcLinkModel *model;       /* (count) */
    const long *row;                   /* (count) the sender's row in hist (streaming), -1 for a packet link */
    long n_rows, hist_len;
    const long *row_agent;             /* (n_rows) the agent of each row */
    double *hist, *start;              /* (hist_len, n_rows, width) stage-0 packets; (n_rows, width) P(0) */
    const long *kink_ptr;              /* (n_rows + 1) each row's kinks in `kinks` (ascending) */
    const double *kinks;
    AfsmcLinkSchedule *sched;          /* (count) the packet links' schedules */
    const long *flight_ptr;            /* (count + 1) each packet link's first entry in the schedules' rings */
    double *flight_arrival, *flight_send;
    long *flight_index;                /* (flight_ptr[count]) the schedules' rings of packets in flight */
    long n_send_groups;
    const long *send_group;            /* (count) the send group of each packet link, -1 for a streaming one */
    const long *group_first;           /* (n_send_groups) a link of each group (its sends are the group's) */
    const long *group_ptr;             /* (n_send_groups + 1) each group's first entry in `contents` */
    double *contents;                  /* (group_ptr[n_send_groups], width) the contents of the packets in flight */
    double *held;                      /* (count, width) what each link delivers (a packet link: the held content) */
    long *pending_first, *pending_n;   /* (count) the packets sent at this evaluation */
    long *current;                     /* (count) delivers the sender's packet of this evaluation */
    long latest;                       /* the last step whose stage-0 packets are in hist */
} ModelLinks;

#define AFSMC_ON_GRID 1e-9  /* engines/grid.py's ON_GRID */

/* link_history.stencil: the first of the steps whose stage-0 packets give the packet at sigma, their weights into
 * w and their number into *count */
static long model_stencil(double sigma, double h, long latest, const double *kinks, long n_kinks, double *w,
                          long *count) {
    static const long starts[5] = {-1, 0, -2, -3, 1};  /* link_history.STENCIL_STARTS */
    const double position = sigma / h;
    const long g = (long)floor(position + AFSMC_ON_GRID);
    if (position - (double)g < AFSMC_ON_GRID) {
        w[0] = 1.0;
        *count = 1;
        return g;
    }
    const double tol = AFSMC_ON_GRID * h;
    for (int s = 0; s < 5; s++) {
        const long first = g + starts[s];
        if (first < 0 || first + 3 > latest) continue;
        double low = (double)first * h, high = (double)(first + 3) * h;
        if (sigma < low) low = sigma;
        if (sigma > high) high = sigma;
        long lo = 0, hi = n_kinks;  /* bisect_right(kinks, low + tol) */
        while (lo < hi) {
            long mid = (lo + hi) / 2;
            if (kinks[mid] <= low + tol) lo = mid + 1; else hi = mid;
        }
        if (lo < n_kinks && kinks[lo] < high - tol) continue;
        const double u = position - (double)first, a = u - 1.0, b = u - 2.0, c = u - 3.0;
        w[0] = -(a * b * c) / 6.0, w[1] = u * b * c / 2.0, w[2] = -(u * a * c) / 2.0, w[3] = u * a * b / 6.0;
        *count = 4;
        return first;
    }
    const long n = latest + 1 < 4 ? latest + 1 : 4;
    long first = g - 1 < 0 ? 0 : g - 1;
    if (first > latest - n + 1) first = latest - n + 1;
    const double u = position - (double)first;
    for (long j = 0; j < n; j++) {
        double v = 1.0;
        for (long m = 0; m < n; m++)
            if (m != j) v = v * (u - (double)m) / (double)(j - m);
        w[j] = v;
    }
    *count = n;
    return first;
}

/* Packet link k at an evaluation at t (from the right or the left): what has been sent (to be captured after the
 * evaluation: pending_first, pending_n) and what has arrived; the held content updated unless the newly held packet
 * is one just sent (then `current`). Returns whether the held packet changed, or -1 when a packet was sent at
 * another time than t or when `sends` is 0 (a send instant is an evaluation of the sender from the right), or more
 * packets are in flight than its slots. */
static int packet_advance(ModelLinks *ml, long k, double t, int right, int sends) {
    const AfsmcLinkModel *m = ml->model + k;
    AfsmcLinkSchedule *sc = ml->sched + k;
    long first, sent;
    const int changed = afsmc_link_advance(m, sc, t, right, &first, &sent);
    if (changed < 0 || (sent > 0 && (!sends || !afsmc_happened(afsmc_link_send_time(m, first), t, 1)
                                     || afsmc_happened(afsmc_link_send_time(m, first + sent - 1), t, 0))))
        return -1;
    ml->pending_first[k] = first, ml->pending_n[k] = sent;
    if (changed) {
        ml->current[k] = sc->held >= first && sc->held < first + sent;
        if (!ml->current[k]) {
            const long width = ml->width, g = ml->send_group[k], cap = ml->group_ptr[g + 1] - ml->group_ptr[g];
            const double *content = ml->contents + (ml->group_ptr[g] + sc->held % cap) * width;
            for (long q = 0; q < width; q++) ml->held[k * width + q] = content[q];
        }
    }
    return changed;
}

/* What every modelled link delivers at stage `stage` of `step` (at t; from the left at stage 3, the step's end):
 * net->dl points each at its value, or at its sender's packet of this evaluation (`current`). */
static int model_deliver(Net *net, long step, int stage, double t) {
    ModelLinks *ml = net->ml;
    const long width = ml->width;
    const int right = stage != 3;
    int now_packets = 0;
    unsigned char *flag = net->flag;
    ml->latest = stage == 0 ? step - 1 : step;
    PARALLEL_ANY(net, ml->count, now_packets)
    for (long k = 0; k < ml->count; k++) {
        const AfsmcLinkModel *m = ml->model + k;
        const long l = ml->link[k];
        double *out = ml->held + k * width;
        flag[k] = 0;
        if (ml->row[k] >= 0) {  /* streaming: the sender's packet at t - T(t) */
            const long r = ml->row[k];
            const double sigma = t - afsmc_link_delay(m, t);
            net->dl[l] = out;
            if (sigma <= 0.0) {
                for (long q = 0; q < width; q++) out[q] = ml->start[r * width + q];
                continue;
            }
            double w[4];
            long count;
            const long first = model_stencil(sigma, net->h, ml->latest, ml->kinks + ml->kink_ptr[r],
                                             ml->kink_ptr[r + 1] - ml->kink_ptr[r], w, &count);
            const double *p0 = ml->hist + ((first % ml->hist_len) * ml->n_rows + r) * width;
            for (long q = 0; q < width; q++) out[q] = w[0] * p0[q];
            for (long j = 1; j < count; j++) {
                const double *p = ml->hist + (((first + j) % ml->hist_len) * ml->n_rows + r) * width;
                for (long q = 0; q < width; q++) out[q] = out[q] + w[j] * p[q];
            }
            continue;
        }
        const int changed = packet_advance(ml, k, t, right, stage == 0);  /* a packet link */
        if (changed < 0) {
            flag[k] = 1;
            continue;
        }
        if (ml->current[k]) now_packets = 1;
        net->dl[l] = ml->current[k] ? net->work + net->link_sender[l] * net->ws + net->w_packet : out;
    }
    long bad = first_flag(flag, ml->count);
    if (bad >= 0) return LINK_OFF_GRID;
    if (now_packets) net->delayed_only = 0;
    return OK;
}

/* After an evaluation: the senders' stage-0 packets into hist, the contents of the packets sent at it into their
 * send groups' rings, and a packet that arrived at once becomes its link's held content */
static void model_finish(Net *net, long step, int stage) {
    ModelLinks *ml = net->ml;
    const long width = ml->width;
    if (stage == 0 && ml->n_rows > 0) {
        double *rows = ml->hist + (step % ml->hist_len) * ml->n_rows * width;
        PARALLEL(net, ml->n_rows)
        for (long r = 0; r < ml->n_rows; r++) {
            const double *packet = net->work + ml->row_agent[r] * net->ws + net->w_packet;
            for (long q = 0; q < width; q++) rows[r * width + q] = packet[q];
        }
    }
    PARALLEL(net, ml->n_send_groups)
    for (long g = 0; g < ml->n_send_groups; g++) {  /* the group's sends are those of each of its links */
        const long k = ml->group_first[g], l = ml->link[k], cap = ml->group_ptr[g + 1] - ml->group_ptr[g];
        const double *packet = net->work + net->link_sender[l] * net->ws + net->w_packet;
        for (long i = ml->pending_first[k]; i < ml->pending_first[k] + ml->pending_n[k]; i++) {
            double *content = ml->contents + (ml->group_ptr[g] + i % cap) * width;
            for (long q = 0; q < width; q++) content[q] = packet[q];
        }
    }
    PARALLEL(net, ml->count)
    for (long k = 0; k < ml->count; k++) {
        if (ml->row[k] >= 0 || ml->pending_n[k] == 0) continue;
        if (ml->current[k]) {
            const double *packet = net->work + net->link_sender[ml->link[k]] * net->ws + net->w_packet;
            for (long q = 0; q < width; q++) ml->held[k * width + q] = packet[q];
            ml->current[k] = 0;
        }
        ml->pending_n[k] = 0;
    }
}

/* The schedules before the first packet, and the t = 0 packets (every link delivering its sender's current one,
 * afsmc_flat_start's evaluation) as every modelled link's pre-history and held content */
static void model_start(Net *net) {
    ModelLinks *ml = net->ml;
    const long width = ml->width;
    for (long k = 0; k < ml->count; k++) {
        const long l = ml->link[k];
        const double *packet = net->work + net->link_sender[l] * net->ws + net->w_packet;
        if (ml->row[k] < 0) {
            const long at = ml->flight_ptr[k];
            afsmc_link_reset(ml->sched + k, ml->flight_ptr[k + 1] - at, ml->flight_arrival + at, ml->flight_send + at,
                             ml->flight_index + at);
        }
        for (long q = 0; q < width; q++) ml->held[k * width + q] = packet[q];
        ml->current[k] = ml->pending_n[k] = 0;
    }
    for (long r = 0; r < ml->n_rows; r++)
        for (long q = 0; q < width; q++)
            ml->start[r * width + q] = net->work[ml->row_agent[r] * net->ws + net->w_packet + q];
}

/* the outputs agent<i>_<signal>[k] and link<j>to<i>_<field>[k] of the last evaluation */
static void sample(const Net *net, double *y) {
    const long n = net->n;
    for (long i = 0; i < net->N; i++) {
        const Kind *K = &KINDS[net->kind[i]];
        const double *a = net->work + i * net->ws;
        double *out = y + net->out_off[i];
        long o = 0;
        for (long k = 0; k < 4 * n; k++) out[o++] = a[net->w_x + k];
        for (long k = 0; k < K->m; k++) out[o++] = a[net->w_w + k];
        for (long k = 0; k < n; k++) out[o++] = a[net->w_u + k];
        for (long k = 0; k < 2 * n; k++) out[o++] = a[net->w_terms + k];  /* f1, Jf */
        for (long k = 0; k < n; k++) out[o++] = a[net->w_packet + 4 * n + k];  /* s */
        for (long k = 0; k < 4 * n; k++) out[o++] = a[net->w_e + k];
    }
    for (long l = 0; l < net->L; l++) {  /* what the links delivered in the last evaluation (stage 0) */
        const double *p = net->dl[l];
        for (long k = 0; k < 5 * n; k++) y[net->link_out + l * 5 * n + k] = p[k];
    }
}

/* The summary of engines/record.py over all agents, from the last evaluation: x1 mean, min and max per channel,
 * E = (sum_{i > 1} ||x1_i - x1_1||^2)^(1/2), max_i ||x1_i - x_d||_inf, max |u| and max |s|. Agents in row order. */
static void summarise(const Net *net, double *out) {
    const long n = net->n, N = net->N;
    double *mean = out, *low = out + n, *high = out + 2 * n;
    double e2 = 0.0, track = 0.0, umax = 0.0, smax = 0.0;
    /* the values the sums read, gathered on the threads into one row per agent: the sums (in row order, by one
     * thread) then read one contiguous array instead of three places of every work row and the parameters */
    PARALLEL(net, N)
    for (long i = 0; i < N; i++) {
        const double *a = net->work + i * net->ws;
        const double *g = net->prm + net->prm_off[i] + 2 * KINDS[net->kind[i]].np;  /* gains, then x_d */
        double *b = net->gathered + i * 5 * n;
        for (long k = 0; k < 2 * n; k++) b[k] = a[net->w_x + k];
        for (long k = 0; k < n; k++) {
            b[2 * n + k] = g[6 + k];
            b[3 * n + k] = a[net->w_u + k];
            b[4 * n + k] = a[net->w_packet + 4 * n + k];
        }
    }
    const double *first = net->gathered;
    for (long k = 0; k < n; k++) {
        mean[k] = 0.0;
        low[k] = INFINITY;
        high[k] = -INFINITY;
    }
    for (long i = 0; i < N; i++) {
        const double *b = net->gathered + i * 5 * n;
        for (long k = 0; k < n; k++) {
            double v = b[k], d = v - first[k], r = fabs(v - b[2 * n + k]);
            double u = fabs(b[3 * n + k]), s = fabs(b[4 * n + k]);
            mean[k] += v;
            if (v < low[k]) low[k] = v;
            if (v > high[k]) high[k] = v;
            if (i > 0) e2 += d * d;
            if (r > track) track = r;
            if (u > umax) umax = u;
            if (s > smax) smax = s;
        }
    }
    for (long k = 0; k < n; k++) mean[k] /= (double)N;
    out[3 * n] = sqrt(e2);
    out[3 * n + 1] = track;
    out[3 * n + 2] = umax;
    out[3 * n + 3] = smax;
}

/* One stored sample from the last evaluation: the kept outputs and the summary into y, the kept states of X into x. */
static void store(const Net *net, const double *X, double *y, double *x) {
    if (net->rec_out == 0) {
        sample(net, y);
    } else if (net->n_rec_out > 0) {
        sample(net, net->row);
        for (long k = 0; k < net->n_rec_out; k++) y[k] = net->row[net->rec_out[k]];
    }
    if (net->summary) summarise(net, y + net->n_rec_out);
    if (net->rec_state == 0) {
        for (long k = 0; k < net->n_state; k++) x[k] = X[k];
    } else {
        for (long k = 0; k < net->n_rec_state; k++) x[k] = X[net->rec_state[k]];
    }
}

/* The metric signals of the last evaluation into the next row of f_out (progress[2] counts them). */
static void store_fine(Net *net, double t, long *progress) {
    if (net->f_out == 0 || progress[2] >= net->f_cap) return;
    if (net->f_t) net->f_t[progress[2]] = t;
    double *out = net->f_out + progress[2] * (net->n_fine + 3 * net->fine_summary);
    if (net->n_fine > 0) {
        const long width = 2 * net->n, agents = net->n_fine / width;
        for (long q = 0; q < agents; q++) {
            const double *a = net->work + net->fine_rows[q] * net->ws + net->w_x;
            for (long k = 0; k < width; k++) out[q * width + k] = a[k];
        }
    }
    if (net->fine_summary) {
        const long n = net->n;
        summarise(net, net->scratch);
        out[net->n_fine] = net->scratch[3 * n];
        out[net->n_fine + 1] = net->scratch[3 * n + 1];
        double rate = 0.0;  /* d(E^2)/dt = 2 sum_{i > 1} (x1_i - x1_1) . (x2_i - x2_1), from what summarise gathered */
        const double *first = net->gathered;
        for (long i = 1; i < net->N; i++) {
            const double *a = net->gathered + i * 5 * n;
            for (long k = 0; k < n; k++) rate += 2.0 * (a[k] - first[k]) * (a[n + k] - first[n + k]);
        }
        out[net->n_fine + 2] = rate;
    }
    progress[2]++;
}

/* At stage 0 of `step` (state x, derivative dx): its contributions to the samples (progress[1] counts those added;
 * the operations of engines/grid.py's SampleSum, in its order), and the metric signals at every step. */
static void keep_step(Net *net, long step, double t, const double *x, const double *dx, double *t_out, double *y_out,
                      long n_out, double *x_out, long *progress) {
    long c = progress[1];
    (void)t_out;
    if (c < net->n_contrib && net->c_step[c] == step) {
        const long S = net->n_rec_state;
        store(net, x, net->tmp_y, net->tmp_x);
        for (; c < net->n_contrib && net->c_step[c] == step; c++) {
            double *y = y_out + net->c_sample[c] * n_out, *xo = x_out + net->c_sample[c] * S;
            const double wy = net->c_wy[c], wx = net->c_wx[c], wf = net->c_wf[c];
            if (wy != 0.0)
                for (long k = 0; k < n_out; k++) y[k] += wy * net->tmp_y[k];
            if (wf != 0.0) {
                for (long k = 0; k < S; k++)
                    xo[k] += wx * net->tmp_x[k] + wf * (net->rec_state ? dx[net->rec_state[k]] : dx[k]);
            } else if (wx != 0.0) {
                for (long k = 0; k < S; k++) xo[k] += wx * net->tmp_x[k];
            }
        }
        progress[1] = c;
    }
    store_fine(net, t, progress);
}

/* agent row i's states (plant then controller, X[z_off .. c_off + nc)) hold a non-finite value, or its plant is
 * outside its domain */
static inline int agent_diverged(const Net *net, const double *X, long i) {
    const long lo = net->z_off[i];
    return !all_finite(X + lo, agent_end(net, i) - lo) || KINDS[net->kind[i]].domain(X + lo);
}

/* a non-finite state or a plant outside its domain (the caller finds which, as numpy does) */
static int diverged(const Net *net, const double *X) {
    int bad = 0;
    PARALLEL_ANY(net, net->N, bad)
    for (long i = 0; i < net->N; i++)
        if (agent_diverged(net, X, i)) bad = 1;
    return bad;
}

/* the agents' states tile the state vector, X[0 .. n_state), agent after agent, each plant's states followed by its
 * controller's (no value between them: then whole-vector loops serve them, and check no value that is not a state) */
static int states_tile(const Net *net) {
    int tiles = net->N > 0 && net->z_off[0] == 0 && agent_end(net, net->N - 1) == net->n_state;
    for (long i = 0; i < net->N && tiles; i++) {
        const int contiguous = net->c_off[i] == net->z_off[i] + KINDS[net->kind[i]].nz;
        tiles = contiguous && (i == 0 || net->z_off[i] == agent_end(net, i - 1));
    }
    return tiles;
}

/* An accepted step's last stage's derivative into the first stage's (FSAL), and whether its new state xn is
 * non-finite or a plant is outside its domain (diverged). When the agents tile the state vector (`tiles`:
 * states_tile), in chunks of the whole vector (one copy and one finiteness loop per chunk, not per agent), else
 * agent by agent. */
static int accept_state(const Net *net, int tiles, const double *restrict xn, double *restrict k_first,
                        const double *restrict k_last) {
    int bad = 0;
    if (tiles) {
        const long S = net->n_state, chunk = 4096, chunks = (S + chunk - 1) / chunk;
        PARALLEL_BLOCKS_ANY(net, net->N, bad)
        for (long c = 0; c < chunks; c++) {
            const long lo = c * chunk, count = S - lo < chunk ? S - lo : chunk;
            memcpy(k_first + lo, k_last + lo, sizeof(double) * count);
            if (!all_finite(xn + lo, count)) bad = 1;
        }
        PARALLEL_ANY(net, net->N, bad)
        for (long i = 0; i < net->N; i++)
            if (KINDS[net->kind[i]].domain(xn + net->z_off[i])) bad = 1;
        return bad;
    }
    PARALLEL_ANY(net, net->N, bad)
    for (long i = 0; i < net->N; i++) {
        const long lo = net->z_off[i], hi = agent_end(net, i);
        for (long k = lo; k < hi; k++) k_first[k] = k_last[k];
        if (agent_diverged(net, xn, i)) bad = 1;
    }
    return bad;
}

/* The t = 0 packets with every link delivering the current packet; they fill the whole ring
 * (the constant pre-history P(0) of docs/theory.md §10). */
int afsmc_flat_start(Net *net, const double *X, double *info) {
    deliver(net, 0, 0, 1);
    int code = evaluate(net, 0.0, X, net->k1, info, NULL);
    if (code != OK) return code;
    for (long step = 0; step < net->ring_len; step++)
        for (int stage = 0; stage < 4; stage++) record(net, step, stage);
    if (net->ml) model_start(net);
    return OK;
}

/* One RK4 step's stages (afsmc_rk4.h): what each link delivers at the stage, the evaluation, the ring
 * record, and at stage 0 what the step keeps (keep_step). */
typedef struct {
    Net *net;
    long step;
    double t;
    double *info, *t_out, *y_out, *x_out;
    long n_out, *progress;
} StepStages;

static int step_stage(void *context, int stage, double tau, const double *x, double *dx) {
    StepStages *c = (StepStages *)context;
    Net *net = c->net;
    int code;
    deliver(net, c->step, stage, 0);
    if (net->ml && (code = model_deliver(net, c->step, stage, c->t + tau)) != OK) return fail(c->info, code, c->t + tau, -1);
    if ((code = evaluate(net, c->t + tau, x, dx, c->info, NULL)) != OK) return code;
    record(net, c->step, stage);
    if (net->ml) model_finish(net, c->step, stage);
    if (stage == 0) keep_step(net, c->step, c->t, x, dx, c->t_out, c->y_out, c->n_out, c->x_out, c->progress);
    return OK;
}

/* Steps n0 .. n1 - 1 of RK4 from X (updated in place). A stored step (t, outputs, state, derivative) is
 * written at every step of store_steps, including the end of the last step when `final` is set, and the metric
 * signals at every step; progress[0] is the step reached, progress[1] the stored steps and progress[2] the
 * metric rows written, kept up to date so that the caller can stop between calls without losing finished work. */
int afsmc_flat_run(Net *net, double *restrict X, long n0, long n1, int final, double *t_out, double *y_out, long n_out,
                   double *x_out, long *progress, double *info) {
    const long S = net->n_state;
    const double h = net->h;
    StepStages stages = {net, 0, 0.0, info, t_out, y_out, x_out, n_out, progress};
    int code;
    afsmc_rk4_threads = net->N >= AFSMC_THREAD_MIN ? (int)net->threads : 1;
    for (long step = n0; step < n1; step++) {
        double t = (double)step * h;
        progress[0] = step;
        stages.step = step;
        stages.t = t;
        if ((code = afsmc_rk4_step(step_stage, &stages, S, h, X, net->k1, net->k2, net->k3, net->k4, net->xs)) != OK)
            return code;
        if (diverged(net, X)) {
            progress[0] = step + 1;
            return fail(info, BAD_STATE, t + h, -1);
        }
    }
    progress[0] = n1;
    if (final) {
        /* the packets at t_final need the stage-0 history of step n1 */
        double t = (double)n1 * h;
        deliver(net, n1, 0, 0);
        if (net->ml && (code = model_deliver(net, n1, 0, t)) != OK) return fail(info, code, t, -1);
        if ((code = evaluate(net, t, X, net->k1, info, NULL)) != OK) return code;
        if (net->ml) model_finish(net, n1, 0);
        keep_step(net, n1, t, X, net->k1, t_out, y_out, n_out, x_out, progress);
    }
    return OK;
}

/* ======================================================================================= adaptive
 * The same network with an embedded Runge-Kutta pair (Bogacki-Shampine 3(2) or Dormand-Prince 5(4),
 * FSAL, the tableau from engines/flat_adaptive.py) and error control, for simulate(method=...).
 *
 * The delay history is the accepted steps of the plant states of the agents whose past is needed,
 * each with its method's dense output: a link of delay T > 0 delivers at time t the packet of its
 * sender at tau = t - T, rebuilt from the sender's plant state interpolated at tau (docs/theory.md §10: cubic
 * Hermite for bs23, Dormand-Prince's quartic for dopri5); the packet's s part needs what the sender
 * received at tau, so its in-neighbours' plant states at tau - T_jk are interpolated too (s depends
 * on the x-parts only: two levels, never more). Up to t = 0 the packet is P(0) (the t = 0 packets of
 * the start), kept apart from the interpolant so that the kink at t = 0 is not smeared. Steps end on
 * the breakpoints (sums of delays, where the derivatives kink, and t_final) and never exceed the
 * shortest positive delay, so every time the history is asked for is already integrated. The
 * history keeps the steps back to the longest two-level delay, in a ring this file allocates and
 * grows (afsmc_adaptive_free releases it) within cap_limit entries, the memory the run may take:
 * beyond it the run stops with NO_MEMORY, which the caller reports with the sizes. It keeps no step
 * that starts at or after t_keep (t_final less the shortest tap delay): no tap ever asks for it.
 *
 * Both methods' continuous extensions are Hermite at the ends of a step (value and derivative of
 * the accepted points, flat_adaptive.py checks it), so a step is kept as its start point: the plant
 * state y and its derivative f there, and for the quartic of dopri5 its theta^4 coefficient c; the
 * end point is the next step's start (the newest one's is kept in `tail`). Between them
 * y(t + theta h) = y0 + theta (D + (1 - theta) (r3 + theta (r4 + (1 - theta) c))), D = y1 - y0,
 * r3 = h f0 - D, r4 = D - h f1 - r3 (Hairer, Norsett & Wanner's form; c = 0 for the cubic of bs23):
 * two or three values per state and step instead of the four or five of the power form.
 *
 * An x-tap is one (agent, delay D > 0): the agent's own terms at t - D. An f-tap is one (sender,
 * link delay T > 0): the whole packet at t - T, from its x-tap (sender, T) and the x-taps
 * (in-neighbour k, T + T_jk) of what the sender received. Each link of T > 0 delivers an f-tap. */

typedef struct {
    /* the method */
    long stages;
    const double *A, *B, *E, *C;  /* (stages, stages) row-major, (stages), (stages), (stages) */
    long deg;
    const double *P;  /* (stages, deg): the dense output y(t + theta h) = y + h sum_i k_i sum_j P[i][j] theta^(j+1) */
    double exponent, beta, rtol, atol, h_max, safety, fac_min, fac_max;  /* beta: the PI controller's memory */
    /* the history: plant states of the agents in hist_row, hist_nz values each, at offset hist_off in a point */
    long n_hist, hist_width;
    const long *hist_row, *hist_off, *hist_nz, *row_hist;  /* row_hist: the hist slot of an agent row, or -1 */
    double d_max;
    /* taps */
    long n_xtap, xw;
    const long *xtap_row;
    const double *xtap_delay;
    double *xtap_buf;  /* (n_xtap, xw): packet x-part (4n), x (4n), terms (2n + 3n^2), w, sh, z */
    long x_xpart, x_x, x_terms, x_w, x_sh, x_z;
    long n_ftap;
    const long *ftap_row, *ftap_xtap, *ftap_in_ptr, *ftap_in_xtap;
    const double *ftap_delay, *ftap_in_weight;
    double *ftap_buf;  /* (stages - 1, n_ftap, 5n + 4n + 4n): packet, R, e; a copy per stage of a one-pass step */
    long ftap_stride;  /* the values of one copy */
    long by_agent;     /* make a step agent by agent when every link is delayed (adaptive_stages); 0: stage by stage */
    const long *link_ftap;  /* per link: its f-tap, or -1 for T = 0 */
    double *p0;            /* (N, 5n): the t = 0 packets */
    /* breakpoints (ascending, the last one t_final) and sample times (ascending, the first 0) */
    long n_bp, bp_next, n_samples, sample_next;
    const double *bp, *t_samples;
    /* state of the integration */
    double t, h;
    int last_rejected;
    double err_old;  /* the last accepted step's error (PI control), 1e-4 at the start */
    double *K;   /* (stages, n_state) */
    double *xn;  /* (n_state) the step's new state */
    double *xq;  /* (n_state) a sample's interpolated state */
    double *dq;  /* (n_state) a sample's derivative (discarded) */
    long accepted, rejected, evaluations;
    /* the ring of accepted points (allocated here) */
    long cap, head, count;
    double *ht, *hh, *hd;  /* per entry: step start, step size, (deg - 1, hist_width) values: y, f[, c] */
    long cap_limit;  /* the most entries the ring may hold (the memory budget); 0: no limit */
    double *tail;    /* (2, hist_width): y and f at the end of the newest entry */
    double t_keep;   /* steps starting at or after it are not kept (no tap asks for them) */
    long cap_first;  /* the entries of the ring's first block */
    struct AdaptiveLinks *al;  /* the modelled links (NULL: every link is one constant delay); see below */
} Adaptive;

/* The modelled links of an adaptive run (docs/theory.md §10.9). Streaming varying links are f-taps like the
 * constant ones, whose times vary: an x-tap's time is tau = V2(V1(t)), V1 its first link's view (t - D1 for a
 * constant one, t - T(t) for a varying one) and V2 its second's (minus D2, or s - T(s)); an f-tap's is its link's
 * view V(t) (t - T or t - T(t)). With one constant delay per link every x-tap is t - (T + T_jk) and every f-tap
 * t - T, as without models. Packet links deliver the content they hold (ModelLinks), copied into pseudo f-taps after
 * the real ones, so that a step made agent by agent reads it at every stage's shift; the steps land on every send
 * and arrival (the links' next events) and on the jumps an arrival makes in the packets of the receiver's own
 * delayed links (`heap`: their preimages), and a step that lands on one starts from a new evaluation from the
 * right. A delayed link whose sender receives over a packet link rebuilds what the sender received at its send
 * time from that packet link's `log` of the x-parts it held (time, value), kept for the longest delay out of it. */
typedef struct AdaptiveLinks {
    const long *xtap_view1, *xtap_view2;  /* (n_xtap) the ModelLinks model of each view, -1: a constant one */
    const double *xtap_delay2;            /* (n_xtap) the constant D2 (0 for a one-level tap) */
    const long *ftap_view;                /* (n_ftap) */
    const long *ftap_in_log;              /* (entries of ftap_in_ptr) the log giving the x-part, -1: the x-tap */
    const long *link_pseudo;              /* (L) the pseudo f-tap of a packet link, -1 */
    const long *pkt_pseudo;               /* (ModelLinks count) the pseudo f-tap of each packet link, -1 */
    long n_pseudo;
    /* logs: of the ModelLinks packet links that feed a delayed link's sender */
    long n_logs;
    const long *log_link;                 /* (n_logs) the ModelLinks index it logs */
    const long *log_of;                   /* (ModelLinks count) its log, -1 */
    const long *log_ptr;                  /* (n_logs + 1) entries of each in log_time, log_value */
    double *log_time, *log_value;         /* (entries), (entries, 4n) */
    long *log_head, *log_count;           /* (n_logs) a ring of entries, oldest first */
    const double *log_window;             /* (n_logs) how far back it is read */
    const long *log_row;                  /* (n_logs) its sender's agent row (P(0) before its first entry) */
    /* the jumps: the delayed links out of each packet link's receiver, as (ModelLinks model or -1, constant T) */
    const long *jump_ptr, *jump_view;     /* (ModelLinks count + 1), (entries) */
    const double *jump_delay;
    double *heap;                         /* a min-heap of pending jump times */
    long heap_count, heap_cap;
    long right;                           /* the side of the evaluation under way (1: from the right) */
    long *changed;                        /* (ModelLinks count) whether each changed what it holds at links_at */
} AdaptiveLinks;

enum { STEP_UNDERFLOW = 4, NO_MEMORY = 5 };

void afsmc_adaptive_free(Adaptive *ad) {
    free(ad->ht);
    free(ad->hh);
    free(ad->hd);
    free(ad->tail);
    ad->ht = ad->hh = ad->hd = ad->tail = NULL;
    ad->cap = ad->count = ad->head = 0;
}

/* values per history entry, for the history's agents: y and f at the step's start, and for a quartic its c */
static long entry_width(const Adaptive *ad) { return (ad->deg - 1 + (ad->al ? 1 : 0)) * ad->hist_width; }

/* bytes held by the history ring and its tail */
long afsmc_adaptive_history_bytes(const Adaptive *ad) {
    return (ad->cap * (2 + entry_width(ad)) + (ad->tail ? 2 * ad->hist_width : 0)) * (long)sizeof(double);
}

static long ring_at(const Adaptive *ad, long i) { return (ad->head + i) % ad->cap; }

/* Grow the ring (by half, within cap_limit) in place: realloc moves a large block's pages without copying
 * them, so old and new are not held at once; the wrapped part of the ring is moved after the old end. */
static int ring_grow(Adaptive *ad) {
    const long W = entry_width(ad), old = ad->cap;
    long cap = old ? old + (old > 1 ? old / 2 : 1) : ad->cap_first;
    if (ad->cap_limit > 0 && cap > ad->cap_limit) cap = ad->cap_limit;
    if (cap <= ad->count) return NO_MEMORY;
    double *ht = realloc(ad->ht, sizeof(double) * cap);
    if (ht) ad->ht = ht;
    double *hh = realloc(ad->hh, sizeof(double) * cap);
    if (hh) ad->hh = hh;
    double *hd = realloc(ad->hd, sizeof(double) * (cap * W + 1));
    if (hd) ad->hd = hd;
    if (!ht || !hh || !hd) return NO_MEMORY;  /* what did move is kept: the old entries are all there */
    if (!ad->tail && !(ad->tail = malloc(sizeof(double) * (2 * ad->hist_width + 1)))) return NO_MEMORY;
    const long head = ad->head, first = old - head;  /* entries [head, old) come first, then [0, head) */
    if (head > 0) {
        if (cap - old >= head) {  /* [0, head) goes after the old end: the ring runs from head to old + head */
            memcpy(ad->ht + old, ad->ht, sizeof(double) * head);
            memcpy(ad->hh + old, ad->hh, sizeof(double) * head);
            memcpy(ad->hd + old * W, ad->hd, sizeof(double) * head * W);
        } else {  /* [head, old) goes to the new end */
            memmove(ad->ht + cap - first, ad->ht + head, sizeof(double) * first);
            memmove(ad->hh + cap - first, ad->hh + head, sizeof(double) * first);
            memmove(ad->hd + (cap - first) * W, ad->hd + head * W, sizeof(double) * first * W);
            ad->head = cap - first;
        }
    }
    ad->cap = cap;
    return OK;
}

/* The accepted step from t of size h, from X (state and derivative K[0]) to xn (derivative K[M - 1]): its start
 * point, and for a quartic the theta^4 coefficient of its dense output, c = h sum_i P[i][3] k_i. */
static int ring_push(Adaptive *ad, double t, double h, const double *X, const double *xn, const double *K,
                     const Net *net) {
    if (t >= ad->t_keep) return OK;
    const long W = entry_width(ad), S = net->n_state, M = ad->stages, D = ad->deg, H = ad->hist_width;
    int code;
    if (ad->count == ad->cap && (code = ring_grow(ad)) != OK) return code;
    long q = ring_at(ad, ad->count++);
    ad->ht[q] = t;
    ad->hh[q] = h;
    double *e = ad->hd + q * W, *tail = ad->tail;
    const double *last = K + (M - 1) * S;
    PARALLEL(net, ad->n_hist)
    for (long s = 0; s < ad->n_hist; s++) {
        const long off = net->z_off[ad->hist_row[s]], nz = ad->hist_nz[s], at = ad->hist_off[s];
        for (long k = 0; k < nz; k++) {
            e[at + k] = X[off + k];
            e[H + at + k] = K[off + k];
            tail[at + k] = xn[off + k];
            tail[H + at + k] = last[off + k];
            if (D == 4) {
                double acc = 0.0;
                for (long i = 0; i < M; i++) acc += ad->P[i * D + 3] * K[i * S + off + k];
                e[2 * H + at + k] = h * acc;
            }
            /* with modelled links the derivative at the step's end too: a step that ends on an arrival has the
             * derivative from the left there, the next step starts from the one from the right */
            if (ad->al) e[(D - 1) * H + at + k] = last[off + k];
        }
    }
    return OK;
}

/* Drop the entries that end before t - d_max: every query from time t on is after them. */
static void ring_trim(Adaptive *ad, double t) {
    while (ad->count >= 2 && ad->ht[ring_at(ad, 1)] <= t - ad->d_max) {
        ad->head = (ad->head + 1) % ad->cap;
        ad->count--;
    }
}

/* the plant state of hist slot `slot` at tau (0 < tau <= the end of the last step) into z */
static void history_state(const Adaptive *ad, long slot, double tau, double *z) {
    long lo = 0, hi = ad->count;  /* the last entry starting at or before tau */
    while (hi - lo > 1) {
        long mid = (lo + hi) / 2;
        if (ad->ht[ring_at(ad, mid)] <= tau) lo = mid; else hi = mid;
    }
    const long q = ring_at(ad, lo), off = ad->hist_off[slot], nz = ad->hist_nz[slot], H = ad->hist_width;
    const double h = ad->hh[q], theta = (tau - ad->ht[q]) / h, *e = ad->hd + q * entry_width(ad);
    const double *end = lo + 1 < ad->count ? ad->hd + ring_at(ad, lo + 1) * entry_width(ad) : ad->tail;
    const double *f1 = ad->al ? e + (ad->deg - 1) * H : end + H;  /* the derivative at the step's end */
    for (long k = 0; k < nz; k++) {
        const double y0 = e[off + k], d = end[off + k] - y0, r3 = h * e[H + off + k] - d;
        const double r4 = d - h * f1[off + k] - r3, c = ad->deg == 4 ? e[2 * H + off + k] : 0.0;
        z[k] = y0 + theta * (d + (1.0 - theta) * (r3 + theta * (r4 + (1.0 - theta) * c)));
    }
}

/* What the delayed links deliver at time t: the f-taps rebuilt from the history (point_links made every
 * link read its f-tap, or the current packet for T = 0), into the f-taps' copy that starts `shift` values on. */
/* the view of a link at time s: t - D for a constant one (v < 0), s - T(s) for the varying ModelLinks model v */
static inline double view_at(const Net *net, long v, double D, double s) {
    return v < 0 ? s - D : s - afsmc_link_delay(net->ml->model + v, s);
}

/* the time x-tap q reads at an evaluation at t */
static inline double xtap_time(const Net *net, const Adaptive *ad, long q, double t) {
    const AdaptiveLinks *al = ad->al;
    if (!al) return t - ad->xtap_delay[q];
    const double s = view_at(net, al->xtap_view1[q], ad->xtap_delay[q], t);
    return view_at(net, al->xtap_view2[q], al->xtap_delay2[q], s);
}

/* the x-part that packet link k (a ModelLinks index) held at time s (from the right or the left): its log's entry
 * then, or its sender's P(0) before the first */
static const double *log_at(const Net *net, const Adaptive *ad, long k, double s, int right) {
    const AdaptiveLinks *al = ad->al;
    const long g = al->log_of[k], base = al->log_ptr[g], cap = al->log_ptr[g + 1] - base, n = net->n;
    long lo = -1, hi = al->log_count[g];  /* the last entry that has happened at s */
    while (hi - lo > 1) {
        long mid = (lo + hi) / 2;
        if (afsmc_happened(al->log_time[base + (al->log_head[g] + mid) % cap], s, right)) lo = mid; else hi = mid;
    }
    if (lo < 0) return ad->p0 + al->log_row[g] * 5 * n;
    return al->log_value + (base + (al->log_head[g] + lo) % cap) * 4 * n;
}

static int deliver_history(Net *net, Adaptive *ad, double t, double *info, long shift) {
    const long n = net->n, size = 5 * n;
    const AdaptiveLinks *al = ad->al;
    unsigned char *flag = net->flag;
    long bad;
    PARALLEL(net, ad->n_xtap)
    for (long q = 0; q < ad->n_xtap; q++) {
        double tau = xtap_time(net, ad, q, t);
        long row = ad->xtap_row[q];
        double *b = ad->xtap_buf + q * ad->xw;
        flag[q] = 0;
        if (tau <= 0.0) {  /* P(0), which the packet at t = 0 equals */
            for (long k = 0; k < 4 * n; k++) b[ad->x_xpart + k] = ad->p0[row * size + k];
            continue;
        }
        const Kind *K = &KINDS[net->kind[row]];
        history_state(ad, ad->row_hist[row], tau, b + ad->x_z);
        K->own(b + ad->x_z, net->prm + net->prm_off[row], b + ad->x_x, b + ad->x_w, b + ad->x_terms, b + ad->x_sh);
        flag[q] = !all_finite(b + ad->x_x, 4 * n) || !all_finite(b + ad->x_w, K->m);
        for (long k = 0; k < 2 * n; k++) b[ad->x_xpart + k] = b[ad->x_x + k];
        for (long k = 0; k < 2 * n; k++) b[ad->x_xpart + 2 * n + k] = b[ad->x_terms + k];
    }
    if ((bad = first_flag(flag, ad->n_xtap)) >= 0) return fail(info, NONFINITE_SIGNALS, t, ad->xtap_row[bad]);
    PARALLEL(net, ad->n_ftap)
    for (long f = 0; f < ad->n_ftap; f++) {
        long row = ad->ftap_row[f];
        double *p = ad->ftap_buf + shift + f * (13 * n), *R = p + 5 * n, *e = p + 9 * n;
        flag[f] = 0;
        const double sigma = al ? view_at(net, al->ftap_view[f], ad->ftap_delay[f], t) : t - ad->ftap_delay[f];
        if (sigma <= 0.0) {
            for (long k = 0; k < size; k++) p[k] = ad->p0[row * size + k];
            continue;
        }
        const double *own = ad->xtap_buf + ad->ftap_xtap[f] * ad->xw;
        for (long k = 0; k < 4 * n; k++) p[k] = own[ad->x_xpart + k];
        for (long k = 0; k < 4 * n; k++) R[k] = 0.0;
        for (long q = ad->ftap_in_ptr[f]; q < ad->ftap_in_ptr[f + 1]; q++) {
            const double *x = al && al->ftap_in_log[q] >= 0 ? log_at(net, ad, al->ftap_in_log[q], sigma, (int)al->right)
                                                             : ad->xtap_buf + ad->ftap_in_xtap[q] * ad->xw + ad->x_xpart;
            double a = ad->ftap_in_weight[q];
            for (long k = 0; k < 4 * n; k++) R[k] += a * x[k];
        }
        flag[f] = !all_finite(R, 4 * n);
        if (flag[f]) continue;
        const Kind *K = &KINDS[net->kind[row]];
        const double *g = net->prm + net->prm_off[row] + 2 * K->np;
        K->slide(own + ad->x_x, own + ad->x_terms, R, g, p + 4 * n, e);
    }
    if ((bad = first_flag(flag, ad->n_ftap)) >= 0) return fail(info, NONFINITE_SIGNALS, t, ad->ftap_row[bad]);
    return OK;
}

/* Where each link reads its packet from after the start, for the whole run: its f-tap, or for T = 0 the
 * sender's current packet (deliver_history refills both buffers at every evaluation). */
static void point_links(Net *net, const Adaptive *ad) {
    int now_packets = 0;
    PARALLEL_ANY(net, net->L, now_packets)
    for (long l = 0; l < net->L; l++) {
        long f = ad->link_ftap[l];
        if (ad->al && ad->al->link_pseudo[l] >= 0) f = ad->al->link_pseudo[l];  /* a packet link: what it holds */
        if (f < 0) now_packets = 1;
        net->dl[l] = f < 0 ? net->work + net->link_sender[l] * net->ws + net->w_packet
                           : ad->ftap_buf + f * (13 * net->n);
    }
    net->delayed_only = !now_packets;
}

static int evaluate_at(Net *net, Adaptive *ad, double t, const double *X, double *xdot, double *info,
                       const Stage *st) {
    ad->evaluations++;
    /* from the left only at a step's last stages (c = 1, its end): not at its first stage, nor at a sample */
    if (ad->al) ad->al->right = !st || st->deg > 0 || st->terms == 0 || ad->C[st->terms] < 1.0;
    int code = deliver_history(net, ad, t, info, 0);
    return code != OK ? code : evaluate(net, t, X, xdot, info, st);
}

/* The stages 2 .. M of a step from (t, X) of size h into K (the last one's state into xn, its error ratios into
 * net->agent_err), one stage after the other; the evaluations are counted, the first failure is returned. */
static int stages_in_turn(Net *net, Adaptive *ad, const double *tj, double h, const double *X, double *xn,
                          double *K, double *info) {
    const long S = net->n_state, M = ad->stages;
    Stage st = {.S = S, .h = h, .x0 = X, .K = K, .e = ad->E, .atol = ad->atol, .rtol = ad->rtol};
    int failed = OK;
    for (long j = 1; j < M && failed == OK; j++) {
        st.terms = j;
        st.a = ad->A + j * M;
        st.X = j == M - 1 ? xn : ad->xq;
        if (j == M - 1) st.n_err = M, st.err = net->agent_err, st.kept = 1;  /* xn: the step's new state */
        failed = evaluate_at(net, ad, tj[j], st.X, K + j * S, info, &st);
    }
    return failed;
}

/* The largest of each lane's `width` ratios (ratio[k AFSMC_LANES + l]) into largest[l] and its state index
 * (first + l width + k, as a double) into at[l]: stage_error's search, the first of equals, or the first NaN (after
 * which nothing is larger, nor taken as a first NaN); 0 and -1 when no ratio is above 0. With AVX-512, in all the
 * lanes at once in four chains (the ratios k = 4i + c in chain c, the rest in chain 0), each searched in index
 * order, then joined by the same rule (a NaN before any number, the earlier of equals): the same result as one
 * search, without one long chain of dependent compares. */
static inline void lanes_largest(const double *restrict ratio, long width, long first, double *largest, double *at) {
#if defined(__AVX512F__) && AFSMC_LANES == 8
    const __m512d base = _mm512_set_pd(first + 7 * width, first + 6 * width, first + 5 * width, first + 4 * width,
                                       first + 3 * width, first + 2 * width, first + width, first); /* exact */
    __m512d big[4], where[4];
    for (int c = 0; c < 4; c++) big[c] = _mm512_setzero_pd(), where[c] = _mm512_set1_pd(-1.0);
#define AFSMC_SEARCH(c, k)                                                                                   \
    do {                                                                                                     \
        const __m512d r = _mm512_loadu_pd(ratio + (k) * AFSMC_LANES);                                        \
        const __mmask8 first_nan = _mm512_cmp_pd_mask(r, r, _CMP_UNORD_Q)                                    \
                                   & _mm512_cmp_pd_mask(big[c], big[c], _CMP_ORD_Q);                         \
        const __mmask8 take = _mm512_cmp_pd_mask(r, big[c], _CMP_GT_OQ) | first_nan;                         \
        big[c] = _mm512_mask_mov_pd(big[c], take, r);                                                        \
        where[c] = _mm512_mask_mov_pd(where[c], take, _mm512_add_pd(base, _mm512_set1_pd((double)(k))));    \
    } while (0)
    long k = 0;
    for (; k + 4 <= width; k += 4) {
        AFSMC_SEARCH(0, k);
        AFSMC_SEARCH(1, k + 1);
        AFSMC_SEARCH(2, k + 2);
        AFSMC_SEARCH(3, k + 3);
    }
    for (; k < width; k++) AFSMC_SEARCH(0, k);
#undef AFSMC_SEARCH
    for (int c = 1; c < 4; c++) {
        const __mmask8 nan0 = _mm512_cmp_pd_mask(big[0], big[0], _CMP_UNORD_Q);
        const __mmask8 nanc = _mm512_cmp_pd_mask(big[c], big[c], _CMP_UNORD_Q);
        const __mmask8 earlier = _mm512_cmp_pd_mask(where[c], where[0], _CMP_LT_OQ);
        const __mmask8 larger = _mm512_cmp_pd_mask(big[c], big[0], _CMP_GT_OQ)
                                | (_mm512_cmp_pd_mask(big[c], big[0], _CMP_EQ_OQ) & earlier);
        const __mmask8 take = (nanc & (~nan0 | earlier)) | (~nan0 & ~nanc & larger);
        big[0] = _mm512_mask_mov_pd(big[0], take, big[c]);
        where[0] = _mm512_mask_mov_pd(where[0], take, where[c]);
    }
    _mm512_storeu_pd(largest, big[0]), _mm512_storeu_pd(at, where[0]);
#else
    for (long l = 0; l < AFSMC_LANES; l++) largest[l] = 0.0, at[l] = -1.0;
    for (long k = 0; k < width; k++)
        for (long l = 0; l < AFSMC_LANES; l++) {
            const double r = ratio[k * AFSMC_LANES + l];
            const int take = (r > largest[l]) | ((r != r) & (largest[l] == largest[l]));
            largest[l] = take ? r : largest[l];
            at[l] = take ? (double)(first + l * width + k) : at[l];
        }
#endif
}

/* The stages 2 .. M of a step for the agents of a tiled block (block_tiled), in the block's own copies of its start
 * state and stages, lane by lane (structures of arrays, in the cache for the whole step): each stage state
 * x0 + sum_i (h a_i) K_i and the error ratio by stage_state's and stage_error's own sums and ratios (terms_sum,
 * error_ratios: the same bits), the stages and the new state written to K and xn at the end, the agents' work rows
 * at the last stage. 1 when a lane's checks fail (then nothing is written but the error's work rows). */
static int block_step(Net *net, const Adaptive *ad, long block, double h, const double *X, double *xn, double *Kv,
                      int every_stage) {
    const long n = net->n, L = AFSMC_LANES, S = net->n_state, M = ad->stages, q0 = net->blk_ptr[block];
    const long first = net->order[q0], lo = net->z_off[first];
    const Kind *K = &KINDS[net->kind[first]];
    const BlockLayout b = block_layout(K, n);
    const long nz = K->nz, width = nz + K->nc, WL = width * L;
    AFSMC_ROWS double x0[WL], stages[M * WL], in[b.in_size * L], out[b.out_size * L], ratio[WL];
    unsigned char flag[AFSMC_LANES];
    const double *from[AFSMC_LANES];
    double *to[AFSMC_LANES];
    for (long l = 0; l < L; l++) from[l] = X + lo + l * width;
    lane_in(from, width, x0);
    for (long l = 0; l < L; l++) from[l] = Kv + lo + l * width;
    lane_in(from, width, stages); /* stage 1: the last of the step before (FSAL) */
    const double *terms[M];
    double c[M];
    for (long j = 1; j < M; j++) {
        /* the stage state x0 + sum_i (h a_i) K_i: in's first rows (b.z = 0, b.th = nz) */
        terms_sum(x0, terms, c, nonzero_terms(h, ad->A + j * M, j, stages, WL, terms, c), WL, in);
        if (block_run(net, block, K, b, in, out, (j - 1) * ad->ftap_stride, flag)) {
            block_rows(net, block, K, b, in, out, NULL, flag);
            return 1;
        }
        double *restrict Kj = stages + j * WL;
        for (long k = 0; k < nz; k++)
            for (long l = 0; l < L; l++) Kj[k * L + l] = out[(b.zdot + k) * L + l];
        for (long k = 0; k < K->nc; k++)
            for (long l = 0; l < L; l++) Kj[(nz + k) * L + l] = out[(b.dth + k) * L + l];
    }
    double *rows[AFSMC_LANES]; /* the last stage is the step's new state: its work is kept (the summary's) */
    for (long l = 0; l < L; l++) rows[l] = net->work + net->order[q0 + l] * net->ws;
    block_rows(net, block, K, b, in, out, rows, flag);
    /* the error estimate sum_i (h e_i) K_i, then its ratio to the tolerance */
    terms_sum(NULL, terms, c, nonzero_terms(h, ad->E, M, stages, WL, terms, c), WL, ratio);
    error_ratios(ad->atol, ad->rtol, x0, in, WL, ratio);
    double largest[AFSMC_LANES], at[AFSMC_LANES];
    lanes_largest(ratio, width, lo, largest, at);
    for (long l = 0; l < L; l++) {
        const long i = net->order[q0 + l];
        net->agent_err[i] = largest[l];
        net->agent_err[net->N + i] = at[l];
    }
    for (long l = 0; l < L; l++) to[l] = xn + lo + l * width;
    lane_out(in, width, to);
    for (long j = every_stage ? 1 : M - 1; j < M; j++) { /* the inner stages only when something reads them */
        for (long l = 0; l < L; l++) to[l] = Kv + j * S + lo + l * width;
        lane_out(stages + j * WL, width, to);
    }
    return 0;
}

/* The stages 2 .. M of a step, as stages_in_turn makes them, but agent after agent when every link is delayed: a
 * stage at t + c h <= t + h reads the history at t + c h - T <= t (h never exceeds the shortest delay), so no agent
 * reads another's stages of the step, and each agent makes all of its stages while its stage vectors are in the
 * cache (stage by stage, at 10^5 agents, every stage reads the earlier stages of every agent from memory again,
 * which bounds what a second thread adds). The f-taps of every stage are delivered first, each stage into its own
 * copy. Every value is made by the same operations in the same order, so the results are those of stages_in_turn;
 * a step in which a tap or an agent fails is made again by stages_in_turn, which reports the failure and counts
 * the evaluations as it always has (failed steps are rejected and rare: their cost does not matter). */
static int adaptive_stages(Net *net, Adaptive *ad, double t, double h, int lands, double bp, const double *X,
                           double *xn, double *K, double *info) {
    const long S = net->n_state, M = ad->stages, N = net->N;
    double tj[M];
    for (long j = 1; j < M; j++) tj[j] = lands && j == M - 1 ? bp : t + ad->C[j] * h;
    if (!net->delayed_only || !ad->by_agent) return stages_in_turn(net, ad, tj, h, X, xn, K, info);
    for (long j = 1; j < M; j++) {
        if (ad->al) ad->al->right = ad->C[j] < 1.0;
        if (deliver_history(net, ad, tj[j], info, (j - 1) * ad->ftap_stride) != OK)
            return stages_in_turn(net, ad, tj, h, X, xn, K, info);
    }
    /* After the step its inner stages (2 .. M - 1) are read by the dense output of a sample in it, with modelled
     * links, and by a quartic history (dopri5's theta^4 coefficient) of the agents it keeps: a tiled block writes
     * them then only, and its last stage always (the next step's first, FSAL). */
    const double t_end = lands ? bp : t + h, slack = 1e-9 * (t_end > 1.0 ? t_end : 1.0); /* wider than the run's */
    const int inner_stages_read = ad->al || (ad->sample_next < ad->n_samples
                                             && ad->t_samples[ad->sample_next] <= t_end + slack);
    const int quartic_history = ad->deg == 4;
    int any = 0;
    PARALLEL_BLOCKS_ANY(net, N, any)
    for (long bk = 0; bk < net->n_blocks; bk++) {
        const long q0 = net->blk_ptr[bk], count = net->blk_ptr[bk + 1] - q0, first = net->order[q0];
        const long width = agent_end(net, first) - net->z_off[first];
        if (block_tiled(net, bk, width)) {
            int every_stage = inner_stages_read;
            for (long l = 0; l < count && !every_stage; l++)
                every_stage = quartic_history && ad->row_hist[net->order[q0 + l]] >= 0;
            if (block_step(net, ad, bk, h, X, xn, K, every_stage)) any = 1;
            continue;
        }
        double states[AFSMC_LANES * width];
        unsigned char flags[AFSMC_LANES];
        for (long j = 1; j < M; j++) {
            const int last = j == M - 1; /* the step's new state, kept (xn), with the agents' work (the summary's) */
            Stage st = {.S = S, .terms = j, .a = ad->A + j * M, .h = h, .x0 = X, .K = K, .e = ad->E,
                        .atol = ad->atol, .rtol = ad->rtol, .X = xn}; /* X: the error ratio's new state */
            if (last) st.n_err = M, st.err = net->agent_err;
            const double *z[AFSMC_LANES], *c[AFSMC_LANES];
            double *rows[AFSMC_LANES];
            for (long l = 0; l < count; l++) {
                const long i = net->order[q0 + l], lo = net->z_off[i];
                double *target = last ? xn + lo : states + l * width;
                stage_state(&st, lo, agent_end(net, i), target);
                z[l] = target, c[l] = target + (net->c_off[i] - lo);
                rows[l] = last ? net->work + i * net->ws : NULL;
            }
            block_evaluate(net, bk, z, c, K + j * S, rows, &st, (j - 1) * ad->ftap_stride, flags);
            int bad = 0;
            for (long l = 0; l < count; l++) bad |= flags[l];
            if (bad) {
                any = 1;
                break;
            }
        }
    }
    if (any) return stages_in_turn(net, ad, tj, h, X, xn, K, info);
    ad->evaluations += M - 1;
    return OK;
}

/* ---------------------------------------------------------------- the modelled links of an adaptive run */
static void heap_push(AdaptiveLinks *al, double v) {
    if (al->heap_count == al->heap_cap) return;  /* full (sized by the delays): the error control meets the jump */
    long i = al->heap_count++;
    while (i > 0 && al->heap[(i - 1) / 2] > v) {
        al->heap[i] = al->heap[(i - 1) / 2];
        i = (i - 1) / 2;
    }
    al->heap[i] = v;
}

static double heap_pop(AdaptiveLinks *al) {
    const double top = al->heap[0], last = al->heap[--al->heap_count];
    long i = 0;
    for (;;) {
        long c = 2 * i + 1;
        if (c >= al->heap_count) break;
        if (c + 1 < al->heap_count && al->heap[c + 1] < al->heap[c]) c++;
        if (al->heap[c] >= last) break;
        al->heap[i] = al->heap[c];
        i = c;
    }
    if (al->heap_count) al->heap[i] = last;
    return top;
}

/* The next time after t (+ eps) a step must land on for the modelled links: a send, an arrival or a jump */
static double links_next_event(const Net *net, const Adaptive *ad) {
    const ModelLinks *ml = net->ml;
    const AdaptiveLinks *al = ad->al;
    double next = al->heap_count ? al->heap[0] : INFINITY;
    for (long k = 0; k < ml->count; k++) {
        if (ml->row[k] >= 0) continue;
        const double e = afsmc_link_next_event(ml->model + k, ml->sched + k);
        if (e < next) next = e;
    }
    return next;
}

/* packet link k's content (held, or its sender's packet of this evaluation while `current`) into its pseudo f-tap,
 * in every stage's copy */
static void pseudo_fill(Net *net, Adaptive *ad, long k) {
    const ModelLinks *ml = net->ml;
    const long f = ad->al->pkt_pseudo[k], l = ml->link[k], width = ml->width;
    const double *from = ml->current[k] ? net->work + net->link_sender[l] * net->ws + net->w_packet
                                        : ml->held + k * width;
    for (long c = 0; c < ad->stages - 1; c++) {
        double *p = ad->ftap_buf + c * ad->ftap_stride + f * 13 * net->n;
        for (long q = 0; q < width; q++) p[q] = from[q];
    }
}

/* At an accepted time t (X its state, K its first stage): the modelled links' sends and arrivals that have happened
 * from the right, and the jumps there; when any, the evaluation at t from the right (the next step's first stage),
 * whose packets are those sent at t. Arrivals make the jumps of the receiver's delayed links and enter the logs. */
static int links_at(Net *net, Adaptive *ad, double t, const double *X, double *info) {
    ModelLinks *ml = net->ml;
    AdaptiveLinks *al = ad->al;
    const long n = net->n;
    const double eps = 1e-12 * (t > 1.0 ? t : 1.0);
    int again = 0, current = 0;
    while (al->heap_count && al->heap[0] <= t + eps) {
        heap_pop(al);
        again = 1;  /* a jump of a delayed link's packet */
    }
    long *changed_at = al->changed;  /* which packet links changed what they hold at t */
    for (long k = 0; k < ml->count; k++) {
        changed_at[k] = 0;
        if (ml->row[k] >= 0) continue;
        const int changed = packet_advance(ml, k, t, 1, 1);
        if (changed < 0) return fail(info, LINK_OFF_GRID, t, -1);
        changed_at[k] = changed;
        if (changed || ml->pending_n[k]) again = 1;
        if (ml->current[k]) current = 1, net->dl[ml->link[k]] = net->work + net->link_sender[ml->link[k]] * net->ws
                                                                           + net->w_packet;
        if (!changed) continue;
        if (!ml->current[k]) pseudo_fill(net, ad, k);
        for (long q = al->jump_ptr[k]; q < al->jump_ptr[k + 1]; q++) {  /* the receiver's delayed links jump later */
            const long v = al->jump_view[q];
            heap_push(al, v < 0 ? t + al->jump_delay[q] : afsmc_link_preimage(ml->model + v, t));
        }
    }
    if (!again) return OK;
    if (current) net->delayed_only = 0;
    al->right = 1;
    ad->evaluations++;
    int code = deliver_history(net, ad, t, info, 0);
    if (code == OK) code = evaluate(net, t, X, ad->K, info, NULL);
    if (code != OK) return code;
    /* the contents of the packets sent at t, and of one that arrived the instant it was sent (stage 1: no
     * fixed-step history) */
    model_finish(net, 0, 1);
    for (long k = 0; k < ml->count; k++)
        if (changed_at[k] && al->log_of[k] >= 0) {
            const long g = al->log_of[k], base = al->log_ptr[g], cap = al->log_ptr[g + 1] - base;
            while (al->log_count[g] >= 2 && al->log_time[base + (al->log_head[g] + 1) % cap] <= t - al->log_window[g])
                al->log_head[g] = (al->log_head[g] + 1) % cap, al->log_count[g]--;  /* older than any reader asks */
            if (al->log_count[g] == cap) al->log_head[g] = (al->log_head[g] + 1) % cap, al->log_count[g]--;
            const long e = base + (al->log_head[g] + al->log_count[g]) % cap;
            al->log_time[e] = t;
            for (long q = 0; q < 4 * n; q++) al->log_value[e * 4 * n + q] = ml->held[k * ml->width + q];
            al->log_count[g]++;
        }
    for (long k = 0; k < ml->count; k++)
        if (ml->row[k] < 0) pseudo_fill(net, ad, k);
    point_links(net, ad);
    return OK;
}

static void write_sample(const Net *net, Adaptive *ad, double t, const double *X, double *t_out, double *y_out,
                         long n_out, double *x_out, long *progress) {
    long r = progress[1];
    t_out[r] = t;
    store(net, X, y_out + r * n_out, x_out + r * net->n_rec_state);
    progress[1] = r + 1;
    ad->sample_next++;
}

/* The t = 0 evaluation (every link delivering the current packet): P(0), the first history point,
 * the first sample and the first stage of the first step. */
int afsmc_adaptive_start(Net *net, Adaptive *ad, const double *X, double *t_out, double *y_out, long n_out,
                         double *x_out, long *progress, double *info) {
    const long size = 5 * net->n;
    deliver(net, 0, 0, 1);
    ad->evaluations++;
    int code = evaluate(net, 0.0, X, ad->K, info, NULL);
    if (code != OK) return code;
    PARALLEL(net, net->N)
    for (long i = 0; i < net->N; i++)
        for (long k = 0; k < size; k++) ad->p0[i * size + k] = net->work[i * net->ws + net->w_packet + k];
    ad->t = 0.0;
    if (ad->al) {  /* P(0) is what every modelled link holds first; then the sends and arrivals at 0 */
        model_start(net);
        for (long k = 0; k < net->ml->count; k++)
            if (net->ml->row[k] < 0) pseudo_fill(net, ad, k);
        point_links(net, ad);
        if ((code = links_at(net, ad, 0.0, X, info)) != OK) return code;
    }
    store_fine(net, 0.0, progress);
    write_sample(net, ad, 0.0, X, t_out, y_out, n_out, x_out, progress);
    point_links(net, ad);
    return OK;
}

/* The steps of afsmc_adaptive_run from the state *state (the new state into *next): an accepted step swaps the two
 * buffers (no copy), so *state is the run's state whenever this returns. */
static int adaptive_steps(Net *net, Adaptive *ad, double **state, double **next, double t_stop, double *t_out,
                          double *y_out, long n_out, double *x_out, long *progress, double *info) {
    const long S = net->n_state, M = ad->stages;
    const double t_final = ad->bp[ad->n_bp - 1];
    double *restrict K = ad->K, *X = *state, *xn = *next;
    const int tiles = states_tile(net); /* the layout of the run: once per call, not per step */
    int code;
    while (ad->t < t_stop && ad->t < t_final && (net->f_out == 0 || progress[2] < net->f_cap)) {
        const double t = ad->t, eps = 1e-12 * (t > 1.0 ? t : 1.0), h_min = 1e-10 * (t > 1.0 ? t : 1.0);
        while (ad->bp_next < ad->n_bp && ad->bp[ad->bp_next] <= t + eps) ad->bp_next++;
        if (ad->bp_next >= ad->n_bp) break;  /* t_final reached (a step lands on it exactly) */
        double h = ad->h < ad->h_max ? ad->h : ad->h_max;
        double bp = ad->bp[ad->bp_next];
        int fixed_bp = 1;  /* bp is the static breakpoint (not a modelled link's event) */
        if (ad->al) {
            const double e = links_next_event(net, ad);
            if (e < bp) bp = e, fixed_bp = 0;
        }
        const double to_bp = bp - t;
        if (h >= to_bp - eps) h = to_bp;
        else if (h > 0.5 * to_bp) h = 0.5 * to_bp;  /* no sliver before a breakpoint */
        const int lands = h == to_bp;  /* then the step ends on bp itself, not on t + (bp - t) */
        /* the stages 2 .. M (stage 1 is the last accepted one's last stage: FSAL) */
        int failed = adaptive_stages(net, ad, t, h, lands, bp, X, xn, K, info);
        double err = 0.0;
        long worst = 0;
        if (failed == OK) {
            const long N = net->N;
            for (long i = 0; i < N; i++) {  /* the largest ratio in state order, first of equals; the first NaN rejects */
                double r = net->agent_err[i];
                if (r != r) {
                    err = r, worst = (long)net->agent_err[N + i];
                    break;
                }
                if (r > err) err = r, worst = (long)net->agent_err[N + i];
            }
        }
        if (failed != OK || !(err <= 1.0)) {
            ad->rejected++;
            ad->last_rejected = 1;
            if (h <= h_min) {
                if (failed != OK) return failed;
                info[3] = (double)worst;  /* the state with the largest error */
                return fail(info, STEP_UNDERFLOW, t, -1);
            }
            double fac = failed != OK || !isfinite(err) ? 0.25 : ad->safety * pow(err, -ad->exponent);
            ad->h = h * (fac < ad->fac_min ? ad->fac_min : fac);
            continue;
        }
        /* accepted */
        const double t_new = lands ? bp : t + h;
        if (lands && fixed_bp) ad->bp_next++;
        if ((code = ring_push(ad, t, t_new - t, X, xn, K, net)) != OK) return code;
        store_fine(net, t_new, progress);  /* the last stage's evaluation is at (t_new, xn): the pairs are FSAL */
        /* the samples in (t, t_new]: the dense output of the step (xn at its end), formed agent by agent in the
         * evaluation there (kept: the sample stores the state) */
        /* (with modelled links the samples at t_new come after its sends and arrivals, from the right) */
        while (ad->sample_next < ad->n_samples && ad->t_samples[ad->sample_next] <= t_new + eps
               && (!ad->al || ad->t_samples[ad->sample_next] < t_new - eps)) {
            double ts = ad->t_samples[ad->sample_next];
            Stage at = {.S = S, .kept = 1, .P = ad->P, .span = t_new - t, .theta = (ts - t) / (t_new - t), .h = h,
                        .x0 = X, .K = K, .X = ad->xq, .atol = ad->atol, .rtol = ad->rtol};
            if (ts >= t_new - eps) at.x0 = xn;  /* no terms: xn itself */
            else at.terms = M, at.deg = ad->deg;
            if ((code = evaluate_at(net, ad, ts, ad->xq, ad->dq, info, &at)) != OK) return code;
            write_sample(net, ad, ts, ad->xq, t_out, y_out, n_out, x_out, progress);
        }
        ring_trim(ad, t_new);  /* after the samples, which look back from times before t_new */
        const int bad = accept_state(net, tiles, xn, K, K + (M - 1) * S);
        double *swap = X; /* xn is the state now, and X's buffer the next step's */
        X = xn, xn = swap;
        *state = X, *next = xn;
        if (ad->al && !bad) {
            if ((code = links_at(net, ad, t_new, X, info)) != OK) return code;
            while (ad->sample_next < ad->n_samples && ad->t_samples[ad->sample_next] <= t_new + eps) {
                Stage at = {.S = S, .kept = 1, .x0 = X, .X = ad->xq, .atol = ad->atol, .rtol = ad->rtol};
                if ((code = evaluate_at(net, ad, ad->t_samples[ad->sample_next], ad->xq, ad->dq, info, &at)) != OK)
                    return code;
                write_sample(net, ad, ad->t_samples[ad->sample_next], ad->xq, t_out, y_out, n_out, x_out, progress);
            }
        }
        ad->t = t_new;
        ad->accepted++;
        /* PI step control (Gustafsson; Hairer & Wanner's DOPRI5): err^-(exponent - 0.75 beta) err_old^beta */
        double fac = err == 0.0 ? ad->fac_max
                                : ad->safety * pow(err, -(ad->exponent - 0.75 * ad->beta)) * pow(ad->err_old, ad->beta);
        ad->err_old = err > 1e-4 ? err : 1e-4;
        if (fac > ad->fac_max) fac = ad->fac_max;
        if (ad->last_rejected && fac > 1.0) fac = 1.0;
        if (fac < ad->fac_min) fac = ad->fac_min;
        if (!lands || fac * h > ad->h) ad->h = h * fac;  /* a step cut short by a breakpoint keeps the proposal */
        ad->last_rejected = 0;
        progress[0] = ad->accepted;
        if (bad) return fail(info, BAD_STATE, t_new, -1);
    }
    return OK;
}

/* Accepted steps from ad->t until t >= t_stop or the last breakpoint (t_final), X updated in place;
 * the samples passed on the way are written (progress[1] counts them), and the metric signals at every accepted
 * step (progress[2]; the call returns early when their rows are full, for the caller to make room). Where a run
 * stops does not change its steps: t_stop only says when to return. The state is in X when this returns, also after
 * a failure (the state at which it happened); a step that collapsed (STEP_UNDERFLOW) leaves its trial state in
 * ad->xn, where the caller reads it (after an accepted last step ad->xn holds the state before it, which nothing
 * reads). */
int afsmc_adaptive_run(Net *net, Adaptive *ad, double *restrict X, double t_stop, double *t_out, double *y_out,
                       long n_out, double *x_out, long *progress, double *info) {
    double *state = X, *next = ad->xn; /* swapped by the accepted steps */
    const int code = adaptive_steps(net, ad, &state, &next, t_stop, t_out, y_out, n_out, x_out, progress, info);
    if (state != X) /* the state is in ad->xn's buffer and the last new state in X's: their values swapped back */
        for (long k = 0; k < net->n_state; k++) {
            const double v = X[k];
            X[k] = state[k], state[k] = v;
        }
    return code;
}
