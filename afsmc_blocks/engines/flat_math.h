/* exp, sin and cos for the flat engine's kernel, written so that a loop over agents vectorises (flat_engine.c).
 *
 * libm's functions are calls the compiler cannot vectorise, and in a loop over the agents of one kind (the lanes
 * of a block, AFSMC_LANES of them) one such call keeps the whole loop scalar. These are straight-line code: the
 * argument reduced by a multiple of ln 2 or pi/2 found with the round-to-nearest of adding 1.5 * 2^52, a
 * polynomial, the result scaled or its quadrant chosen by selects, never a branch. The same operations on one
 * value or on a vector of them give the same bits (no contraction, no reassociation: -ffp-contract=off, and no
 * -ffast-math), so an agent's derivative does not depend on the lane it is in.
 *
 * Accuracy (tests/test_kernel_math.py): within 2 ulp of the correctly rounded value over the ranges the kernel
 * meets (the worst seen there: exp 0.9, sin 1.3, cos 1.8 ulp); exp over the whole double range (0 below -745.2,
 * inf above 709.79, NaN for NaN); sin and cos for |x| < AFSMC_TRIG_MAX (the reduction by pi/2 is exact there),
 * beyond which the kernel evaluates the agent with libm's sin and cos instead (the generated code reports the
 * largest argument it met). The polynomials are the Taylor series, cut where the next term is below half an ulp on
 * the reduced interval, and evaluated by Estrin's scheme: pairs of terms, then pairs of pairs, so that the chain of
 * dependent operations is a few long instead of one per term (a vector pipeline waits on a chain; Horner's rule,
 * one term after the other, made the block functions 10 % slower, 1.3 / 0.9 / 1.5 ulp).
 */

#ifndef AFSMC_FLAT_MATH_H
#define AFSMC_FLAT_MATH_H

#include <stdint.h>

/* arguments of sin and cos up to this magnitude are reduced exactly by pi/2 (q pi/2 with q < 2^20 in three parts of
 * 33, 33 and 53 bits) */
#define AFSMC_TRIG_MAX 1.0e6

static inline uint64_t afsmc_bits(double x) {
    uint64_t u;
    __builtin_memcpy(&u, &x, sizeof u);
    return u;
}

static inline double afsmc_from_bits(uint64_t u) {
    double x;
    __builtin_memcpy(&x, &u, sizeof x);
    return x;
}

/* 2^k for an integer-valued k in [-1022, 1023] */
static inline double afsmc_pow2(double k) {
    const double shift = 4503599627370496.0; /* 2^52: k + 1023 + 2^52 holds k + 1023 in its low bits */
    return afsmc_from_bits((afsmc_bits(k + 1023.0 + shift) - afsmc_bits(shift)) << 52);
}

/* e^x */
static inline double afsmc_exp(double x) {
    const double round = 6755399441055744.0; /* 1.5 * 2^52: v + round - round is v rounded to an integer */
    const double inv_ln2 = 1.4426950408889634;
    /* ln 2 = ln2_hi + ln2_lo, ln2_hi with 32 significant bits: k ln2_hi is exact for |k| < 2^21 */
    const double ln2_hi = 0.693147180369123816490, ln2_lo = 1.90821492927058770002e-10;
    double xc = x > 709.79 ? 709.79 : x;
    xc = xc < -745.2 ? -745.2 : xc;
    const double k = (xc * inv_ln2 + round) - round;
    const double r = (xc - k * ln2_hi) - k * ln2_lo; /* |r| <= 0.35 */
    /* 1/2! + r/3! + ... + r^11/13!, by Estrin's scheme (pairs, then pairs of pairs: short chains) */
    const double r2 = r * r, r4 = r2 * r2, r8 = r4 * r4;
    const double b0 = 0.5 + r * (1.0 / 6.0), b1 = 1.0 / 24.0 + r * (1.0 / 120.0);
    const double b2 = 1.0 / 720.0 + r * (1.0 / 5040.0), b3 = 1.0 / 40320.0 + r * (1.0 / 362880.0);
    const double b4 = 1.0 / 3628800.0 + r * (1.0 / 39916800.0), b5 = 1.0 / 479001600.0 + r * (1.0 / 6227020800.0);
    const double p = ((b0 + r2 * b1) + r4 * (b2 + r2 * b3)) + r8 * (b4 + r2 * b5);
    const double e = 1.0 + (r + r2 * p);
    /* 2^k in two factors, each a normal number, so that a subnormal result is rounded once */
    const double half = (k * 0.5 + round) - round;
    const double result = e * afsmc_pow2(half) * afsmc_pow2(k - half);
    return x > 709.782712893384 ? (double)INFINITY : (x < -745.2 ? 0.0 : result);
}

