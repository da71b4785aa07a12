/**
 * @file nsm_scalar.h
 * Scalar layer: the one compile-time switch between the float and the
 * fixed-point build. The control law is written once over these operations.
 *
 * Build switch: define NSM_FIXED (=1) for fixed point, leave undefined for float.
 *
 * Formats (see docs/fixed-point.md for the algorithms, error bounds and the
 * range analysis of the controller's signals):
 *  - nsm_real: float, or Q15.16 in int32_t (range +-32767.99998, resolution
 *    2^-16 = 1.53e-5). Every signal of the controller (m, m/s, rad, rad/s,
 *    N*m, gains).
 *  - nsm_acc:  float, or Q31.32 in int64_t (range +-2.1e9, resolution
 *    2^-32 = 2.3e-10). Integrator states whose increments per tick are below
 *    the Q15.16 resolution (ADALINE weights, sliding integral sigma, S_d decay),
 *    and time in seconds.
 *
 * Fixed-point rules: every operation saturates to the symmetric range
 * [-NSM_REAL_MAX, NSM_REAL_MAX] (resp. [-NSM_ACC_MAX, NSM_ACC_MAX]); none has
 * undefined behaviour on overflow. Products are rounded to nearest with ties
 * towards +infinity (add half an LSB, then shift); quotients, conversions and
 * nsm_to_scaled_int round ties away from zero. Right shifts of negative values
 * are arithmetic (implementation-defined in C11, true for gcc and clang on
 * every target we build; checked below by _Static_assert), and so is the
 * conversion of an out-of-range unsigned value to a signed type (modulo 2^N
 * on gcc and clang; the fast paths below use it only on in-range values or
 * to take a word apart). The fast paths are bit-exact with the plain 64-bit
 * forms they replace (docs/fixed-point.md, "Cost on Cortex-M").
 */
#ifndef NSM_SCALAR_H
#define NSM_SCALAR_H

#include <stdint.h>

#if defined(NSM_FIXED) && NSM_FIXED

_Static_assert((-1 >> 1) == -1, "nsm_scalar needs arithmetic right shift of negative int");
_Static_assert((INT64_C(-1) >> 1) == INT64_C(-1), "nsm_scalar needs arithmetic right shift of negative int64_t");

typedef int32_t nsm_real; /**< Q15.16 */
typedef int64_t nsm_acc;  /**< Q31.32 */

#define NSM_Q 16 /**< fractional bits of nsm_real */
#define NSM_ACC_Q 32 /**< fractional bits of nsm_acc */
#define NSM_ONE ((nsm_real)65536)
#define NSM_REAL_MAX ((nsm_real)INT32_MAX)
#define NSM_REAL_MIN ((nsm_real)(-INT32_MAX)) /* symmetric so that negation never overflows */
#define NSM_REAL_EPS ((nsm_real)1)
#define NSM_ACC_MAX ((nsm_acc)INT64_MAX)
#define NSM_ACC_MIN ((nsm_acc)(-INT64_MAX)) /* symmetric, as NSM_REAL_MIN */
/**
 * Constant from a numeric literal: rounded to nearest (ties away from zero),
 * saturated to [NSM_REAL_MIN, NSM_REAL_MAX]. An arithmetic constant expression
 * (usable in static initializers, not in _Static_assert or case labels); with
 * a literal argument it is folded at compile time, so no run-time float.
 */
#define NSM_R(x)                                                                                   \
    ((nsm_real)((double)(x) * 65536.0 >= 2147483647.0    ? 2147483647.0                            \
                : (double)(x) * 65536.0 <= -2147483647.0 ? -2147483647.0                           \
                : (double)(x) >= 0.0                     ? (double)(x) * 65536.0 + 0.5             \
                                                         : (double)(x) * 65536.0 - 0.5))
#define NSM_VARIANT_NAME "fixed-q16"

