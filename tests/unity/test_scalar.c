/**
 * @file test_scalar.c
 * Unity tests of the scalar layer (firmware/core/nsm_scalar.{h,c}).
 * The same file is built twice: with -DNSM_FIXED=1 (Q15.16) and without
 * (float). References are independent double-precision <math.h> computations
 * or exact integer arithmetic; inputs are dense grids and seeded random values.
 * Each accuracy test prints the error it measured ("measured ...").
 */
#include "nsm_scalar.h"
#include "unity.h"

#include <float.h>
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <string.h>

#if defined(NSM_FIXED) && NSM_FIXED
#define FIXED 1
/* Tolerances of the fixed build: the documented bounds (nsm_scalar.h). */
#define TOL_SIN 4e-5
#define TOL_TANH 1e-4
#define TOL_EXP 4e-5
#define TOL_WRAP (0.5001 / 65536.0)
#else
#define FIXED 0
/* Float build: a few ulp of single precision around 1 (libm sinf etc.). */
#define TOL_SIN 2.5e-7
#define TOL_TANH 4e-7 /* the rational approximation of nsm_scalar.c (documented bound) */
#define TOL_EXP 2e-7
#define TOL_WRAP 5e-7
#endif

#define TWO_PI_D 6.283185307179586476925286766559

static char msg[256];

/* ---- deterministic random numbers (xorshift64*), reseeded per test ---- */
static uint64_t rng_state;

void setUp(void) { rng_state = UINT64_C(0x9E3779B97F4A7C15); }

void tearDown(void) {}

static uint64_t rng64(void)
{
    rng_state ^= rng_state >> 12;
    rng_state ^= rng_state << 25;
    rng_state ^= rng_state >> 27;
    return rng_state * UINT64_C(2685821657736338717);
}

static uint32_t rng32(void) { return (uint32_t)(rng64() >> 32); }

/* Any int32_t, without an implementation-defined unsigned-to-signed conversion. */
static int32_t rng_i32(void) { return (int32_t)((int64_t)rng32() - INT64_C(2147483648)); }

/* Random int32 in [lo, hi]. */
static int32_t rng_range(int64_t lo, int64_t hi) { return (int32_t)(lo + (int64_t)(rng64() % (uint64_t)(hi - lo + 1))); }

/* Random int32 of random magnitude (log-uniform bit length), random sign. */
static int32_t rng_logmag(void)
{
    uint32_t bits = rng32() % 32u;
    int64_t v = (int64_t)(rng32() & ((UINT32_C(1) << bits) | ((UINT32_C(1) << bits) - 1u)));
    if (v > INT32_MAX) v = INT32_MAX;
    return (int32_t)((rng32() & 1u) ? -v : v);
}

/* ---- the input grid: a raw Q15.16 value, mapped to each build ---- */
#if FIXED
static nsm_real from_raw(int32_t raw) { return raw; }
static double to_d(nsm_real x) { return (double)x / 65536.0; }
#else
static nsm_real from_raw(int32_t raw) { return (float)((double)raw / 65536.0); }
static double to_d(nsm_real x) { return (double)x; }
#endif

static float bits_to_float(uint32_t b)
{
    float f;
    memcpy(&f, &b, sizeof f);
    return f;
}

static uint32_t float_to_bits(float f)
{
    uint32_t b;
    memcpy(&b, &f, sizeof b);
    return b;
}

/* Largest |f(x) - ref(x)| over: every raw value in [exh_lo, exh_hi], a grid of
 * step 4093 over [lo, hi] and 300000 random raw values in [lo, hi]. */
typedef nsm_real (*unary_fn)(nsm_real);
typedef double (*ref_fn)(double);

static double max_err(unary_fn f, ref_fn ref, int32_t exh_lo, int32_t exh_hi, int64_t lo, int64_t hi, double *worst_x)
{
    double worst = 0.0;
    *worst_x = 0.0;
    for (int64_t pass = 0; pass < 3; pass++) {
        int64_t n = pass == 0 ? (int64_t)exh_hi - exh_lo + 1 : (pass == 1 ? (hi - lo) / 4093 + 1 : 300000);
        for (int64_t i = 0; i < n; i++) {
            int32_t raw = pass == 0 ? (int32_t)(exh_lo + i) : (pass == 1 ? (int32_t)(lo + i * 4093) : rng_range(lo, hi));
            nsm_real x = from_raw(raw);
            double xd = to_d(x);
            double e = fabs(to_d(f(x)) - ref(xd));
            if (e > worst) {
                worst = e;
                *worst_x = xd;
            }
        }
    }
    return worst;
}

static void report_and_check(const char *what, double err, double tol, double at)
{
    printf("  measured %-14s max|err| = %.3e (tol %.1e) at x = %.10g\n", what, err, tol, at);
    snprintf(msg, sizeof msg, "%s: max error %.3e above %.1e at x = %.10g", what, err, tol, at);
    TEST_ASSERT_TRUE_MESSAGE(err <= tol, msg);
}

/* ======================= transcendental functions ======================= */

static void test_scalar_sin_error_below_tolerance_over_full_range(void)
{
    double at;
    double e = max_err(nsm_sin, sin, -8 * 65536, 8 * 65536, -INT32_MAX, INT32_MAX, &at);
    report_and_check("sin", e, TOL_SIN, at);
}

static void test_scalar_cos_error_below_tolerance_over_full_range(void)
{
    double at;
    double e = max_err(nsm_cos, cos, -8 * 65536, 8 * 65536, -INT32_MAX, INT32_MAX, &at);
    report_and_check("cos", e, TOL_SIN, at);
}

static void test_scalar_sin_cos_exact_at_zero_and_bounded_by_one(void)
{
    TEST_ASSERT_TRUE(nsm_sin(0) == 0);
    TEST_ASSERT_TRUE(nsm_cos(0) == NSM_ONE);
    for (int i = 0; i < 200000; i++) {
        nsm_real x = from_raw(rng_i32());
        nsm_real s = nsm_sin(x), c = nsm_cos(x);
        TEST_ASSERT_TRUE(s <= NSM_ONE && s >= nsm_neg(NSM_ONE));
        TEST_ASSERT_TRUE(c <= NSM_ONE && c >= nsm_neg(NSM_ONE));
    }
}

static void test_scalar_tanh_error_below_1e4_over_full_range(void)
{
    double at;
    double e = max_err(nsm_tanh, tanh, -8 * 65536, 8 * 65536, -INT32_MAX, INT32_MAX, &at);
    report_and_check("tanh", e, TOL_TANH, at);
}

static void test_scalar_tanh_is_odd_and_saturates_to_one(void)
{
    for (int i = 0; i < 200000; i++) {
        nsm_real x = from_raw(rng_logmag());
        TEST_ASSERT_TRUE(nsm_tanh(nsm_neg(x)) == nsm_neg(nsm_tanh(x)));
    }
    TEST_ASSERT_TRUE(nsm_tanh(NSM_REAL_MAX) == NSM_ONE);
    TEST_ASSERT_TRUE(nsm_tanh(NSM_REAL_MIN) == nsm_neg(NSM_ONE));
    TEST_ASSERT_TRUE(nsm_tanh(NSM_R(20.0)) == NSM_ONE);
    TEST_ASSERT_TRUE(nsm_tanh(0) == 0);
#if FIXED
    TEST_ASSERT_TRUE(nsm_tanh(INT32_MIN) == -NSM_ONE);
#endif
}

static void test_scalar_exp_neg_error_below_4e5_on_minus20_to_0(void)
{
    double at;
    double e = max_err(nsm_exp_neg, exp, -20 * 65536, 0, -20 * 65536, 0, &at);
    report_and_check("exp_neg", e, TOL_EXP, at);
}

static void test_scalar_exp_neg_is_monotonic_and_one_for_positive_input(void)
{
    nsm_real prev = nsm_exp_neg(from_raw(-20 * 65536));
    for (int32_t raw = -20 * 65536 + 1; raw <= 0; raw += FIXED ? 1 : 7) {
        nsm_real v = nsm_exp_neg(from_raw(raw));
        snprintf(msg, sizeof msg, "exp_neg decreases at raw %ld", (long)raw);
        TEST_ASSERT_TRUE_MESSAGE(v >= prev, msg);
        prev = v;
    }
    TEST_ASSERT_TRUE(nsm_exp_neg(0) == NSM_ONE);
    TEST_ASSERT_TRUE(nsm_exp_neg(NSM_R(3.0)) == NSM_ONE);
    TEST_ASSERT_TRUE(nsm_exp_neg(NSM_REAL_MAX) == NSM_ONE);
    TEST_ASSERT_TRUE(nsm_exp_neg(NSM_REAL_MIN) == 0);
    TEST_ASSERT_TRUE(nsm_exp_neg(NSM_R(-30.0)) >= 0);
#if FIXED
    TEST_ASSERT_TRUE(nsm_exp_neg(INT32_MIN) == 0);
    TEST_ASSERT_TRUE(nsm_exp_neg(NSM_R(-12.0)) == 0); /* exp(-12) = 6.1e-6 < half an LSB */
#endif
}

