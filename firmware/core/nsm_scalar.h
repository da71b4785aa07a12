/**
 * @file nsm_scalar.h
 * Scalar layer: the one compile-time switch between the float and the
 * fixed-point build. The control law is written once over these operations.
 *
 * Build switch: define NSM_FIXED (=1) for fixed point, leave undefined for float.
 *
 * Formats (see docs/design.md, "Fixed-point range analysis"):
 *  - nsm_real: float, or Q15.16 in int32_t (range +-32768, resolution 1.53e-5).
 *    Every signal of the controller (m, m/s, rad, rad/s, N*m, gains).
 *  - nsm_acc:  float, or Q31.32 in int64_t (range +-2.1e9, resolution 2.3e-10).
 *    Integrator states whose increments per tick are below the Q15.16
 *    resolution (ADALINE weights, sliding integral sigma, S_d decay).
 * All fixed-point operations saturate; none has undefined behaviour on overflow.
 */
#ifndef NSM_SCALAR_H
#define NSM_SCALAR_H

#include <stdint.h>

#if defined(NSM_FIXED) && NSM_FIXED

typedef int32_t nsm_real; /**< Q15.16 */
typedef int64_t nsm_acc;  /**< Q31.32 */

#define NSM_Q 16 /**< fractional bits of nsm_real */
#define NSM_ONE ((nsm_real)65536)
#define NSM_REAL_MAX ((nsm_real)INT32_MAX)
#define NSM_REAL_MIN ((nsm_real)(-INT32_MAX)) /* symmetric so that negation never overflows */
#define NSM_REAL_EPS ((nsm_real)1)
/** Compile-time constant from a numeric literal (rounded to nearest); no runtime float. */
#define NSM_R(x) ((nsm_real)((x) >= 0 ? (double)(x) * 65536.0 + 0.5 : (double)(x) * 65536.0 - 0.5))
#define NSM_VARIANT_NAME "fixed-q16"

/** Saturate a 64-bit Q15.16 intermediate to nsm_real. */
static inline nsm_real nsm_sat64(int64_t v)
{
    return v > (int64_t)NSM_REAL_MAX ? NSM_REAL_MAX : (v < (int64_t)NSM_REAL_MIN ? NSM_REAL_MIN : (nsm_real)v);
}
/** a + b, saturating. */
static inline nsm_real nsm_add(nsm_real a, nsm_real b) { return nsm_sat64((int64_t)a + b); }
/** a - b, saturating. */
static inline nsm_real nsm_sub(nsm_real a, nsm_real b) { return nsm_sat64((int64_t)a - b); }
/** -a (never overflows: the range is symmetric). */
static inline nsm_real nsm_neg(nsm_real a) { return a == INT32_MIN ? NSM_REAL_MAX : -a; }
/** a * b, rounded to nearest, saturating. */
static inline nsm_real nsm_mul(nsm_real a, nsm_real b)
{
    int64_t p = (int64_t)a * (int64_t)b;
    return nsm_sat64((p + (INT64_C(1) << (NSM_Q - 1))) >> NSM_Q);
}
/** a / b, saturating; b == 0 gives the saturated value with the sign of a. */
nsm_real nsm_div(nsm_real a, nsm_real b);
/** |a|, saturating. */
static inline nsm_real nsm_abs(nsm_real a) { return a < 0 ? nsm_neg(a) : a; }
/** Integer to nsm_real, saturating. */
static inline nsm_real nsm_from_int(int32_t i) { return nsm_sat64((int64_t)i * NSM_ONE); }
/** Scale by 2^k (k > 0 left, k < 0 right, -31..31), saturating. */
static inline nsm_real nsm_ldexp(nsm_real a, int k)
{
    return k >= 0 ? nsm_sat64((int64_t)a * ((int64_t)1 << k)) : (nsm_real)(a >> (-k));
}

/** nsm_real to accumulator format (exact). */
static inline nsm_acc nsm_acc_from_real(nsm_real a) { return (nsm_acc)a * ((nsm_acc)1 << 16); }
/** Accumulator to nsm_real (rounded, saturating). */
static inline nsm_real nsm_acc_to_real(nsm_acc a)
{
    return a > ((nsm_acc)NSM_REAL_MAX << 16) ? NSM_REAL_MAX
         : a < ((nsm_acc)NSM_REAL_MIN << 16) ? NSM_REAL_MIN
         : (nsm_real)((a + (1 << 15)) >> 16);
}
/** Time step in microseconds to accumulator seconds. */
static inline nsm_acc nsm_acc_from_us(uint32_t us) { return (nsm_acc)((((uint64_t)us << 32) + 500000u) / 1000000u); }
/** rate * dt with dt in the accumulator format (dt < 1 s); the product keeps full precision. */
static inline nsm_acc nsm_acc_mul(nsm_real rate, nsm_acc dt_s) { return ((nsm_acc)rate * dt_s) >> 16; }
/** a + b in the accumulator format, saturating. */
static inline nsm_acc nsm_acc_add(nsm_acc a, nsm_acc b)
{
    if (b > 0 && a > INT64_MAX - b) return INT64_MAX;
    if (b < 0 && a < -INT64_MAX - b) return -INT64_MAX;
    return a + b;
}
/** acc * k with k an nsm_real factor in [-1, 1] (decays, leakage), rounded. */
static inline nsm_acc nsm_acc_scale(nsm_acc a, nsm_real k)
{
    /* split to keep the 64x32 product in range */
    int64_t hi = (a >> 16) * (int64_t)k;
    int64_t lo = ((a & 0xFFFF) * (int64_t)k) >> 16;
    return hi + lo;
}