/** Saturate a 64-bit Q15.16 intermediate to [NSM_REAL_MIN, NSM_REAL_MAX]. */
static inline nsm_real nsm_sat64(int64_t v)
{
    /* In range iff the high word is the sign extension of the low word and the
     * low word is not INT32_MIN: two 32-bit compares instead of two 64-bit ones. */
    int32_t hi = (int32_t)(v >> 32);
    int32_t lo = (int32_t)(uint32_t)v; /* modulo 2^32 (gcc, clang): only used when in range */
    if (hi == -(int32_t)((uint32_t)lo >> 31) && lo != INT32_MIN) return lo; /* -(sign bit): 0 or -1 */
    return hi < 0 ? NSM_REAL_MIN : NSM_REAL_MAX;
}
/** a + b, saturating. */
static inline nsm_real nsm_add(nsm_real a, nsm_real b)
{
#if defined(__GNUC__)
    /* 32-bit add and its overflow flag (ADDS, BVS): the same result as the 64-bit form below */
    int32_t r;
    if (__builtin_add_overflow(a, b, &r)) return a < 0 ? NSM_REAL_MIN : NSM_REAL_MAX;
    return r + (r == INT32_MIN); /* INT32_MIN -> NSM_REAL_MIN: CMP, IT, ADD (no literal load from flash) */
#else
    return nsm_sat64((int64_t)a + b);
#endif
}
/** a - b, saturating. */
static inline nsm_real nsm_sub(nsm_real a, nsm_real b)
{
#if defined(__GNUC__)
    int32_t r;
    if (__builtin_sub_overflow(a, b, &r)) return a < 0 ? NSM_REAL_MIN : NSM_REAL_MAX;
    return r + (r == INT32_MIN);
#else
    return nsm_sat64((int64_t)a - b);
#endif
}
/** -a (never overflows: the range is symmetric; a raw INT32_MIN gives NSM_REAL_MAX). */
static inline nsm_real nsm_neg(nsm_real a) { return a == INT32_MIN ? NSM_REAL_MAX : -a; }
/** a * b, rounded to nearest (ties towards +inf), saturating. */
static inline nsm_real nsm_mul(nsm_real a, nsm_real b)
{
    /* p = a b + 2^15 (|p| <= 2^62 + 2^15) as its two words: one SMULL, then the rounding half added with its
     * carry (ADDS, ADC: on the Cortex-M3 cheaper than an SMLAL of the constant, which gcc makes of the 64-bit sum) */
    int64_t ab = (int64_t)a * (int64_t)b;
    uint32_t lo = (uint32_t)ab + (UINT32_C(1) << (NSM_Q - 1));
    int32_t hi = (int32_t)(ab >> 32) + (lo < (UINT32_C(1) << (NSM_Q - 1))); /* + the carry; |hi| <= 2^30 */
    uint32_t r = ((uint32_t)hi << 16) | (lo >> 16);                         /* p >> 16, modulo 2^32 */
    /* p >> 16 fits int32 iff -2^15 <= hi < 2^15 (the top 17 bits of p are equal); INT32_MIN is outside the symmetric range */
    if ((uint32_t)hi + 32768u >= 65536u || r == 0x80000000u) return hi < 0 ? NSM_REAL_MIN : NSM_REAL_MAX;
    return (nsm_real)r;
}
/**
 * a / b, rounded to nearest (ties away from zero), saturating.
 * b == 0 gives NSM_REAL_MAX for a >= 0 (also 0/0) and NSM_REAL_MIN for a < 0.
 */
nsm_real nsm_div(nsm_real a, nsm_real b);
/** |a|, saturating. */
static inline nsm_real nsm_abs(nsm_real a) { return a < 0 ? nsm_neg(a) : a; }
/** Integer to nsm_real, saturating. */
static inline nsm_real nsm_from_int(int32_t i) { return nsm_sat64((int64_t)i * NSM_ONE); }
/**
 * a * 2^k, any k: left shifts saturate, right shifts round to nearest (ties
 * towards +inf); k <= -32 gives 0.
 */