static void test_scalar_sqrt_error_within_2_lsb_over_full_range(void)
{
    double worst = 0.0, at = 0.0;
    for (int64_t pass = 0; pass < 3; pass++) {
        int64_t n = pass == 0 ? 1 << 20 : (pass == 1 ? INT64_C(2147483647) / 4093 + 1 : 300000);
        for (int64_t i = 0; i < n; i++) {
            int32_t raw = pass == 0 ? (int32_t)i : (pass == 1 ? (int32_t)(i * 4093) : rng_range(0, INT32_MAX));
            nsm_real x = from_raw(raw);
            double ref = sqrt(to_d(x));
            /* error in units of the Q15.16 LSB in the fixed build, of the
             * result's own ulp in the float build */
            double unit = FIXED ? 1.0 / 65536.0 : (ref > 0.0 ? ldexp(1.0, ilogb(ref) - 23) : 1.0);
            double e = fabs(to_d(nsm_sqrt(x)) - ref) / unit;
            if (e > worst) {
                worst = e;
                at = to_d(x);
            }
        }
    }
    report_and_check(FIXED ? "sqrt [LSB]" : "sqrt [ulp]", worst, FIXED ? 2.0 : 0.5001, at);
    TEST_ASSERT_TRUE(nsm_sqrt(from_raw(-65536)) == 0);
    TEST_ASSERT_TRUE(nsm_sqrt(NSM_REAL_MIN) == 0);
    TEST_ASSERT_TRUE(nsm_sqrt(0) == 0);
    TEST_ASSERT_TRUE(nsm_sqrt(NSM_R(4.0)) == NSM_R(2.0));
}

#if FIXED
static void test_scalar_sqrt_is_correctly_rounded(void)
{
    /* r = round(sqrt(n)), n = x * 2^16  <=>  (2r - 1)^2 <= 4n <= (2r + 1)^2 */
    for (int i = 0; i < 1000000; i++) {
        int32_t x = i < 500000 ? (int32_t)i : rng_range(0, INT32_MAX);
        int64_t n4 = (int64_t)x * 65536 * 4;
        int64_t r = nsm_sqrt(x);
        snprintf(msg, sizeof msg, "sqrt not correctly rounded at raw %ld", (long)x);
        TEST_ASSERT_TRUE_MESSAGE((2 * r - 1) * (2 * r - 1) <= n4 || r == 0, msg);
        TEST_ASSERT_TRUE_MESSAGE(n4 <= (2 * r + 1) * (2 * r + 1), msg);
    }
}
#endif

static double wrap_ref(double x) { return remainder(x, TWO_PI_D); }

static void test_scalar_wrap_pi_is_congruent_and_in_range(void)
{
    /* the float build's reduction is exact for |x| < 2^12 turns (25736 rad) */
    const int64_t lim = FIXED ? INT32_MAX : INT64_C(25700) * 65536;
    const double pi_hi = FIXED ? 205887.0 / 65536.0 : (double)3.14159265358979f;
    double worst = 0.0, at = 0.0;
    for (int64_t pass = 0; pass < 3; pass++) {
        int64_t n = pass == 0 ? 1 << 21 : (pass == 1 ? 2 * lim / 4093 + 1 : 300000);
        for (int64_t i = 0; i < n; i++) {
            int32_t raw = pass == 0 ? (int32_t)(i - (1 << 20)) : (pass == 1 ? (int32_t)(-lim + i * 4093) : rng_range(-lim, lim));
            nsm_real x = from_raw(raw);
            double r = to_d(nsm_wrap_pi(x));
            snprintf(msg, sizeof msg, "wrap_pi(%.10g) = %.10g out of range", to_d(x), r);
            TEST_ASSERT_TRUE_MESSAGE(r >= -pi_hi && r < pi_hi + (FIXED ? 1e-9 : 0.0), msg);
            double e = fabs(remainder(r - wrap_ref(to_d(x)), TWO_PI_D));
            if (e > worst) {
                worst = e;
                at = to_d(x);
            }
        }
    }
    report_and_check("wrap_pi", worst, TOL_WRAP, at);
}

static void test_scalar_wrap_pi_keeps_in_range_values_unchanged(void)
{
#if FIXED
    for (int32_t x = -205887; x <= 205887; x++) {
        if (nsm_wrap_pi(x) != x) {
            snprintf(msg, sizeof msg, "wrap_pi changed in-range raw %ld to %ld", (long)x, (long)nsm_wrap_pi(x));
            TEST_FAIL_MESSAGE(msg);
        }
    }
#else
    for (int32_t raw = -205887; raw <= 205887; raw++) {
        nsm_real x = from_raw(raw);
        TEST_ASSERT_TRUE(nsm_wrap_pi(x) == x);
    }
#endif
}

/* ======================= basic arithmetic ======================= */

#if FIXED
static int64_t clamp_ref(int64_t v) { return v > INT32_MAX ? INT32_MAX : (v < -INT32_MAX ? -INT32_MAX : v); }

static void test_scalar_add_sub_saturate_at_edges(void)
{
    TEST_ASSERT_EQUAL_INT32(NSM_REAL_MAX, nsm_add(NSM_REAL_MAX, 1));
    TEST_ASSERT_EQUAL_INT32(NSM_REAL_MAX, nsm_add(NSM_REAL_MAX, NSM_REAL_MAX));
    TEST_ASSERT_EQUAL_INT32(NSM_REAL_MIN, nsm_add(NSM_REAL_MIN, -1));
    TEST_ASSERT_EQUAL_INT32(NSM_REAL_MIN, nsm_add(NSM_REAL_MIN, NSM_REAL_MIN));
    TEST_ASSERT_EQUAL_INT32(NSM_REAL_MIN, nsm_add(INT32_MIN, 0)); /* a raw INT32_MIN is pulled into range */
    TEST_ASSERT_EQUAL_INT32(0, nsm_add(NSM_REAL_MAX, NSM_REAL_MIN));
    TEST_ASSERT_EQUAL_INT32(NSM_REAL_MAX, nsm_sub(NSM_REAL_MAX, NSM_REAL_MIN));
    TEST_ASSERT_EQUAL_INT32(NSM_REAL_MIN, nsm_sub(NSM_REAL_MIN, NSM_REAL_MAX));
    TEST_ASSERT_EQUAL_INT32(NSM_REAL_MAX, nsm_sub(0, INT32_MIN));
    for (int i = 0; i < 200000; i++) {
        int32_t a = rng_i32(), b = rng_i32();
        TEST_ASSERT_EQUAL_INT64(clamp_ref((int64_t)a + b), nsm_add(a, b));
        TEST_ASSERT_EQUAL_INT64(clamp_ref((int64_t)a - b), nsm_sub(a, b));
    }
}

static void test_scalar_neg_abs_from_int_never_overflow(void)
{
    TEST_ASSERT_EQUAL_INT32(NSM_REAL_MAX, nsm_neg(INT32_MIN));
    TEST_ASSERT_EQUAL_INT32(NSM_REAL_MIN, nsm_neg(NSM_REAL_MAX));
    TEST_ASSERT_EQUAL_INT32(NSM_REAL_MAX, nsm_abs(INT32_MIN));
    TEST_ASSERT_EQUAL_INT32(NSM_REAL_MAX, nsm_abs(NSM_REAL_MIN));
    TEST_ASSERT_EQUAL_INT32(3 * 65536, nsm_from_int(3));
    TEST_ASSERT_EQUAL_INT32(-32767 * 65536, nsm_from_int(-32767));
    TEST_ASSERT_EQUAL_INT32(NSM_REAL_MAX, nsm_from_int(32768));
    TEST_ASSERT_EQUAL_INT32(NSM_REAL_MIN, nsm_from_int(-32768));
    TEST_ASSERT_EQUAL_INT32(NSM_REAL_MAX, nsm_from_int(INT32_MAX));
    TEST_ASSERT_EQUAL_INT32(NSM_REAL_MIN, nsm_from_int(INT32_MIN));
}

