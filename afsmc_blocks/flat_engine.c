/* The network loop of afsmc_blocks' compiled flat engine (afsmc_blocks/flat_compiled.py).
 *
 * This file is fixed; afsmc_blocks/flat_compiled.py generates, from the symbolic definitions, the part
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
 * The semantics are those of simulate_flat with numpy (afsmc_blocks/flat.py): classical RK4 on a
 * step h that divides every delay; a link of delay T = m h delivers at stage j of step n the
 * packet its sender had at stage j of step n - m, and P(0) before t = 0 (SPEC §10); a T = 0 link
 * delivers the current packet. Packets are exchanged in two phases (x-parts, then s), so T = 0
 * links close no algebraic loop on any graph. Errors are found in the order numpy finds them:
 * agents in the order of the numpy engine's groups, and within an evaluation the checks of
 * own_terms, sliding and control in turn.
 */

#include <math.h>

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
    long m, nc, np;  /* measured signals, controller states, plant parameters */
} Kind;

AFSMC_KINDS

/* The network, laid out by flat_compiled.py (ctypes structure _Net there, field by field). */
typedef struct {
    long N, L, n, n_state, n_senders, ring_len, stride, ws;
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
} Net;

enum { OK = 0, NONFINITE_SIGNALS = 1, SINGULAR_PHI = 2, BAD_STATE = 3 };

/* info[0] code, info[1] time, info[2] agent row, info[3] det Phi, info[4 ...] the agent's x (4n) */
static int fail(double *info, int code, double t, long row) {
    info[0] = code;
    info[1] = t;
    info[2] = (double)row;
    return code;
}

static int all_finite(const double *v, long count) {
    for (long k = 0; k < count; k++)
        if (!isfinite(v[k])) return 0;
    return 1;
}

/* What every link delivers in this evaluation: the current packet of its sender (T = 0, or every
 * link at the start), else the ring's packet of m steps earlier at the same stage. */
static void deliver(Net *net, long step, int stage, int current) {
    const long size = 5 * net->n, now = step % net->ring_len;
    for (long l = 0; l < net->L; l++) {
        long m = net->link_steps[l];
        if (current || m == 0) {
            net->dl[l] = net->work + net->link_sender[l] * net->ws + net->w_packet;
        } else {
            long slot = now - m < 0 ? now - m + net->ring_len : now - m;
            net->dl[l] = net->ring + ((slot * 4 + stage) * net->n_senders + net->link_slot[l]) * size;
        }
    }
}

/* sum_j a_ij delivered_j[first .. first + count) for receiver row i */
static void receive(const Net *net, long i, long first, long count, double *restrict out) {
    for (long k = 0; k < count; k++) out[k] = 0.0;
    for (long q = net->in_ptr[i]; q < net->in_ptr[i + 1]; q++) {
        long l = net->in_link[q];
        const double *restrict p = net->dl[l] + first;
        double a = net->link_weight[l];
        for (long k = 0; k < count; k++) out[k] += a * p[k];
    }
}

static int evaluate(Net *net, long step, int stage, double t, const double *X, double *xdot, int current,
                    double *info) {
    const long n = net->n;
    deliver(net, step, stage, current);
    /* own terms: x, w, f1, Jf, Phi; the x-parts of every packet */
    for (long q = 0; q < net->N; q++) {
        long i = net->order[q];
        const Kind *K = &KINDS[net->kind[i]];
        double *a = net->work + i * net->ws;
        const double *pm = net->prm + net->prm_off[i];
        K->own(X + net->z_off[i], pm, a + net->w_x, a + net->w_w, a + net->w_terms, a + net->w_sh);
        if (!all_finite(a + net->w_x, 4 * n) || !all_finite(a + net->w_w, K->m))
            return fail(info, NONFINITE_SIGNALS, t, i);
        double *packet = a + net->w_packet;
        for (long k = 0; k < 2 * n; k++) packet[k] = a[net->w_x + k];
        for (long k = 0; k < 2 * n; k++) packet[2 * n + k] = a[net->w_terms + k];
    }
    /* received x-parts, then s */
    for (long q = 0; q < net->N; q++) {
        long i = net->order[q];
        double *a = net->work + i * net->ws;
        receive(net, i, 0, 4 * n, a + net->w_R);
        if (!all_finite(a + net->w_R, 4 * n)) return fail(info, NONFINITE_SIGNALS, t, i);
        const Kind *K = &KINDS[net->kind[i]];
        const double *g = net->prm + net->prm_off[i] + 2 * K->np;
        K->slide(a + net->w_x, a + net->w_terms, a + net->w_R, g, a + net->w_packet + 4 * n, a + net->w_e);
    }
    /* received s, then the control and the derivatives, group by group */
    for (long q = 0; q < net->N; q++) {
        long i = net->order[q];
        receive(net, i, 4 * n, n, net->work + i * net->ws + net->w_Rs);
    }
    for (long grp = 0; grp < net->n_groups; grp++) {
        for (long q = net->group_ptr[grp]; q < net->group_ptr[grp + 1]; q++) {
            long i = net->order[q];
            const Kind *K = &KINDS[net->kind[i]];
            if (!all_finite(net->work + i * net->ws + net->w_Rs, n) || !all_finite(X + net->c_off[i], K->nc))
                return fail(info, NONFINITE_SIGNALS, t, i);
        }
        for (long q = net->group_ptr[grp]; q < net->group_ptr[grp + 1]; q++) {
            long i = net->order[q];
            const Kind *K = &KINDS[net->kind[i]];
            double *a = net->work + i * net->ws;
            const double *pm = net->prm + net->prm_off[i], *pt = pm + K->np, *g = pm + 2 * K->np;
            double tol = g[8 + n];
            double *ds = a + net->w_ds;
            K->control(a + net->w_x, a + net->w_terms, a + net->w_R, a + net->w_Rs, X + net->c_off[i], g,
                       a + net->w_u, xdot + net->c_off[i], ds);
            double scale = 1.0;  /* max |Phi_ij| ** n */
            for (long k = 0; k < n; k++) scale *= ds[1];
            if (!isfinite(ds[0]) || fabs(ds[0]) <= tol * scale) {
                info[3] = ds[0];
                for (long k = 0; k < 4 * n; k++) info[4 + k] = a[net->w_x + k];
                return fail(info, SINGULAR_PHI, t, i);
            }
            K->dyn(X + net->z_off[i], a + net->w_u, pt, pm, a + net->w_sh, xdot + net->z_off[i]);
        }
    }
    return OK;
}