static inline nsm_real nsm_ldexp(nsm_real a, int k)
{
    if (k >= 0) {
        if (k > 31) return a > 0 ? NSM_REAL_MAX : (a < 0 ? NSM_REAL_MIN : 0);
        return nsm_sat64((int64_t)a * (INT64_C(1) << k));
    }
    if (k < -32) return 0; /* |a| / 2^33 < 0.25 LSB; also keeps -k from overflowing */
    return nsm_sat64(((int64_t)a + (INT64_C(1) << (-k - 1))) >> (-k));
}

/** nsm_real (Q15.16) to accumulator format (Q31.32), exact. */
static inline nsm_acc nsm_acc_from_real(nsm_real a) { return (nsm_acc)a * ((nsm_acc)1 << 16); }
/** Accumulator (Q31.32) to nsm_real (Q15.16): rounded to nearest (ties towards +inf), saturating. */
static inline nsm_real nsm_acc_to_real(nsm_acc a)
{
    /* fast path: -32767 <= a >> 32 <= 32766 is in range and cannot overflow the rounding */
    if ((uint32_t)(int32_t)(a >> 32) + 32767u < 65534u) return (nsm_real)((a + (INT64_C(1) << 15)) >> 16);
    /* multiplications, not shifts: a left shift of a negative value is UB */
    return a > (nsm_acc)NSM_REAL_MAX * 65536 ? NSM_REAL_MAX
         : a < (nsm_acc)NSM_REAL_MIN * 65536 ? NSM_REAL_MIN
         : (nsm_real)((a + (INT64_C(1) << 15)) >> 16);
}
/**
 * Time step in microseconds to accumulator seconds (Q31.32), rounded to
 * nearest; exact to 1.2e-10 s for every us (1 ms -> 4294967 = 0.99999993 ms).
 */
static inline nsm_acc nsm_acc_from_us(uint32_t us)
{
    /* us * 2^32 + 5e5 < 2^64: no wrap. Result <= 1.85e13 fits int64_t. */
    return (nsm_acc)((((uint64_t)us << 32) + 500000u) / 1000000u);
}
/** a + b in the accumulator format, saturating to [NSM_ACC_MIN, NSM_ACC_MAX]. */
static inline nsm_acc nsm_acc_add(nsm_acc a, nsm_acc b)
{
    /* modulo 2^64 sum; it overflowed iff its sign differs from both operands' (three 32-bit operations
     * on the high words instead of two 64-bit comparisons); INT64_MIN is outside the symmetric range */
    uint64_t u = (uint64_t)a + (uint64_t)b;
    uint32_t ha = (uint32_t)((uint64_t)a >> 32), hb = (uint32_t)((uint64_t)b >> 32), hr = (uint32_t)(u >> 32);
    if ((int32_t)((ha ^ hr) & (hb ^ hr)) < 0) return (hb >> 31) == 0u ? NSM_ACC_MAX : NSM_ACC_MIN;
    /* a sum of INT64_MIN: NSM_ACC_MIN if b < 0 (b >= 0: a itself, as the two-comparison form) */
    if (hr == 0x80000000u && (uint32_t)u == 0u && (hb >> 31) != 0u) return NSM_ACC_MIN;
    return (nsm_acc)u;
}
/** a - b in the accumulator format, saturating. */
static inline nsm_acc nsm_acc_sub(nsm_acc a, nsm_acc b) { return nsm_acc_add(a, b == INT64_MIN ? INT64_MAX : -b); }
/**
 * a * k (a in Q31.32, k an nsm_real factor of any value), Q31.32 result
 * rounded to nearest (ties towards +inf), saturating.
 */