static void test_scalar_mul_rounds_to_nearest_and_saturates(void)
{
    TEST_ASSERT_EQUAL_INT32(NSM_REAL_MAX, nsm_mul(NSM_REAL_MAX, NSM_REAL_MAX));
    TEST_ASSERT_EQUAL_INT32(NSM_REAL_MAX, nsm_mul(NSM_REAL_MIN, NSM_REAL_MIN));
    TEST_ASSERT_EQUAL_INT32(NSM_REAL_MAX, nsm_mul(INT32_MIN, INT32_MIN));
    TEST_ASSERT_EQUAL_INT32(NSM_REAL_MIN, nsm_mul(NSM_REAL_MAX, NSM_REAL_MIN));
    TEST_ASSERT_EQUAL_INT32(NSM_REAL_MIN, nsm_mul(NSM_R(200.0), NSM_R(-200.0)));
    TEST_ASSERT_EQUAL_INT32(NSM_R(6.0), nsm_mul(NSM_R(2.0), NSM_R(3.0)));
    TEST_ASSERT_EQUAL_INT32(1, nsm_mul(1, 32768));   /* 0.5 LSB: tie rounds up */
    TEST_ASSERT_EQUAL_INT32(0, nsm_mul(-1, 32768));  /* -0.5 LSB: tie rounds up */
    TEST_ASSERT_EQUAL_INT32(0, nsm_mul(1, 32767));
    TEST_ASSERT_EQUAL_INT32(-1, nsm_mul(-1, 32769));
    for (int i = 0; i < 500000; i++) {
        int32_t a = i & 1 ? rng_i32() : rng_logmag(), b = rng_logmag();
        int64_t p = (int64_t)a * b;
        int64_t r = nsm_mul(a, b);
        if (p >= (int64_t)INT32_MAX * 65536) {
            TEST_ASSERT_EQUAL_INT64(INT32_MAX, r);
        } else if (p <= -(int64_t)INT32_MAX * 65536 - 32768) {
            TEST_ASSERT_EQUAL_INT64(-INT32_MAX, r);
        } else {
            /* round half up: r * 2^16 - p in (-2^15, 2^15] */
            int64_t d = r * 65536 - p;
            snprintf(msg, sizeof msg, "mul(%ld, %ld) = %ld", (long)a, (long)b, (long)r);
            TEST_ASSERT_TRUE_MESSAGE(d > -32768 && d <= 32768, msg);
        }
    }
}

/* round(n / d), ties away from zero, by C's truncating division */
static int64_t div_round_ref(int64_t n, int64_t d)
{
    int64_t q = n / d, rm = n % d;
    int64_t arm = rm < 0 ? -rm : rm, ad = d < 0 ? -d : d;
    if (2 * arm >= ad) q += ((n < 0) != (d < 0)) ? -1 : 1;
    return q;
}

static void test_scalar_div_is_exactly_rounded_and_saturates(void)
{
    for (int i = 0; i < 1000000; i++) {
        int32_t a = i & 1 ? rng_i32() : rng_logmag(), b = rng_logmag();
        if (b == 0) continue;
        int64_t ref = clamp_ref(div_round_ref((int64_t)a * 65536, b));
        int64_t r = nsm_div(a, b);
        if (r != ref) {
            snprintf(msg, sizeof msg, "div(%ld, %ld) = %ld, expected %ld", (long)a, (long)b, (long)r, (long)ref);
            TEST_FAIL_MESSAGE(msg);
        }
    }
    TEST_ASSERT_EQUAL_INT32(NSM_R(0.5), nsm_div(NSM_ONE, NSM_R(2.0)));
    TEST_ASSERT_EQUAL_INT32(1, nsm_div(1, NSM_R(2.0)));      /* 0.5 LSB: away from zero */
    TEST_ASSERT_EQUAL_INT32(-1, nsm_div(-1, NSM_R(2.0)));    /* -0.5 LSB: away from zero */
    TEST_ASSERT_EQUAL_INT32(NSM_REAL_MAX, nsm_div(NSM_REAL_MAX, 1));
    TEST_ASSERT_EQUAL_INT32(NSM_REAL_MIN, nsm_div(NSM_REAL_MAX, -1));
    TEST_ASSERT_EQUAL_INT32(NSM_REAL_MAX, nsm_div(NSM_REAL_MAX, NSM_R(0.5)));
    TEST_ASSERT_EQUAL_INT32(NSM_REAL_MIN, nsm_div(INT32_MIN, 1));
    TEST_ASSERT_EQUAL_INT32(NSM_REAL_MAX, nsm_div(INT32_MIN, -1));
    TEST_ASSERT_EQUAL_INT32(NSM_ONE, nsm_div(INT32_MIN, INT32_MIN));
    TEST_ASSERT_EQUAL_INT32(-NSM_ONE, nsm_div(NSM_REAL_MIN, NSM_REAL_MAX));
}
#else
static void test_scalar_float_arithmetic_is_plain_ieee(void)
{
    TEST_ASSERT_TRUE(nsm_add(1.5f, 2.25f) == 3.75f);
    TEST_ASSERT_TRUE(nsm_sub(1.5f, 2.25f) == -0.75f);
    TEST_ASSERT_TRUE(nsm_mul(1.5f, -2.0f) == -3.0f);
    TEST_ASSERT_TRUE(nsm_neg(2.0f) == -2.0f);
    TEST_ASSERT_TRUE(nsm_abs(-2.0f) == 2.0f);
    TEST_ASSERT_TRUE(nsm_from_int(-7) == -7.0f);
    for (int i = 0; i < 200000; i++) {
        float a = from_raw(rng_i32()), b = from_raw(rng_logmag());
        if (b == 0.0f) continue;
        TEST_ASSERT_TRUE(nsm_div(a, b) == a / b);
    }
}

static void test_scalar_div_overflow_clamps_to_real_max(void)
{
    TEST_ASSERT_TRUE(nsm_div(1.0e30f, 1.0e-30f) == NSM_REAL_MAX);
    TEST_ASSERT_TRUE(nsm_div(-1.0e30f, 1.0e-30f) == NSM_REAL_MIN);
    TEST_ASSERT_TRUE(nsm_div(1.0e30f, -1.0e-30f) == NSM_REAL_MIN);
    TEST_ASSERT_TRUE(nsm_is_finite(nsm_div(FLT_MAX, FLT_MIN)));
}
#endif

static void test_scalar_div_by_zero_saturates_with_sign_of_a(void)
{
    TEST_ASSERT_TRUE(nsm_div(NSM_ONE, 0) == NSM_REAL_MAX);
    TEST_ASSERT_TRUE(nsm_div(nsm_neg(NSM_ONE), 0) == NSM_REAL_MIN);
    TEST_ASSERT_TRUE(nsm_div(0, 0) == NSM_REAL_MAX);
    TEST_ASSERT_TRUE(nsm_div(NSM_REAL_MIN, 0) == NSM_REAL_MIN);
#if FIXED
    TEST_ASSERT_EQUAL_INT32(NSM_REAL_MIN, nsm_div(INT32_MIN, 0));
#endif
}

static void test_scalar_ldexp_scales_rounds_and_saturates(void)
{
    TEST_ASSERT_TRUE(nsm_ldexp(NSM_R(1.5), 3) == NSM_R(12.0));
    TEST_ASSERT_TRUE(nsm_ldexp(NSM_R(12.0), -3) == NSM_R(1.5));
    TEST_ASSERT_TRUE(nsm_ldexp(NSM_R(-12.0), -3) == NSM_R(-1.5));
    TEST_ASSERT_TRUE(nsm_ldexp(NSM_R(3.0), 0) == NSM_R(3.0));
#if FIXED
    TEST_ASSERT_EQUAL_INT32(NSM_REAL_MAX, nsm_ldexp(NSM_R(1.0), 15));
    TEST_ASSERT_EQUAL_INT32(NSM_REAL_MIN, nsm_ldexp(NSM_R(-1.0), 15));
    TEST_ASSERT_EQUAL_INT32(NSM_REAL_MAX, nsm_ldexp(1, 31));
    TEST_ASSERT_EQUAL_INT32(NSM_REAL_MAX, nsm_ldexp(1, 1000));
    TEST_ASSERT_EQUAL_INT32(NSM_REAL_MIN, nsm_ldexp(-1, 1000));
    TEST_ASSERT_EQUAL_INT32(0, nsm_ldexp(0, 1000));
    TEST_ASSERT_EQUAL_INT32(2, nsm_ldexp(3, -1));   /* 1.5 LSB -> 2 */
    TEST_ASSERT_EQUAL_INT32(-1, nsm_ldexp(-3, -1)); /* -1.5 LSB -> -1 (ties up) */
    TEST_ASSERT_EQUAL_INT32(1, nsm_ldexp(NSM_REAL_MAX, -31));
    TEST_ASSERT_EQUAL_INT32(0, nsm_ldexp(NSM_REAL_MAX, -32));
    TEST_ASSERT_EQUAL_INT32(0, nsm_ldexp(INT32_MIN, -32));
    TEST_ASSERT_EQUAL_INT32(0, nsm_ldexp(NSM_REAL_MAX, -40000));
    TEST_ASSERT_EQUAL_INT32(0, nsm_ldexp(NSM_REAL_MIN, -2147483647 - 1));
    for (int i = 0; i < 200000; i++) {
        int32_t a = rng_i32();
        int k = (int)(rng32() % 64u) - 32;
        double ref = ldexp((double)a, k);
        double r = (double)nsm_ldexp(a, k);
        if (ref >= 2147483647.0) {
            TEST_ASSERT_TRUE(r == 2147483647.0);
        } else if (ref <= -2147483647.0) {
            TEST_ASSERT_TRUE(r == -2147483647.0);
        } else {
            TEST_ASSERT_TRUE(r - ref <= 0.5 && r - ref > -0.5);
        }
    }
#else
    TEST_ASSERT_TRUE(nsm_ldexp(1.0f, 100) == 1.2676506e30f);
    TEST_ASSERT_TRUE(nsm_ldexp(1.0f, -140) > 0.0f);
#endif
}

