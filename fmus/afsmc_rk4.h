/*
 * The classical fixed-step RK4 of afsmc_blocks, in C: one step, its four stages given by a callback.
 *
 * The same scheme and the same order of operations as afsmc_blocks/engines/rk4.py, so that the flat
 * engine's compiled kernel (which inlines this header), the exported FMUs' Co-Simulation step (through
 * afsmc_runtime.h) and the numpy engines agree to rounding. Plain C99, header only.
 */

#ifndef AFSMC_RK4_H
#define AFSMC_RK4_H

/* What precedes each of the four vector updates: nothing here; the flat engine's kernel defines it as an
 * OpenMP parallel-for pragma (each state is updated by the same operations, on any thread). */
#ifndef AFSMC_RK4_PARALLEL
#define AFSMC_RK4_PARALLEL
#endif

/* The derivative dx at stage j (0..3) of a step, at the step's start + tau, for the states x; a nonzero
 * return stops the step and is returned by afsmc_rk4_step. */
typedef int (*afsmc_rk4_stage)(void *context, int stage, double tau, const double *x, double *dx);

/* One step of size h from x (n states, updated in place on success); k1..k4 and xs are work arrays of
 * n values each. Returns 0, or the first nonzero code of a stage (x is then unchanged). */
static int afsmc_rk4_step(afsmc_rk4_stage stage, void *context, long n, double h, double *x, double *k1,
                          double *k2, double *k3, double *k4, double *xs) {
    int code;
    long k;
    if ((code = stage(context, 0, 0.0, x, k1)) != 0) return code;
    AFSMC_RK4_PARALLEL
    for (k = 0; k < n; k++) xs[k] = x[k] + h / 2 * k1[k];
    if ((code = stage(context, 1, h / 2, xs, k2)) != 0) return code;
    AFSMC_RK4_PARALLEL
    for (k = 0; k < n; k++) xs[k] = x[k] + h / 2 * k2[k];
    if ((code = stage(context, 2, h / 2, xs, k3)) != 0) return code;
    AFSMC_RK4_PARALLEL
    for (k = 0; k < n; k++) xs[k] = x[k] + h * k3[k];
    if ((code = stage(context, 3, h, xs, k4)) != 0) return code;
    AFSMC_RK4_PARALLEL
    for (k = 0; k < n; k++) x[k] = x[k] + h / 6 * (((k1[k] + 2 * k2[k]) + 2 * k3[k]) + k4[k]);
    return 0;
}

#endif /* AFSMC_RK4_H */