static inline nsm_acc nsm_acc_scale(nsm_acc a, nsm_real k)
{
    /* a = hi * 2^32 + lo with 0 <= lo < 2^32, so a*k = (hi*k) * 2^32 + lo*k and
     * both partial products fit in int64_t: |hi*k| <= 2^62, |lo*k| < 2^63. */
    int32_t hi = (int32_t)((uint64_t)a >> 32); /* the high word (modulo conversion): gcc then emits one SMULL */
    uint32_t lo = (uint32_t)a;                 /* modulo 2^32: well defined */
    int64_t p_hi = (int64_t)hi * (int64_t)k;   /* one SMULL */
    int64_t q_lo = ((int64_t)lo * k + (INT64_C(1) << 15)) >> 16; /* |q_lo| <= 2^47 */
    /* fast path: |p_hi| < 2^46, so |p_hi 2^16 + q_lo| < 2^62 + 2^47 cannot overflow */
    if ((uint32_t)(int32_t)(p_hi >> 32) + 16384u < 32768u) return p_hi * 65536 + q_lo;
    if (p_hi > (INT64_C(1) << 47)) return NSM_ACC_MAX;
    if (p_hi < -(INT64_C(1) << 47)) return NSM_ACC_MIN;
    int64_t half = p_hi * (INT64_C(1) << 15); /* (p_hi * 2^16) / 2, |half| <= 2^62 */
    return nsm_acc_add(nsm_acc_add(half, half), q_lo);
}
/** rate * dt (rate in units/s as nsm_real, dt_s in Q31.32 seconds), Q31.32 result; rounded, saturating. */
static inline nsm_acc nsm_acc_mul(nsm_real rate, nsm_acc dt_s)
{
    /* 0 <= dt_s < 1 s (every control tick): one 32 x 32 -> 64 product, |result| < 2^47, no saturation */
    if ((uint64_t)dt_s < (UINT64_C(1) << 32)) return ((int64_t)rate * (int64_t)(uint32_t)dt_s + (INT64_C(1) << 15)) >> 16;
    return nsm_acc_scale(dt_s, rate);
}
/** Exact product a * b in the accumulator format (Q15.16 x Q15.16 = Q31.32, no rounding): one SMULL. */
static inline nsm_acc nsm_mul_wide(nsm_real a, nsm_real b) { return (nsm_acc)a * (nsm_acc)b; }

typedef int32_t nsm_unit; /**< a sine or cosine, [-1, 1]: Q2.30 (the wide sine's own resolution) */
/** nsm_unit (Q2.30) to the accumulator format (Q31.32), exact. */
static inline nsm_acc nsm_acc_from_unit(nsm_unit u) { return (nsm_acc)u * 4; }
/**
 * u * k (u a Q2.30 sine or cosine, |u| <= 2^30), Q31.32 result: nsm_acc_scale(nsm_acc_from_unit(u), k) bit for
 * bit (round(4 u k / 2^16) = floor((u k + 2^13) / 2^14); |u k| < 2^61, no saturation), one SMULL.
 */
static inline nsm_acc nsm_acc_scale_unit(nsm_unit u, nsm_real k)
{
    return ((int64_t)u * (int64_t)k + (INT64_C(1) << 13)) >> 14;
}
/** nsm_unit to nsm_real: nsm_acc_to_real(nsm_acc_from_unit(u)) bit for bit, in 32 bits. */
static inline nsm_real nsm_real_from_unit(nsm_unit u) { return (u + (INT32_C(1) << 13)) >> 14; }

#else /* float build */

#include <math.h>

typedef float nsm_real; /**< IEEE-754 single precision */
typedef float nsm_acc;  /**< IEEE-754 single precision */

#define NSM_ONE 1.0f
#define NSM_REAL_MAX 3.0e38f
#define NSM_REAL_MIN (-3.0e38f)
#define NSM_REAL_EPS 1.0e-30f
#define NSM_ACC_MAX 3.0e38f
#define NSM_ACC_MIN (-3.0e38f)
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
/**
 * a / b, clamped to [NSM_REAL_MIN, NSM_REAL_MAX]; b == 0 gives NSM_REAL_MAX
 * for a >= 0 (also 0/0) and NSM_REAL_MIN for a < 0. Never Inf or NaN from finite a, b.
 */