static const nsm_real k_static_half = NSM_R(0.5);
static const nsm_real k_static_table[3] = {NSM_R(-1.25), NSM_R(0.1), NSM_R(1.0e6)};

static void test_scalar_nsm_r_is_a_static_constant_rounded_to_nearest(void)
{
    TEST_ASSERT_TRUE(k_static_half == nsm_div(NSM_ONE, nsm_from_int(2)));
    TEST_ASSERT_TRUE(k_static_table[0] == nsm_neg(nsm_add(NSM_ONE, nsm_ldexp(NSM_ONE, -2))));
#if FIXED
    TEST_ASSERT_EQUAL_INT32(6554, k_static_table[1]); /* 0.1 * 65536 = 6553.6 */
    TEST_ASSERT_EQUAL_INT32(NSM_REAL_MAX, k_static_table[2]);
    TEST_ASSERT_EQUAL_INT32(NSM_REAL_MIN, NSM_R(-1.0e9));
    TEST_ASSERT_EQUAL_INT32(NSM_REAL_MAX, NSM_R(32767.99999));
    TEST_ASSERT_EQUAL_INT32(-6554, NSM_R(-0.1));
    TEST_ASSERT_EQUAL_INT32(1, NSM_R(0.5 / 65536.0));   /* tie: away from zero */
    TEST_ASSERT_EQUAL_INT32(-1, NSM_R(-0.5 / 65536.0));
    TEST_ASSERT_EQUAL_INT32(205887, NSM_R(3.14159265358979));
#else
    TEST_ASSERT_TRUE(k_static_table[1] == 0.1f);
    TEST_ASSERT_TRUE(k_static_table[2] == 1.0e6f);
#endif
}

static void test_scalar_sgn_min_max_clamp_mac(void)
{
    TEST_ASSERT_TRUE(nsm_sgn(NSM_R(-3.0)) == nsm_neg(NSM_ONE));
    TEST_ASSERT_TRUE(nsm_sgn(0) == 0);
    TEST_ASSERT_TRUE(nsm_sgn(NSM_REAL_EPS) == NSM_ONE);
    TEST_ASSERT_TRUE(nsm_min(NSM_R(1.0), NSM_R(-2.0)) == NSM_R(-2.0));
    TEST_ASSERT_TRUE(nsm_max(NSM_R(1.0), NSM_R(-2.0)) == NSM_R(1.0));
    TEST_ASSERT_TRUE(nsm_clamp(NSM_R(5.0), NSM_R(-1.0), NSM_R(2.0)) == NSM_R(2.0));
    TEST_ASSERT_TRUE(nsm_clamp(NSM_R(-5.0), NSM_R(-1.0), NSM_R(2.0)) == NSM_R(-1.0));
    TEST_ASSERT_TRUE(nsm_clamp(NSM_R(0.5), NSM_R(-1.0), NSM_R(2.0)) == NSM_R(0.5));
    TEST_ASSERT_TRUE(nsm_mac(NSM_R(1.5), NSM_R(2.0), NSM_R(0.25)) == NSM_R(3.25));
#if FIXED
    TEST_ASSERT_EQUAL_INT32(NSM_REAL_MAX, nsm_mac(NSM_REAL_MAX, NSM_REAL_MAX, NSM_ONE));
    /* the product saturates first: 200 * 200 - 1 is NSM_REAL_MAX - 1, not 39999 */
    TEST_ASSERT_EQUAL_INT32(NSM_REAL_MAX - NSM_ONE, nsm_mac(NSM_R(200.0), NSM_R(200.0), -NSM_ONE));
#else
    TEST_ASSERT_TRUE(nsm_sgn(nanf("")) == 0.0f);
#endif
}

/* ======================= binary32 conversions ======================= */

/* Independent reference of nsm_from_f32_bits from the float's value. */
static void check_from_bits(uint32_t bits)
{
    float f = bits_to_float(bits);
    int ok = 1;
    nsm_real r = nsm_from_f32_bits(bits, &ok);
    if (isnan(f) || isinf(f)) {
        snprintf(msg, sizeof msg, "bits 0x%08lx: NaN/Inf not rejected", (unsigned long)bits);
        TEST_ASSERT_EQUAL_INT_MESSAGE(0, ok, msg);
        TEST_ASSERT_TRUE_MESSAGE(r == 0 && float_to_bits(nsm_to_float(r)) == 0u, msg);
        return;
    }
    snprintf(msg, sizeof msg, "bits 0x%08lx (%.9g)", (unsigned long)bits, (double)f);
    TEST_ASSERT_EQUAL_INT_MESSAGE(1, ok, msg);
#if FIXED
    double v = round((double)f * 65536.0); /* exact product; round(): ties away from zero */
    int64_t ref = v >= 2147483647.0 ? INT32_MAX : (v <= -2147483647.0 ? -INT32_MAX : (int64_t)v);
    TEST_ASSERT_EQUAL_INT64_MESSAGE(ref, r, msg);
#else
    TEST_ASSERT_EQUAL_HEX32_MESSAGE(bits, float_to_bits(r), msg);
#endif
}

static void test_scalar_from_f32_bits_matches_float_value_over_bit_patterns(void)
{
    /* a grid over all 2^32 patterns, random patterns, and every exponent near
     * the Q15.16 range with random mantissas */
    for (uint64_t b = 0; b <= UINT32_MAX; b += 65521u) check_from_bits((uint32_t)b);
    for (int i = 0; i < 300000; i++) check_from_bits(rng32());
    for (uint32_t e = 95; e <= 150; e++) {
        for (int i = 0; i < 4000; i++) {
            uint32_t man = i < 4 ? (uint32_t)(i == 0 ? 0u : (i == 1 ? 0x7FFFFFu : (i == 2 ? 1u : 0x400000u))) : (rng32() & 0x7FFFFFu);
            check_from_bits((e << 23) | man);
            check_from_bits(UINT32_C(0x80000000) | (e << 23) | man);
        }
    }
}

static void test_scalar_from_f32_bits_rejects_nan_and_inf_and_handles_edges(void)
{
    const float vals[] = {0.0f, -0.0f, 1.0f, -1.0f, 0.5f, FLT_MIN, -FLT_MIN, 1.0e-45f, -1.0e-45f, FLT_MAX, -FLT_MAX,
                          1.0e10f, -1.0e10f, 32767.0f, 32768.0f, -32768.0f, 32767.998f, 1.0f / 131072.0f,
                          -1.0f / 131072.0f, 1.0f / 131072.0f * 0.99999994f, 3.0f / 131072.0f, 1.0e-20f};
    for (size_t i = 0; i < sizeof vals / sizeof vals[0]; i++) check_from_bits(float_to_bits(vals[i]));
    const uint32_t specials[] = {0x7F800000u, 0xFF800000u, 0x7FC00000u, 0xFFC00000u, 0x7F800001u, 0x7FFFFFFFu,
                                 0xFFFFFFFFu, 0x00000001u, 0x807FFFFFu, 0x80000000u};
    for (size_t i = 0; i < sizeof specials / sizeof specials[0]; i++) check_from_bits(specials[i]);

    /* *ok is only ever cleared: one flag collects several conversions */
    int ok = 1;
    (void)nsm_from_f32_bits(float_to_bits(1.0f), &ok);
    (void)nsm_from_f32_bits(0x7FC00000u, &ok);
    (void)nsm_from_f32_bits(float_to_bits(2.0f), &ok);
    TEST_ASSERT_EQUAL_INT(0, ok);
    ok = 1;
#if FIXED
    TEST_ASSERT_TRUE(nsm_from_f32_bits(float_to_bits(1.0e10f), &ok) == NSM_REAL_MAX);
    TEST_ASSERT_TRUE(nsm_from_f32_bits(float_to_bits(-1.0e10f), &ok) == NSM_REAL_MIN);
#else
    TEST_ASSERT_TRUE(nsm_from_f32_bits(float_to_bits(1.0e10f), &ok) == 1.0e10f);
    TEST_ASSERT_TRUE(nsm_from_f32_bits(float_to_bits(-1.0e10f), &ok) == -1.0e10f);
#endif
    TEST_ASSERT_EQUAL_INT(1, ok);
    TEST_ASSERT_TRUE(nsm_from_f32_bits(0x7F800000u, NULL) == 0); /* NULL flag allowed */
#if FIXED
    TEST_ASSERT_EQUAL_INT32(0, nsm_from_f32_bits(0x00000001u, &ok)); /* denormal */
    TEST_ASSERT_EQUAL_INT32(0, nsm_from_f32_bits(0x80000000u, &ok)); /* -0 */
    TEST_ASSERT_EQUAL_INT32(1, nsm_from_f32_bits(float_to_bits(1.0f / 131072.0f), &ok)); /* tie away */
    TEST_ASSERT_EQUAL_INT32(-1, nsm_from_f32_bits(float_to_bits(-1.0f / 131072.0f), &ok));
    TEST_ASSERT_EQUAL_INT32(0, nsm_from_f32_bits(float_to_bits(0.99999994f / 131072.0f), &ok));
    TEST_ASSERT_EQUAL_INT32(NSM_REAL_MAX, nsm_from_f32_bits(float_to_bits(32768.0f), &ok));
    TEST_ASSERT_EQUAL_INT32(INT32_MAX - 127, nsm_from_f32_bits(float_to_bits(32767.998f), &ok));
    TEST_ASSERT_EQUAL_INT(1, ok);
#endif
}