/* x reduced by pi/2: r = x - q pi/2 in [-pi/4, pi/4] (about), and q */
static inline double afsmc_reduce(double x, double *q) {
    const double round = 6755399441055744.0;
    const double two_over_pi = 0.63661977236758134308;
    /* pi/2 in three parts: 33 bits, 33 bits, the rest */
    const double p1 = 1.57079632673412561417, p2 = 6.07710050630396597660e-11, p3 = 2.02226624879595063154e-21;
    const double k = (x * two_over_pi + round) - round;
    *q = k;
    return ((x - k * p1) - k * p2) - k * p3;
}

static inline double afsmc_sin_poly(double r) { /* sin r, |r| <= pi/4 (to r^15) */
    const double r2 = r * r;
    const double r4 = r2 * r2, r8 = r4 * r4; /* Estrin's scheme, as afsmc_exp's */
    const double p = ((-1.0 / 6.0 + r2 * (1.0 / 120.0)) + r4 * (-1.0 / 5040.0 + r2 * (1.0 / 362880.0)))
                     + r8 * ((-1.0 / 39916800.0 + r2 * (1.0 / 6227020800.0)) + r4 * (-1.0 / 1307674368000.0));
    const double v = r + r * (r2 * p);
    return r == 0.0 ? r : v; /* sin(-0) = -0 */
}

static inline double afsmc_cos_poly(double r) { /* cos r, |r| <= pi/4 (to r^16) */
    const double r2 = r * r;
    const double r4 = r2 * r2, r8 = r4 * r4; /* Estrin's scheme, as afsmc_exp's */
    const double p = ((1.0 / 24.0 - r2 * (1.0 / 720.0)) + r4 * (1.0 / 40320.0 - r2 * (1.0 / 3628800.0)))
                     + r8 * ((1.0 / 479001600.0 - r2 * (1.0 / 87178291200.0)) + r4 * (1.0 / 20922789888000.0));
    const double half = 0.5 * r2;
    const double rest = r4 * p;
    /* 1 - r^2/2 + rest, the large part first when it is exact (r^2/2 <= 0.31) */
    const double w = 1.0 - half;
    return w + (((1.0 - w) - half) + rest);
}

/* the quadrant q mod 4 of an integer-valued q (|q| < 2^51) */
static inline uint64_t afsmc_quadrant(double q) {
    const double round = 6755399441055744.0;
    return (afsmc_bits(q + round) - afsmc_bits(round)) & 3u;
}

/* sin(x + turns pi/2): sin for turns = 0, cos for 1 (cos x = sin(x + pi/2): one quadrant on) */
static inline double afsmc_sin_turns(double x, uint64_t turns) {
    double q;
    const double r = afsmc_reduce(x, &q);
    const uint64_t k = afsmc_quadrant(q) + turns;
    const double s = afsmc_sin_poly(r), c = afsmc_cos_poly(r);
    const double v = (k & 1u) ? c : s;
    return (k & 2u) ? -v : v;
}

static inline double afsmc_sin(double x) { return afsmc_sin_turns(x, 0u); }

static inline double afsmc_cos(double x) { return afsmc_sin_turns(x, 1u); }

#endif