static inline nsm_real nsm_div(nsm_real a, nsm_real b)
{
    if (b == 0.0f) return a >= 0.0f ? NSM_REAL_MAX : NSM_REAL_MIN;
    nsm_real q = a / b; /* may overflow to +-Inf for tiny b */
    return q > NSM_REAL_MAX ? NSM_REAL_MAX : (q < NSM_REAL_MIN ? NSM_REAL_MIN : q);
}
/** |a|. */
static inline nsm_real nsm_abs(nsm_real a) { return a < 0.0f ? -a : a; }
/** Integer to nsm_real (rounded to nearest float above 2^24). */
static inline nsm_real nsm_from_int(int32_t i) { return (nsm_real)i; }
/** a * 2^k, any k (exact unless the result over- or underflows). */
static inline nsm_real nsm_ldexp(nsm_real a, int k)
{
    /* 2^k is a normal float for -126 <= k <= 127: one VMUL, correctly rounded like ldexpf (also on over-
     * and underflow); beyond, libm */
    if (k >= -126 && k <= 127) {
        union {
            uint32_t u;
            float f;
        } p = {(uint32_t)(k + 127) << 23};
        return a * p.f;
    }
    return ldexpf(a, k);
}

/** nsm_real to accumulator format. */
static inline nsm_acc nsm_acc_from_real(nsm_real a) { return a; }
/** Accumulator to nsm_real. */
static inline nsm_real nsm_acc_to_real(nsm_acc a) { return a; }
/** Time step in microseconds to accumulator seconds. */
static inline nsm_acc nsm_acc_from_us(uint32_t us) { return (float)us * 1.0e-6f; }
/** a + b. */
static inline nsm_acc nsm_acc_add(nsm_acc a, nsm_acc b) { return a + b; }
/** a - b. */
static inline nsm_acc nsm_acc_sub(nsm_acc a, nsm_acc b) { return a - b; }
/** acc * k. */
static inline nsm_acc nsm_acc_scale(nsm_acc a, nsm_real k) { return a * k; }
/** rate * dt (rate in units/s, dt_s in s). */
static inline nsm_acc nsm_acc_mul(nsm_real rate, nsm_acc dt_s) { return rate * dt_s; }
/** Exact product a * b in the accumulator format (float: a * b). */
static inline nsm_acc nsm_mul_wide(nsm_real a, nsm_real b) { return a * b; }

typedef float nsm_unit; /**< a sine or cosine, [-1, 1] */
/** nsm_unit to the accumulator format. */
static inline nsm_acc nsm_acc_from_unit(nsm_unit u) { return u; }
/** u * k (nsm_acc_scale of the same value). */
static inline nsm_acc nsm_acc_scale_unit(nsm_unit u, nsm_real k) { return u * k; }
/** nsm_unit to nsm_real. */
static inline nsm_real nsm_real_from_unit(nsm_unit u) { return u; }

#endif

/* ---- Operations common to both builds (implemented in nsm_scalar.c) ---- */

/**
 * floor(n / d) with 32-bit divisions only (two hardware UDIVs on Cortex-M3/M4,
 * no libgcc 64-bit division). The quotient must fit 32 bits: for d == 0 or
 * n >= d * 2^32 it returns UINT32_MAX, which callers treat as saturation.
 */
uint32_t nsm_udiv64_32(uint64_t n, uint32_t d);
/** sin(x) of a wide angle (accumulator format, rad); |error| <= 1e-6, result in the accumulator format. */
nsm_acc nsm_sin_acc(nsm_acc x_rad);
/** cos(x) of a wide angle (accumulator format, rad); |error| <= 1e-6. */
nsm_acc nsm_cos_acc(nsm_acc x_rad);
/** sin(x) and cos(x) of a wide angle with one range reduction (same bounds as above). */
void nsm_sincos_acc(nsm_acc x_rad, nsm_acc *s, nsm_acc *c);
/** The same sin(x) and cos(x) as nsm_unit (nsm_sincos_acc gives nsm_acc_from_unit of these). */
void nsm_sincos_unit(nsm_acc x_rad, nsm_unit *s, nsm_unit *c);
/** IEEE-754 binary32 bit pattern to the accumulator format; *ok = 0 for NaN/Inf (result 0). */
nsm_acc nsm_acc_from_f32_bits(uint32_t bits, int *ok);
/** Host/test helper: double to the accumulator format. */
nsm_acc nsm_acc_from_double(double d);
/** Host/test helper: accumulator format to double. */
double nsm_acc_to_double(nsm_acc a);