/* Independent reference of nsm_to_f32_bits: the nearest float of the exact value. */
static void check_to_bits(int32_t raw)
{
#if FIXED
    float ref = (float)((double)raw / 65536.0); /* double exact; to float: nearest, ties to even */
    uint32_t got = nsm_to_f32_bits(raw);
    if (got != float_to_bits(ref)) {
        snprintf(msg, sizeof msg, "to_f32_bits(%ld) = 0x%08lx, expected 0x%08lx", (long)raw, (unsigned long)got,
                 (unsigned long)float_to_bits(ref));
        TEST_FAIL_MESSAGE(msg);
    }
#else
    float x = from_raw(raw);
    TEST_ASSERT_EQUAL_HEX32(float_to_bits(x), nsm_to_f32_bits(x));
#endif
}

static void test_scalar_to_f32_bits_is_nearest_float_ties_to_even(void)
{
    for (int32_t r = -(1 << 20); r <= (1 << 20); r++) check_to_bits(r);
    for (int64_t r = INT32_MIN; r <= INT32_MAX; r += 4093) check_to_bits((int32_t)r);
    for (int i = 0; i < 300000; i++) check_to_bits(rng_i32());
    for (int s = 0; s < 7; s++) { /* exact ties: 24 significant bits + a half, < 2^31 */
        for (int i = 0; i < 2000; i++) {
            int32_t m = (int32_t)((rng32() & 0x7FFFFFu) | 0x800000u);
            int32_t tie = (int32_t)(((int64_t)m * 2 + 1) << s);
            check_to_bits(tie);
            check_to_bits(-tie);
        }
    }
    const int32_t edges[] = {0, 1, -1, INT32_MAX, -INT32_MAX, INT32_MIN, 65536, -65536, 0x01000001, 0x01000003,
                             0x7FFFFF80, 0x7FFFFFC0, 0x7FFFFF40};
    for (size_t i = 0; i < sizeof edges / sizeof edges[0]; i++) check_to_bits(edges[i]);
#if FIXED
    TEST_ASSERT_EQUAL_HEX32(0x3F800000u, nsm_to_f32_bits(NSM_ONE));
    TEST_ASSERT_EQUAL_HEX32(0xC7000000u, nsm_to_f32_bits(INT32_MIN)); /* -32768.0f */
    TEST_ASSERT_EQUAL_HEX32(0x47000000u, nsm_to_f32_bits(INT32_MAX)); /* rounds up to 32768.0f */
    TEST_ASSERT_EQUAL_HEX32(0x37800000u, nsm_to_f32_bits(1));         /* 2^-16 */
#endif
}

static void test_scalar_f32_round_trip_and_float_helpers(void)
{
    for (int i = 0; i < 300000; i++) {
        int32_t raw = rng_range(-(1 << 24) + 1, (1 << 24) - 1); /* <= 24 significant bits: exact */
        nsm_real x = from_raw(raw);
        int ok = 1;
        TEST_ASSERT_TRUE(nsm_from_f32_bits(nsm_to_f32_bits(x), &ok) == x);
        TEST_ASSERT_TRUE(nsm_from_float(nsm_to_float(x)) == x);
        TEST_ASSERT_TRUE((double)nsm_to_float(x) == to_d(x));
    }
    TEST_ASSERT_TRUE(nsm_to_float(NSM_ONE) == 1.0f);
    TEST_ASSERT_TRUE(nsm_from_float(-2.5f) == NSM_R(-2.5));
#if FIXED
    TEST_ASSERT_EQUAL_INT32(NSM_REAL_MAX, nsm_from_float(INFINITY));
    TEST_ASSERT_EQUAL_INT32(NSM_REAL_MIN, nsm_from_float(-INFINITY));
    TEST_ASSERT_EQUAL_INT32(0, nsm_from_float(NAN));
    TEST_ASSERT_EQUAL_INT32(NSM_REAL_MAX, nsm_from_float(1.0e30f));
    TEST_ASSERT_EQUAL_INT32(6554, nsm_from_float(0.1f));
    for (int i = 0; i < 100000; i++) {
        float f = (float)((double)rng_i32() / 65536.0 * 1.25);
        double v = round((double)f * 65536.0);
        int64_t ref = v >= 2147483647.0 ? INT32_MAX : (v <= -2147483647.0 ? -INT32_MAX : (int64_t)v);
        TEST_ASSERT_EQUAL_INT64(ref, nsm_from_float(f));
    }
#endif
}

static void test_scalar_is_finite_rejects_nan_and_inf(void)
{
    TEST_ASSERT_EQUAL_INT(1, nsm_is_finite(0));
    TEST_ASSERT_EQUAL_INT(1, nsm_is_finite(NSM_REAL_MAX));
    TEST_ASSERT_EQUAL_INT(1, nsm_is_finite(NSM_REAL_MIN));
#if !FIXED
    TEST_ASSERT_EQUAL_INT(0, nsm_is_finite(INFINITY));
    TEST_ASSERT_EQUAL_INT(0, nsm_is_finite(-INFINITY));
    TEST_ASSERT_EQUAL_INT(0, nsm_is_finite(NAN));
    TEST_ASSERT_EQUAL_INT(0, nsm_is_finite(bits_to_float(0xFFC00001u)));
    TEST_ASSERT_EQUAL_INT(1, nsm_is_finite(FLT_MAX));
    TEST_ASSERT_EQUAL_INT(1, nsm_is_finite(-FLT_MAX));
    TEST_ASSERT_EQUAL_INT(1, nsm_is_finite(bits_to_float(1u))); /* denormal */
    TEST_ASSERT_EQUAL_INT(1, nsm_is_finite(-0.0f));
#else
    TEST_ASSERT_EQUAL_INT(1, nsm_is_finite(INT32_MIN));
#endif
}