#else /* float build */

typedef float nsm_real; /**< IEEE-754 single precision */
typedef float nsm_acc;  /**< IEEE-754 single precision */

#define NSM_ONE 1.0f
#define NSM_REAL_MAX 3.0e38f
#define NSM_REAL_MIN (-3.0e38f)
#define NSM_REAL_EPS 1.0e-30f
/** Compile-time constant from a numeric literal. */
#define NSM_R(x) ((nsm_real)(x))
#define NSM_VARIANT_NAME "float"

/** a + b. */
static inline nsm_real nsm_add(nsm_real a, nsm_real b) { return a + b; }
/** a - b. */
static inline nsm_real nsm_sub(nsm_real a, nsm_real b) { return a - b; }
/** -a. */
static inline nsm_real nsm_neg(nsm_real a) { return -a; }
/** a * b. */
static inline nsm_real nsm_mul(nsm_real a, nsm_real b) { return a * b; }
/** a / b; b == 0 gives +-NSM_REAL_MAX with the sign of a (never Inf or NaN from a finite a). */
static inline nsm_real nsm_div(nsm_real a, nsm_real b)
{
    if (b == 0.0f) return a >= 0.0f ? NSM_REAL_MAX : NSM_REAL_MIN;
    return a / b;
}
/** |a|. */
static inline nsm_real nsm_abs(nsm_real a) { return a < 0.0f ? -a : a; }
/** Integer to nsm_real. */
static inline nsm_real nsm_from_int(int32_t i) { return (nsm_real)i; }
/** Scale by 2^k. */
static inline nsm_real nsm_ldexp(nsm_real a, int k)
{
    return k >= 0 ? a * (float)(1ul << k) : a / (float)(1ul << (-k));
}

/** nsm_real to accumulator format. */
static inline nsm_acc nsm_acc_from_real(nsm_real a) { return a; }
/** Accumulator to nsm_real. */
static inline nsm_real nsm_acc_to_real(nsm_acc a) { return a; }
/** Time step in microseconds to accumulator seconds. */
static inline nsm_acc nsm_acc_from_us(uint32_t us) { return (float)us * 1.0e-6f; }
/** rate * dt. */
static inline nsm_acc nsm_acc_mul(nsm_real rate, nsm_acc dt_s) { return rate * dt_s; }
/** a + b. */
static inline nsm_acc nsm_acc_add(nsm_acc a, nsm_acc b) { return a + b; }
/** acc * k. */
static inline nsm_acc nsm_acc_scale(nsm_acc a, nsm_real k) { return a * k; }

#endif

/* ---- Operations common to both builds (implemented in nsm_scalar.c) ---- */

/** sin(x), x in rad (any value; reduced internally). Fixed: |error| <= 4e-5. */
nsm_real nsm_sin(nsm_real x_rad);
/** cos(x), x in rad. Fixed: |error| <= 4e-5. */
nsm_real nsm_cos(nsm_real x_rad);
/** tanh(x). Fixed: |error| <= 1e-4. */
nsm_real nsm_tanh(nsm_real x);
/** exp(x) for x <= 0 (decays). Fixed: |error| <= 4e-5. */
nsm_real nsm_exp_neg(nsm_real x);
/** sqrt(x) for x >= 0 (returns 0 for x < 0). */
nsm_real nsm_sqrt(nsm_real x);
/** Wrap an angle to [-pi, pi) rad. */
nsm_real nsm_wrap_pi(nsm_real x_rad);
/** sign(x): -1, 0 or +1. */
static inline nsm_real nsm_sgn(nsm_real x) { return x > 0 ? NSM_ONE : (x < 0 ? nsm_neg(NSM_ONE) : 0); }
/** min(a, b). */
static inline nsm_real nsm_min(nsm_real a, nsm_real b) { return a < b ? a : b; }
/** max(a, b). */
static inline nsm_real nsm_max(nsm_real a, nsm_real b) { return a > b ? a : b; }
/** Clamp x to [lo, hi]. */
static inline nsm_real nsm_clamp(nsm_real x, nsm_real lo, nsm_real hi) { return x < lo ? lo : (x > hi ? hi : x); }
/** a * b + c. */
static inline nsm_real nsm_mac(nsm_real a, nsm_real b, nsm_real c) { return nsm_add(nsm_mul(a, b), c); }

/** IEEE-754 binary32 bit pattern (as on the wire) to nsm_real; sets *ok = 0 for NaN/Inf (result 0). */
nsm_real nsm_from_f32_bits(uint32_t bits, int *ok);
/** nsm_real to an IEEE-754 binary32 bit pattern (integer-only in the fixed build). */
uint32_t nsm_to_f32_bits(nsm_real x);
/** round(x * inv_lsb) to int32, saturating to [lo, hi] (CAN signal scaling). */
int32_t nsm_to_scaled_int(nsm_real x, nsm_real inv_lsb, int32_t lo, int32_t hi);
/** 1 if x is a finite number (always 1 in the fixed build). */
int nsm_is_finite(nsm_real x);
/** Host/test helper: float to nsm_real (rounded, saturating). Not for fixed-point target code. */
nsm_real nsm_from_float(float f);
/** Host/test helper: nsm_real to float. */
float nsm_to_float(nsm_real x);

#endif /* NSM_SCALAR_H */