/** sin(x), x in rad (any value; reduced exactly modulo 2*pi). Fixed: |error| <= 4e-5 (measured 8.2e-6). */
nsm_real nsm_sin(nsm_real x_rad);
/** cos(x), x in rad (any value). Fixed: |error| <= 4e-5 (measured 8.2e-6). */
nsm_real nsm_cos(nsm_real x_rad);
/** tanh(x), x dimensionless. Fixed: |error| <= 1e-4 (measured 7.7e-6); float: <= 4e-7 (rational approximation). */
nsm_real nsm_tanh(nsm_real x);
/** exp(x) for x <= 0 (decays); x > 0 is treated as 0 (returns 1). Fixed: |error| <= 4e-5 (measured 7.7e-6). */
nsm_real nsm_exp_neg(nsm_real x);
/** sqrt(x) for x >= 0 (returns 0 for x < 0). Fixed: correctly rounded (<= 0.5 LSB). */
nsm_real nsm_sqrt(nsm_real x);
/**
 * Wrap an angle to [-pi, pi) rad. Fixed: within 0.5 LSB (+1e-4) of the exact x - 2*pi*k,
 * in-range x unchanged. Float: float pi, exact reduction for |x| < 25736 rad.
 */
nsm_real nsm_wrap_pi(nsm_real x_rad);
/** sign(x): -1, 0 or +1 (0 for NaN in the float build). */
static inline nsm_real nsm_sgn(nsm_real x) { return x > 0 ? NSM_ONE : (x < 0 ? nsm_neg(NSM_ONE) : 0); }
/** min(a, b). */
static inline nsm_real nsm_min(nsm_real a, nsm_real b) { return a < b ? a : b; }
/** max(a, b). */
static inline nsm_real nsm_max(nsm_real a, nsm_real b) { return a > b ? a : b; }
/** Clamp x to [lo, hi] (lo <= hi). */
static inline nsm_real nsm_clamp(nsm_real x, nsm_real lo, nsm_real hi) { return x < lo ? lo : (x > hi ? hi : x); }
/** a * b + c (fixed: the product is rounded and saturated first, then a saturating add). */
static inline nsm_real nsm_mac(nsm_real a, nsm_real b, nsm_real c) { return nsm_add(nsm_mul(a, b), c); }

/**
 * IEEE-754 binary32 bit pattern (as on the wire) to nsm_real. NaN/Inf: sets
 * *ok = 0 and returns 0; *ok is never set to 1, so one flag can collect
 * several conversions (ok may be NULL). Fixed: rounded to nearest (ties away
 * from zero), denormals and |f| < 2^-17 give 0, finite |f| >= 32768 saturate.
 * Float: the value itself (denormals kept).
 */
nsm_real nsm_from_f32_bits(uint32_t bits, int *ok);
/**
 * nsm_real to an IEEE-754 binary32 bit pattern (integer-only in the fixed
 * build: nearest float, ties to even; exact when |x| has <= 24 significant bits).
 */
uint32_t nsm_to_f32_bits(nsm_real x);
/**
 * round(x * inv_lsb) (ties away from zero) as int32, saturating to [lo, hi]
 * (lo <= hi; CAN signal scaling). Float: NaN gives the clamp of 0.
 * Fixed: inv_lsb must itself fit Q15.16 (<= 32767), i.e. lsb >= 3.1e-5.
 */
int32_t nsm_to_scaled_int(nsm_real x, nsm_real inv_lsb, int32_t lo, int32_t hi);
/** 1 if x is a finite number, 0 for NaN/Inf (always 1 in the fixed build). */
int nsm_is_finite(nsm_real x);
/**
 * Host/test helper: float to nsm_real. Fixed: rounded (ties away from zero),
 * saturating, +-Inf saturate, NaN gives 0 (integer-only, via the bit pattern).
 */
nsm_real nsm_from_float(float f);
/** Host/test helper: nsm_real to float (fixed: nearest float, ties to even; integer-only). */
float nsm_to_float(nsm_real x);

#endif /* NSM_SCALAR_H */