static void test_scalar_to_scaled_int_rounds_half_away_and_clamps(void)
{
    TEST_ASSERT_EQUAL_INT32(2, nsm_to_scaled_int(NSM_R(1.5), NSM_ONE, -100, 100));
    TEST_ASSERT_EQUAL_INT32(-3, nsm_to_scaled_int(NSM_R(-2.5), NSM_ONE, -100, 100));
    TEST_ASSERT_EQUAL_INT32(1, nsm_to_scaled_int(NSM_R(0.25), NSM_R(2.0), -100, 100));
    TEST_ASSERT_EQUAL_INT32(-1, nsm_to_scaled_int(NSM_R(-0.25), NSM_R(2.0), -100, 100));
    TEST_ASSERT_EQUAL_INT32(12345, nsm_to_scaled_int(NSM_R(12.345), NSM_R(1000.0), -32768, 32767));
    TEST_ASSERT_EQUAL_INT32(32767, nsm_to_scaled_int(NSM_R(100.0), NSM_R(1000.0), -32768, 32767));
    TEST_ASSERT_EQUAL_INT32(-32768, nsm_to_scaled_int(NSM_R(-100.0), NSM_R(1000.0), -32768, 32767));
    TEST_ASSERT_EQUAL_INT32(0, nsm_to_scaled_int(NSM_R(-100.0), NSM_R(1000.0), 0, 65535));
#if FIXED
    /* (2^31 - 1)^2 / 2^32 = 2^30 - 1 + 2^-32 */
    TEST_ASSERT_EQUAL_INT32(1073741823, nsm_to_scaled_int(NSM_REAL_MAX, NSM_REAL_MAX, INT32_MIN, INT32_MAX));
    TEST_ASSERT_EQUAL_INT32(-1073741823, nsm_to_scaled_int(NSM_REAL_MIN, NSM_REAL_MAX, INT32_MIN, INT32_MAX));
    for (int i = 0; i < 300000; i++) {
        int32_t x = rng_i32(), k = rng_logmag();
        int64_t ref = div_round_ref((int64_t)x * k, INT64_C(1) << 32);
        ref = ref < -1000000 ? -1000000 : (ref > 1000000 ? 1000000 : ref);
        TEST_ASSERT_EQUAL_INT64(ref, nsm_to_scaled_int(x, k, -1000000, 1000000));
    }
#else
    TEST_ASSERT_EQUAL_INT32(7, nsm_to_scaled_int(NAN, 1.0f, 7, 9)); /* NaN: clamp of 0 */
    TEST_ASSERT_EQUAL_INT32(0, nsm_to_scaled_int(NAN, 1.0f, -9, 9));
    TEST_ASSERT_EQUAL_INT32(INT32_MAX, nsm_to_scaled_int(INFINITY, 1.0f, INT32_MIN, INT32_MAX));
    TEST_ASSERT_EQUAL_INT32(INT32_MIN, nsm_to_scaled_int(-1.0e20f, 1.0f, INT32_MIN, INT32_MAX));
    for (int i = 0; i < 300000; i++) {
        float x = (float)rng_range(-(1 << 22), 1 << 22) * 0.25f; /* products below exact in float */
        float k = (float)(1 << (rng32() % 8u));
        double ref = round((double)x * (double)k);
        TEST_ASSERT_EQUAL_INT32((int32_t)ref, nsm_to_scaled_int(x, k, INT32_MIN, INT32_MAX));
    }
#endif
}

/* ======================= accumulator format ======================= */

static double acc_d(nsm_acc a)
{
#if FIXED
    return (double)a / 4294967296.0;
#else
    return (double)a;
#endif
}

static void test_scalar_acc_sums_1000_increments_of_7p5e6_to_7p5e3(void)
{
    /* 7.5e-6 is half a Q15.16 LSB: summed in nsm_real it would be lost
     * entirely; nsm_acc keeps it. Rate 2^-7 /s (exact in both builds) times
     * dt = 960 us. The bound is 1000 * (half a Q31.32 LSB) for the fixed build
     * (each increment is rounded once; a constant increment rounds the same
     * way every time), 1000 * half an ulp of 7.5e-3 for float. */
    nsm_acc inc = nsm_acc_mul(NSM_R(0.0078125), nsm_acc_from_us(960));
    nsm_acc sum = nsm_acc_from_real(0);
    for (int i = 0; i < 1000; i++) sum = nsm_acc_add(sum, inc);
    double err = fabs(acc_d(sum) - 7.5e-3);
    double tol = FIXED ? 1000.0 * ldexp(1.0, -33) : 1000.0 * ldexp(1.0, -32);
    report_and_check("acc sum 1000", err, tol, 7.5e-3);
    printf("  measured acc increment error = %.3e\n", fabs(acc_d(inc) - 7.5e-6));
#if FIXED
    /* the same sum in Q15.16 is 0: why the accumulator exists */
    nsm_real r = 0;
    for (int i = 0; i < 1000; i++) r = nsm_add(r, nsm_acc_to_real(inc));
    TEST_ASSERT_EQUAL_INT32(0, r);
#endif
}

static void test_scalar_acc_from_us_rounds_to_nearest(void)
{
    const uint32_t us[] = {0u, 1u, 2u, 960u, 1000u, 999999u, 1000000u, 2500000u, 123456789u, UINT32_MAX};
    for (size_t i = 0; i < sizeof us / sizeof us[0]; i++) {
        double exact = (double)us[i] * 1e-6;
#if FIXED
        double e = fabs((double)nsm_acc_from_us(us[i]) - exact * 4294967296.0);
        snprintf(msg, sizeof msg, "acc_from_us(%lu): error %.4f LSB", (unsigned long)us[i], e);
        TEST_ASSERT_TRUE_MESSAGE(e <= 0.5 + 1e-3, msg);
#else
        TEST_ASSERT_TRUE(fabs((double)nsm_acc_from_us(us[i]) - exact) <= exact * 1.2e-7);
#endif
    }
#if FIXED
    TEST_ASSERT_EQUAL_INT64(INT64_C(4294967296), nsm_acc_from_us(1000000u));
    TEST_ASSERT_EQUAL_INT64(INT64_C(4294967), nsm_acc_from_us(1000u));
#endif
}

static void test_scalar_acc_to_real_rounds_and_saturates(void)
{
    for (int i = 0; i < 200000; i++) {
        nsm_real x = from_raw(rng_i32());
        TEST_ASSERT_TRUE(nsm_acc_to_real(nsm_acc_from_real(x)) == x || x == from_raw(INT32_MIN));
    }
#if FIXED
    TEST_ASSERT_EQUAL_INT64(INT64_C(65536) * 65536, nsm_acc_from_real(NSM_ONE));
    TEST_ASSERT_EQUAL_INT32(1, nsm_acc_to_real(INT64_C(32768)));   /* 0.5 LSB: ties up */
    TEST_ASSERT_EQUAL_INT32(0, nsm_acc_to_real(INT64_C(32767)));
    TEST_ASSERT_EQUAL_INT32(0, nsm_acc_to_real(INT64_C(-32768)));  /* -0.5 LSB: ties up */
    TEST_ASSERT_EQUAL_INT32(-1, nsm_acc_to_real(INT64_C(-32769)));
    TEST_ASSERT_EQUAL_INT32(NSM_REAL_MAX, nsm_acc_to_real(NSM_ACC_MAX));
    TEST_ASSERT_EQUAL_INT32(NSM_REAL_MIN, nsm_acc_to_real(NSM_ACC_MIN));
    TEST_ASSERT_EQUAL_INT32(NSM_REAL_MIN, nsm_acc_to_real(INT64_MIN));
    TEST_ASSERT_EQUAL_INT32(NSM_REAL_MAX, nsm_acc_to_real((int64_t)INT32_MAX * 65536 + 1));
    TEST_ASSERT_EQUAL_INT32(NSM_REAL_MIN, nsm_acc_to_real(-(int64_t)INT32_MAX * 65536 - 1));
    TEST_ASSERT_EQUAL_INT32(NSM_REAL_MIN, nsm_acc_to_real(nsm_acc_from_real(INT32_MIN)));
#endif
}

static void test_scalar_acc_scale_matches_exact_product(void)
{
#if FIXED
    for (int i = 0; i < 500000; i++) {
        int64_t a = (int64_t)(rng64() >> (1u + rng32() % 63u)); /* [0, 2^63) */
        a = (rng32() & 1u) ? -a : a;
        int32_t k = i & 1 ? rng_i32() : rng_logmag();
        int64_t r = nsm_acc_scale(a, k);
        double exact = (double)a * (double)k / 65536.0;
        if (exact >= 9.2233720368547758e18) {
            TEST_ASSERT_EQUAL_INT64(NSM_ACC_MAX, r);
        } else if (exact <= -9.2233720368547758e18) {
            TEST_ASSERT_EQUAL_INT64(NSM_ACC_MIN, r);
        } else if ((a < (INT64_C(1) << 40) && a > -(INT64_C(1) << 40)) && (k < (1 << 22) && k > -(1 << 22))) {
            /* product exact in int64: round half up <=> r * 2^16 - p in (-2^15, 2^15] */
            int64_t d = r * 65536 - a * k;
            TEST_ASSERT_TRUE(d > -32768 && d <= 32768);
        } else {
            TEST_ASSERT_TRUE(fabs((double)r - exact) <= 0.5 + fabs(exact) * 0x1p-51);
        }
    }
    /* leakage / decay factor applied repeatedly */
    nsm_acc w = nsm_acc_from_real(NSM_R(100.0));
    for (int i = 0; i < 1000; i++) w = nsm_acc_scale(w, NSM_R(0.999));
    double k_q = (double)NSM_R(0.999) / 65536.0;
    double e = fabs(acc_d(w) - 100.0 * pow(k_q, 1000.0));
    report_and_check("acc decay", e, 1000.0 * ldexp(1.0, -32), 100.0);
#else
    nsm_acc w = 100.0f;
    for (int i = 0; i < 1000; i++) w = nsm_acc_scale(w, 0.999f);
    double e = fabs(acc_d(w) - 100.0 * pow((double)0.999f, 1000.0));
    report_and_check("acc decay", e, 1e-4, 100.0);
#endif
}