static void record(Net *net, long step, int stage) {
    long size = 5 * net->n;
    double *row = net->ring + ((step % net->ring_len) * 4 + stage) * net->n_senders * size;
    for (long slot = 0; slot < net->n_senders; slot++) {
        const double *packet = net->work + net->slot_row[slot] * net->ws + net->w_packet;
        for (long k = 0; k < size; k++) row[slot * size + k] = packet[k];
    }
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

/* a non-finite state or a plant outside its domain (the caller finds which, as numpy does) */
static int diverged(const Net *net, const double *X) {
    if (!all_finite(X, net->n_state)) return 1;
    for (long i = 0; i < net->N; i++)
        if (KINDS[net->kind[i]].domain(X + net->z_off[i])) return 1;
    return 0;
}

/* The t = 0 packets with every link delivering the current packet; they fill the whole ring
 * (the constant pre-history P(0) of SPEC §10). */
int afsmc_flat_start(Net *net, const double *X, double *info) {
    int code = evaluate(net, 0, 0, 0.0, X, net->k1, 1, info);
    if (code != OK) return code;
    for (long step = 0; step < net->ring_len; step++)
        for (int stage = 0; stage < 4; stage++) record(net, step, stage);
    return OK;
}

/* Steps n0 .. n1 - 1 of RK4 from X (updated in place). A sample (t, outputs, state) is written at
 * every step n with n % stride == 0, and after the last step when `final` is set; progress[0] is
 * the step reached and progress[1] the number of samples written, kept up to date so that the
 * caller can stop between calls without losing finished work. */
int afsmc_flat_run(Net *net, double *restrict X, long n0, long n1, int final, double *t_out, double *y_out, long n_out,
                   double *x_out, long *progress, double *info) {
    const long S = net->n_state;
    const double h = net->h;
    double *restrict k1 = net->k1, *restrict k2 = net->k2, *restrict k3 = net->k3, *restrict k4 = net->k4;
    double *restrict xs = net->xs;
    int code;
    for (long step = n0; step < n1; step++) {
        double t = (double)step * h;
        progress[0] = step;
        if ((code = evaluate(net, step, 0, t, X, k1, 0, info)) != OK) return code;
        record(net, step, 0);
        if (step % net->stride == 0) {
            long r = progress[1];
            t_out[r] = t;
            sample(net, y_out + r * n_out);
            for (long k = 0; k < S; k++) x_out[r * S + k] = X[k];
            progress[1] = r + 1;
        }
        for (long k = 0; k < S; k++) xs[k] = X[k] + h / 2 * k1[k];
        if ((code = evaluate(net, step, 1, t + h / 2, xs, k2, 0, info)) != OK) return code;
        record(net, step, 1);
        for (long k = 0; k < S; k++) xs[k] = X[k] + h / 2 * k2[k];
        if ((code = evaluate(net, step, 2, t + h / 2, xs, k3, 0, info)) != OK) return code;
        record(net, step, 2);
        for (long k = 0; k < S; k++) xs[k] = X[k] + h * k3[k];
        if ((code = evaluate(net, step, 3, t + h, xs, k4, 0, info)) != OK) return code;
        record(net, step, 3);
        for (long k = 0; k < S; k++) X[k] = X[k] + h / 6 * (((k1[k] + 2 * k2[k]) + 2 * k3[k]) + k4[k]);
        if (diverged(net, X)) {
            progress[0] = step + 1;
            return fail(info, BAD_STATE, t + h, -1);
        }
    }
    progress[0] = n1;
    if (final) {
        /* the packets at t_final need the stage-0 history of step n1 */
        double t = (double)n1 * h;
        if ((code = evaluate(net, n1, 0, t, X, net->k1, 0, info)) != OK) return code;
        long r = progress[1];
        t_out[r] = t;
        sample(net, y_out + r * n_out);
        for (long k = 0; k < S; k++) x_out[r * S + k] = X[k];
        progress[1] = r + 1;
    }
    return OK;
}