static void test_scalar_acc_mul_and_add_saturate(void)
{
#if FIXED
    /* the longest dt from microseconds (4295 s) times the largest rate does not overflow */
    double big = (double)INT32_MAX * (double)nsm_acc_from_us(UINT32_MAX) / 65536.0;
    TEST_ASSERT_TRUE(fabs((double)nsm_acc_mul(NSM_REAL_MAX, nsm_acc_from_us(UINT32_MAX)) - big) <= big * 1e-15);
    TEST_ASSERT_EQUAL_INT64(NSM_ACC_MAX, nsm_acc_mul(NSM_R(2.0), NSM_ACC_MAX));
    TEST_ASSERT_EQUAL_INT64(NSM_ACC_MIN, nsm_acc_mul(NSM_REAL_MIN, NSM_ACC_MAX / 2));
    TEST_ASSERT_EQUAL_INT64(NSM_ACC_MAX, nsm_acc_mul(NSM_REAL_MIN, NSM_ACC_MIN));
    TEST_ASSERT_EQUAL_INT64(NSM_ACC_MAX, nsm_acc_scale(NSM_ACC_MAX, NSM_R(2.0)));
    TEST_ASSERT_EQUAL_INT64(NSM_ACC_MAX, nsm_acc_scale(INT64_MIN, NSM_REAL_MIN));
    TEST_ASSERT_EQUAL_INT64(NSM_ACC_MIN, nsm_acc_scale(NSM_ACC_MAX, NSM_REAL_MIN));
    TEST_ASSERT_EQUAL_INT64(NSM_ACC_MAX, nsm_acc_scale(NSM_ACC_MAX, NSM_ONE));
    TEST_ASSERT_EQUAL_INT64(-NSM_ACC_MAX, nsm_acc_scale(NSM_ACC_MAX, -NSM_ONE));
    TEST_ASSERT_EQUAL_INT64(INT64_C(100) * 65536 * 65536 * 1000,
                            nsm_acc_mul(NSM_R(100.0), nsm_acc_from_us(1000000u) * 1000)); /* 1000 s */
    TEST_ASSERT_EQUAL_INT64(NSM_ACC_MAX, nsm_acc_add(NSM_ACC_MAX, 1));
    TEST_ASSERT_EQUAL_INT64(NSM_ACC_MIN, nsm_acc_add(NSM_ACC_MIN, -1));
    TEST_ASSERT_EQUAL_INT64(NSM_ACC_MIN, nsm_acc_add(INT64_MIN, INT64_MIN));
    TEST_ASSERT_EQUAL_INT64(0, nsm_acc_add(NSM_ACC_MAX, NSM_ACC_MIN));
    TEST_ASSERT_EQUAL_INT64(-1, nsm_acc_add(NSM_ACC_MAX, INT64_MIN));
#else
    TEST_ASSERT_TRUE(nsm_acc_mul(2.0f, 0.5f) == 1.0f);
    TEST_ASSERT_TRUE(nsm_acc_add(0.25f, 0.5f) == 0.75f);
#endif
    TEST_ASSERT_TRUE(nsm_acc_to_real(nsm_acc_mul(NSM_R(10.0), nsm_acc_from_us(1000000u))) == NSM_R(10.0));
}

static void test_scalar_udiv64_32_matches_64_bit_division(void)
{
    /* the long division with 32-bit digits against the compiler's 64-bit division */
    static const uint32_t ds[] = {1u, 2u, 3u, 0xFFFFu, 0x10000u, 0x10001u, 0x7FFFFFFFu, 0x80000000u, 0x80000001u,
                                  0xFFFFFFFEu, 0xFFFFFFFFu, 2500000u, 1000000u};
    for (unsigned i = 0; i < sizeof ds / sizeof ds[0]; i++) {
        uint32_t d = ds[i];
        uint64_t top = ((uint64_t)d << 32) - 1u; /* largest n whose quotient fits */
        uint64_t ns[] = {0u, 1u, d - 1u, d, top, top - d + 1u, (uint64_t)(d - 1u) << 32, top / 3u};
        for (unsigned k = 0; k < sizeof ns / sizeof ns[0]; k++) {
            TEST_ASSERT_EQUAL_UINT32((uint32_t)(ns[k] / d), nsm_udiv64_32(ns[k], d));
        }
        TEST_ASSERT_EQUAL_UINT32(UINT32_MAX, nsm_udiv64_32(top + 1u, d)); /* quotient 2^32: does not fit */
    }
    TEST_ASSERT_EQUAL_UINT32(UINT32_MAX, nsm_udiv64_32(5u, 0u));
    for (int i = 0; i < 1000000; i++) {
        uint32_t d = (uint32_t)(rng64() >> (rng32() % 32u));
        if (d == 0u) d = 1u;
        uint64_t n = rng64();
        if ((n >> 32) >= d) n = ((n >> 32) % d) << 32 | (uint32_t)n; /* keep the quotient within 32 bits */
        uint32_t q = nsm_udiv64_32(n, d);
        if (q != (uint32_t)(n / d)) TEST_FAIL_MESSAGE("nsm_udiv64_32 differs from n / d");
    }
}

#if FIXED
/* the two-comparison forms the fast paths replace */
static int32_t sat64_plain(int64_t v) { return v > INT32_MAX ? NSM_REAL_MAX : (v < -INT32_MAX ? NSM_REAL_MIN : (int32_t)v); }
static int64_t acc_add_plain(int64_t a, int64_t b)
{
    if (b > 0 && a > INT64_MAX - b) return NSM_ACC_MAX;
    if (b < 0 && a < -INT64_MAX - b) return NSM_ACC_MIN;
    return a + b;
}
#endif

static void test_scalar_fast_paths_match_plain_64_bit_forms(void)
{
#if FIXED
    /* nsm_mul, nsm_acc_to_real, nsm_acc_scale and nsm_acc_mul take 32-bit fast
     * paths; here against the plain 64-bit forms (round half up, then saturate) */
    for (int i = 0; i < 2000000; i++) {
        int32_t a = i % 3 ? rng_i32() : rng_logmag(), b = i % 5 ? rng_logmag() : rng_i32();
        int64_t p = ((int64_t)a * b + 32768) >> 16;
        int32_t want = p > INT32_MAX ? NSM_REAL_MAX : (p < -INT32_MAX ? NSM_REAL_MIN : (int32_t)p);
        if (nsm_mul(a, b) != want) TEST_FAIL_MESSAGE("nsm_mul");
        int64_t w = (int64_t)(rng64() >> (rng32() % 64u));
        w = (rng32() & 1u) ? -w : w;
        int64_t hi_lim = (int64_t)NSM_REAL_MAX * 65536, lo_lim = (int64_t)NSM_REAL_MIN * 65536;
        int32_t want_r = w > hi_lim ? NSM_REAL_MAX : (w < lo_lim ? NSM_REAL_MIN : (int32_t)((w + 32768) >> 16));
        if (nsm_acc_to_real(w) != want_r) TEST_FAIL_MESSAGE("nsm_acc_to_real");
        uint32_t dt = rng32() >> (rng32() % 32u); /* dt_s < 1 s */
        int64_t want_m = ((int64_t)a * (int64_t)dt + 32768) >> 16;
        if (nsm_acc_mul(a, (nsm_acc)dt) != want_m) TEST_FAIL_MESSAGE("nsm_acc_mul");
        /* nsm_add / nsm_sub (32-bit overflow flag) and nsm_acc_add / nsm_acc_sub (high-word sign test) */
        if (nsm_add(a, b) != sat64_plain((int64_t)a + b)) TEST_FAIL_MESSAGE("nsm_add");
        if (nsm_sub(a, b) != sat64_plain((int64_t)a - b)) TEST_FAIL_MESSAGE("nsm_sub");
        int64_t v = (int64_t)(rng64() >> (rng32() % 64u));
        v = (rng32() & 1u) ? -v : v;
        if (nsm_acc_add(w, v) != acc_add_plain(w, v)) TEST_FAIL_MESSAGE("nsm_acc_add");
        if (nsm_acc_sub(w, v) != acc_add_plain(w, v == INT64_MIN ? INT64_MAX : -v)) TEST_FAIL_MESSAGE("nsm_acc_sub");
        /* a Q2.30 unit (a sine or cosine) times a real, and to a real: the accumulator forms, bit for bit */
        nsm_unit u = (int32_t)(rng32() % (2u * 1073741824u + 1u)) - 1073741824;
        if (i % 7 == 0) u = (i & 8) ? 1073741824 : -1073741824;
        if (nsm_acc_scale_unit(u, b) != nsm_acc_scale(nsm_acc_from_unit(u), b)) TEST_FAIL_MESSAGE("nsm_acc_scale_unit");
        if (nsm_real_from_unit(u) != nsm_acc_to_real(nsm_acc_from_unit(u))) TEST_FAIL_MESSAGE("nsm_real_from_unit");
    }
    for (int i = 0; i < 20000; i++) { /* nsm_sincos_acc is nsm_acc_from_unit of nsm_sincos_unit */
        nsm_acc x = (nsm_acc)(int64_t)(rng64() >> (rng32() % 64u)) * ((rng32() & 1u) ? -1 : 1);
        nsm_unit su, cu;
        nsm_acc sa, ca;
        nsm_sincos_unit(x, &su, &cu);
        nsm_sincos_acc(x, &sa, &ca);
        if (sa != nsm_acc_from_unit(su) || ca != nsm_acc_from_unit(cu) || su > 1073741824 || su < -1073741824)
            TEST_FAIL_MESSAGE("nsm_sincos_unit");
    }
    TEST_ASSERT_EQUAL_INT32(NSM_REAL_MIN, nsm_add(-INT32_MAX, -1)); /* exactly INT32_MIN: outside the range */
    TEST_ASSERT_EQUAL_INT32(NSM_REAL_MIN, nsm_sub(-1, INT32_MAX));
    TEST_ASSERT_EQUAL_INT32(NSM_REAL_MAX, nsm_add(INT32_MAX, 1));
    TEST_ASSERT_EQUAL_INT32(NSM_REAL_MAX, nsm_sub(0, INT32_MIN));
    TEST_ASSERT_EQUAL_INT32(NSM_REAL_MIN, nsm_sub(-2, INT32_MAX));
    TEST_ASSERT_TRUE(nsm_acc_add(INT64_MIN, 0) == INT64_MIN); /* b = 0: a itself, as the plain form */
    TEST_ASSERT_TRUE(nsm_acc_add(-INT64_MAX, -1) == NSM_ACC_MIN);
    TEST_ASSERT_TRUE(nsm_acc_add(INT64_MIN, -1) == NSM_ACC_MIN);
    TEST_ASSERT_TRUE(nsm_acc_add(INT64_MAX, 1) == NSM_ACC_MAX);
    TEST_ASSERT_TRUE(nsm_acc_add(INT64_MAX, INT64_MAX) == NSM_ACC_MAX);
    TEST_ASSERT_TRUE(nsm_acc_add(INT64_MAX, INT64_MIN) == -1);
    TEST_ASSERT_TRUE(nsm_acc_sub(0, INT64_MIN) == NSM_ACC_MAX);
    /* the boundaries of the fast paths */
    TEST_ASSERT_EQUAL_INT32(NSM_REAL_MIN, nsm_mul(INT32_MIN, NSM_ONE)); /* raw INT32_MIN: never returned */
    TEST_ASSERT_EQUAL_INT32(NSM_REAL_MAX, nsm_mul(NSM_R(32767.0), NSM_R(2.0)));
    TEST_ASSERT_EQUAL_INT32(NSM_REAL_MIN, nsm_mul(NSM_R(-16384.0), NSM_R(2.0))); /* -2^31: outside the range */
    TEST_ASSERT_EQUAL_INT32(-INT32_MAX, nsm_mul(-INT32_MAX, NSM_ONE));
    TEST_ASSERT_EQUAL_INT32(32767 * 65536, nsm_acc_to_real(((int64_t)32766 << 32) + INT64_C(0xFFFFFFFF))); /* rounds up */
    TEST_ASSERT_EQUAL_INT32(32767 * 65536, nsm_acc_to_real((int64_t)32767 << 32)); /* first slow-path value */
    TEST_ASSERT_EQUAL_INT32(NSM_REAL_MAX, nsm_acc_to_real(((int64_t)32768 << 32) - 1));
    TEST_ASSERT_EQUAL_INT32(NSM_REAL_MIN, nsm_acc_to_real(-((int64_t)32768 << 32)));
    TEST_ASSERT_EQUAL_INT64(((int64_t)NSM_REAL_MAX * 4294967295 + 32768) >> 16, nsm_acc_mul(NSM_REAL_MAX, 4294967295));
    TEST_ASSERT_EQUAL_INT64(nsm_acc_scale((nsm_acc)1 << 32, NSM_R(3.0)), nsm_acc_mul(NSM_R(3.0), (nsm_acc)1 << 32));
#else
    TEST_ASSERT_TRUE(nsm_mul(3.0f, 0.5f) == 1.5f);
    /* nsm_ldexp multiplies by 2^k for -126 <= k <= 127: bit for bit libm's ldexpf, over- and underflow
     * (denormal results) included */
    for (int i = 0; i < 1000000; i++) {
        uint32_t bits = rng32();
        float a;
        memcpy(&a, &bits, sizeof a);
        int k = (int)(rng32() % 321u) - 160;
        float got = nsm_ldexp(a, k), want = ldexpf(a, k);
        if (a != a) continue; /* NaN: any NaN */
        if (memcmp(&got, &want, sizeof got) != 0) TEST_FAIL_MESSAGE("nsm_ldexp differs from ldexpf");
    }
#endif
}

static void test_scalar_variant_name_matches_build(void)
{
    TEST_ASSERT_EQUAL_STRING(FIXED ? "fixed-q16" : "float", NSM_VARIANT_NAME);
}

int main(void)
{
    UNITY_BEGIN();
    printf("scalar variant: %s\n", NSM_VARIANT_NAME);
    RUN_TEST(test_scalar_udiv64_32_matches_64_bit_division);
    RUN_TEST(test_scalar_fast_paths_match_plain_64_bit_forms);
    RUN_TEST(test_scalar_sin_error_below_tolerance_over_full_range);
    RUN_TEST(test_scalar_cos_error_below_tolerance_over_full_range);
    RUN_TEST(test_scalar_sin_cos_exact_at_zero_and_bounded_by_one);
    RUN_TEST(test_scalar_tanh_error_below_1e4_over_full_range);
    RUN_TEST(test_scalar_tanh_is_odd_and_saturates_to_one);
    RUN_TEST(test_scalar_exp_neg_error_below_4e5_on_minus20_to_0);
    RUN_TEST(test_scalar_exp_neg_is_monotonic_and_one_for_positive_input);
    RUN_TEST(test_scalar_sqrt_error_within_2_lsb_over_full_range);
#if FIXED
    RUN_TEST(test_scalar_sqrt_is_correctly_rounded);
#endif
    RUN_TEST(test_scalar_wrap_pi_is_congruent_and_in_range);
    RUN_TEST(test_scalar_wrap_pi_keeps_in_range_values_unchanged);
#if FIXED
    RUN_TEST(test_scalar_add_sub_saturate_at_edges);
    RUN_TEST(test_scalar_neg_abs_from_int_never_overflow);
    RUN_TEST(test_scalar_mul_rounds_to_nearest_and_saturates);
    RUN_TEST(test_scalar_div_is_exactly_rounded_and_saturates);
#else
    RUN_TEST(test_scalar_float_arithmetic_is_plain_ieee);
    RUN_TEST(test_scalar_div_overflow_clamps_to_real_max);
#endif
    RUN_TEST(test_scalar_div_by_zero_saturates_with_sign_of_a);
    RUN_TEST(test_scalar_ldexp_scales_rounds_and_saturates);
    RUN_TEST(test_scalar_nsm_r_is_a_static_constant_rounded_to_nearest);
    RUN_TEST(test_scalar_sgn_min_max_clamp_mac);
    RUN_TEST(test_scalar_from_f32_bits_matches_float_value_over_bit_patterns);
    RUN_TEST(test_scalar_from_f32_bits_rejects_nan_and_inf_and_handles_edges);
    RUN_TEST(test_scalar_to_f32_bits_is_nearest_float_ties_to_even);
    RUN_TEST(test_scalar_f32_round_trip_and_float_helpers);
    RUN_TEST(test_scalar_is_finite_rejects_nan_and_inf);
    RUN_TEST(test_scalar_to_scaled_int_rounds_half_away_and_clamps);
    RUN_TEST(test_scalar_acc_sums_1000_increments_of_7p5e6_to_7p5e3);
    RUN_TEST(test_scalar_acc_from_us_rounds_to_nearest);
    RUN_TEST(test_scalar_acc_to_real_rounds_and_saturates);
    RUN_TEST(test_scalar_acc_scale_matches_exact_product);
    RUN_TEST(test_scalar_acc_mul_and_add_saturate);
    RUN_TEST(test_scalar_variant_name_matches_build);
    int failures = UNITY_END();
    printf("%u passed, %u failed\n", (unsigned)(Unity.NumberOfTests - Unity.TestFailures - Unity.TestIgnores),
           (unsigned)Unity.TestFailures);
    return failures == 0 ? 0 : 1;
}
