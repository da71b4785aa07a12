/**
 * @file nsm_scalar.c
 * Non-inline scalar operations for both builds. Algorithms, error bounds and
 * their measurements: docs/fixed-point.md.
 */
#include "nsm_scalar.h"

#include <string.h>

/* number of leading zeros of x != 0 */
static int nlz32(uint32_t x)
{
#if defined(__GNUC__)
    return __builtin_clz(x); /* one CLZ on Cortex-M3/M4 (gcc and clang define __GNUC__) */
#else
    int n = 0;
    if (x <= 0x0000FFFFu) { n += 16; x <<= 16; }
    if (x <= 0x00FFFFFFu) { n += 8; x <<= 8; }
    if (x <= 0x0FFFFFFFu) { n += 4; x <<= 4; }
    if (x <= 0x3FFFFFFFu) { n += 2; x <<= 2; }
    if (x <= 0x7FFFFFFFu) { n += 1; }
    return n;
#endif
}

/* One 16-bit quotient digit of the long division below: q = un / vn1, corrected
 * (at most twice, Knuth's theorem B) so that q * v <= (un << 16 | lo). */
static uint32_t quotient_digit(uint32_t un, uint32_t lo, uint32_t vn1, uint32_t vn0)
{
    uint32_t q = un / vn1;
    uint32_t rhat = un - q * vn1;
    for (int k = 0; k < 2; k++) {
        if (!(q >= 65536u || q * vn0 > ((rhat << 16) | lo))) break;
        q--;
        rhat += vn1;
        if (rhat >= 65536u) break;
    }
    return q;
}

uint32_t nsm_udiv64_32(uint64_t n, uint32_t d)
{
    /* Hacker's Delight, divlu: normalise d, then two base-2^16 digits */
    uint32_t u1 = (uint32_t)(n >> 32), u0 = (uint32_t)n;
    if (d == 0u || u1 >= d) return UINT32_MAX;
    if (u1 == 0u) return u0 / d; /* n < 2^32: one UDIV, the same floor */
    int s = nlz32(d);
    uint32_t v = d << s;
    uint32_t vn1 = v >> 16, vn0 = v & 0xFFFFu;
    uint32_t un32 = s == 0 ? u1 : (u1 << s) | (u0 >> (32 - s));
    uint32_t un10 = u0 << s;
    uint32_t un1 = un10 >> 16, un0 = un10 & 0xFFFFu;
    uint32_t q1 = quotient_digit(un32, un1, vn1, vn0);
    uint32_t un21 = (un32 << 16) + un1 - q1 * v; /* modulo 2^32: the true value is < v */
    uint32_t q0 = quotient_digit(un21, un0, vn1, vn0);
    return (q1 << 16) + q0;
}

#if defined(NSM_FIXED) && NSM_FIXED

/* ------------------------------------------------------------------------
 * Fixed-point build: integer only, no float or double at run time.
 * ------------------------------------------------------------------------ */

/* 2^16 / (2*pi) = RAD2TURN_HI + RAD2TURN_LO / 2^32 turns per Q15.16 LSB.
 * The split keeps the 2^-32-turn phase exact to < 1 unit for every input:
 * the low part's rounding (<= 2^-33) times |x| <= 2^31 is below 0.25 unit. */
#define RAD2TURN_HI 10430
#define RAD2TURN_LO INT64_C(1625002897)
/* 2*pi * 2^29 (Q29), for the phase back to radians. */
#define TWO_PI_Q29 INT64_C(3373259426)
/* log2(e) * 2^31 (unsigned Q1.31). */
#define LOG2E_Q31 UINT64_C(3098164009)

/* Polynomial coefficients in Q30 (value * 2^30). Fitted minimax (Lawson
 * iteration) on the stated interval with t, f in units given below; the fit
 * error is listed beside each, before quantisation of the coefficients. */
/* sin(pi/2 * t) ~ t * (S1 + S3 t^2 + S5 t^4), |t| <= 1/2: 5.6e-7 */
#define S1 INT32_C(1686621276)
#define S3 INT32_C(-693327970)
#define S5 INT32_C(83394729)
/* cos(pi/2 * t) ~ C0 + C2 t^2 + C4 t^4 + C6 t^6, |t| <= 1/2: 2.8e-8 */
#define C0 INT32_C(1073741794)
#define C2 INT32_C(-1324672083)
#define C4 INT32_C(272299476)
#define C6 INT32_C(-21913314)
/* 2^-f ~ E0 + E1 f + ... + E5 f^5, 0 <= f < 1: 5.4e-8 */
#define E0 INT32_C(1073741767)
#define E1 INT32_C(-744256916)
#define E2 INT32_C(257891330)
#define E3 INT32_C(-59379090)
#define E4 INT32_C(9891919)
#define E5 INT32_C(-1018155)

/* Q30 product, rounded. Callers keep |a * b| < 2^61 (values below 2). */
static int32_t mul_q30(int32_t a, int32_t b)
{
    /* (a b + 2^29) >> 30 from the two words of one SMULL, the rounding half added with its carry (as nsm_mul) */
    int64_t ab = (int64_t)a * b;
    uint32_t lo = (uint32_t)ab + (UINT32_C(1) << 29);
    uint32_t hi = (uint32_t)(ab >> 32) + (lo < (UINT32_C(1) << 29) ? 1u : 0u); /* modulo 2^32 */
    return (int32_t)((hi << 2) | (lo >> 30)); /* |result| < 2^31: the modulo conversion is exact */
}

/* Angle in Q15.16 rad -> phase in units of 2^-32 turn, modulo one turn.
 * Unsigned arithmetic does the modulo for free (well-defined wrap). */
static uint32_t phase_of(nsm_real x)
{
    int64_t hi = (int64_t)x * RAD2TURN_HI;
    int64_t lo = ((int64_t)x * RAD2TURN_LO + (INT64_C(1) << 31)) >> 32;
    return (uint32_t)(uint64_t)(hi + lo);
}

/* sin(2*pi * phase / 2^32) in Q30 (|v| <= 2^30). */
static int32_t sin_of_phase_q30(uint32_t phase)
{
    /* quadrant nearest to the phase, t in [-1/2, 1/2) quadrant in Q30 */
    uint32_t p = phase + (UINT32_C(1) << 29);
    uint32_t quad = p >> 30;
    int32_t t = (int32_t)(p & UINT32_C(0x3FFFFFFF)) - (INT32_C(1) << 29);
    int32_t u = mul_q30(t, t);
    int32_t v;
    if (quad & 1u) {
        v = mul_q30(mul_q30(mul_q30(C6, u) + C4, u) + C2, u) + C0;
    } else {
        v = mul_q30(mul_q30(mul_q30(S5, u) + S3, u) + S1, t);
    }
    return (quad & 2u) ? -v : v;
}

/* sin(2*pi * phase / 2^32) in Q15.16. */
static nsm_real sin_of_phase(uint32_t phase)
{
    /* |v| <= 2^30: Q30 -> Q16 with rounding */
    return (nsm_real)((sin_of_phase_q30(phase) + (INT32_C(1) << 13)) >> 14);
}

/* Wide angle (Q31.32 rad) -> phase in units of 2^-32 turn, modulo one turn.
 * x = hi * 2^32 + lo; phase = x / (2*pi) = hi * K + lo * K / 2^32 with
 * K = 2^32 / (2*pi) = K_INT + K_FRAC / 2^32. |hi| is limited to 2^24 rad
 * (beyond, the angle saturates: no physical joint gets there). */
#define K_INT INT64_C(683565275)
#define K_FRAC INT64_C(2475754826)
static uint32_t phase_of_acc(nsm_acc x)
{
    int64_t hi = x >> 32; /* floor */
    uint32_t lo = (uint32_t)x;
    if (hi > (INT64_C(1) << 24)) hi = INT64_C(1) << 24;
    if (hi < -(INT64_C(1) << 24)) hi = -(INT64_C(1) << 24);
    int64_t ph = hi * K_INT + ((hi * K_FRAC) >> 32);                       /* |.| < 2^54 */
    int64_t pl = (int64_t)(((uint64_t)lo * (uint64_t)K_INT + (((uint64_t)lo * (uint64_t)K_FRAC) >> 32) +
                            (UINT64_C(1) << 31)) >> 32);                     /* < 2^30 */
    return (uint32_t)(uint64_t)(ph + pl);
}

nsm_acc nsm_sin_acc(nsm_acc x_rad) { return (nsm_acc)sin_of_phase_q30(phase_of_acc(x_rad)) * 4; }

void nsm_sincos_unit(nsm_acc x_rad, nsm_unit *s, nsm_unit *c)
{
    uint32_t ph = phase_of_acc(x_rad);
    *s = sin_of_phase_q30(ph);
    *c = sin_of_phase_q30(ph + (UINT32_C(1) << 30));
}

void nsm_sincos_acc(nsm_acc x_rad, nsm_acc *s, nsm_acc *c)
{
    nsm_unit su, cu;
    nsm_sincos_unit(x_rad, &su, &cu);
    *s = nsm_acc_from_unit(su);
    *c = nsm_acc_from_unit(cu);
}

nsm_acc nsm_cos_acc(nsm_acc x_rad)
{
    return (nsm_acc)sin_of_phase_q30(phase_of_acc(x_rad) + (UINT32_C(1) << 30)) * 4;
}

nsm_real nsm_sin(nsm_real x_rad) { return sin_of_phase(phase_of(x_rad)); }

nsm_real nsm_cos(nsm_real x_rad) { return sin_of_phase(phase_of(x_rad) + (UINT32_C(1) << 30)); }

nsm_real nsm_wrap_pi(nsm_real x_rad)
{
    uint32_t ph = phase_of(x_rad);
    /* signed phase in [-2^31, 2^31) turn units, without an implementation-
     * defined unsigned-to-signed conversion */
    int64_t s = ph >= (UINT32_C(1) << 31) ? (int64_t)ph - (INT64_C(1) << 32) : (int64_t)ph;
    /* s * 2*pi / 2^16 in Q16; |s * TWO_PI_Q29| < 2^62.7 */
    return (nsm_real)((s * TWO_PI_Q29 + (INT64_C(1) << 44)) >> 45);
}

/* exp(-y) for y >= 0 in Q15.16, result in Q30 (rounded). */
static uint32_t exp_neg_q30(uint32_t y)
{
    /* exp(-y) = 2^-(n + f) with n + f = y * log2(e), computed in Q47 */
    uint64_t z = (uint64_t)y * LOG2E_Q31; /* < 2^63 */
    uint64_t n = z >> 47;
    if (n >= 32u) return 0; /* 2^-32 < 2^-31 = half an LSB of Q30 */
    int32_t f = (int32_t)((z >> 17) & UINT64_C(0x3FFFFFFF));
    int32_t p = mul_q30(mul_q30(mul_q30(mul_q30(mul_q30(E5, f) + E4, f) + E3, f) + E2, f) + E1, f) + E0;
    /* p in (2^29, 2^30] */
    if (n == 0u) return (uint32_t)p;
    return ((uint32_t)p + (UINT32_C(1) << (n - 1u))) >> n;
}

nsm_real nsm_exp_neg(nsm_real x)
{
    if (x >= 0) return NSM_ONE;
    uint32_t y = 0u - (uint32_t)x; /* -x without overflow, also for INT32_MIN */
    return (nsm_real)((exp_neg_q30(y) + (UINT32_C(1) << 13)) >> 14);
}

nsm_real nsm_tanh(nsm_real x)
{
    uint32_t ax = x < 0 ? 0u - (uint32_t)x : (uint32_t)x;
    uint32_t mag;
    if (ax >= (UINT32_C(16) << 16)) {
        mag = UINT32_C(1) << 16; /* 1 - tanh(16) = 2.5e-14 */
    } else {
        /* tanh|x| = (1 - e) / (1 + e), e = exp(-2|x|). The quotient is taken
         * with two 32-bit divisions (Cortex-M3 UDIV) on Q23 operands. */
        uint32_t e = exp_neg_q30(2u * ax);
        uint32_t num = ((UINT32_C(1) << 30) - e) >> 7; /* < 2^23 */
        uint32_t den = ((UINT32_C(1) << 30) + e) >> 7; /* in [2^23, 2^24] */
        uint32_t t1 = num << 8;                        /* < 2^31 */
        uint32_t q1 = t1 / den;
        uint32_t t2 = (t1 % den) << 8; /* < 2^32 */
        uint32_t q2 = t2 / den;
        uint32_t r2 = t2 % den;
        mag = (q1 << 8) + q2 + (2u * r2 >= den ? 1u : 0u);
    }
    return x < 0 ? -(nsm_real)mag : (nsm_real)mag;
}

nsm_real nsm_sqrt(nsm_real x)
{
    if (x <= 0) return 0;
    /* sqrt(x / 2^16) * 2^16 = sqrt(x * 2^16): integer square root of n < 2^47 */
    uint64_t n = (uint64_t)x << 16;
    uint64_t root = 0;
    uint64_t bit = UINT64_C(1) << 46;
    while (bit > n) bit >>= 2; /* at most 23 steps */
    while (bit != 0u) {        /* at most 24 steps */
        if (n >= root + bit) {
            n -= root + bit;
            root = (root >> 1) + bit;
        } else {
            root >>= 1;
        }
        bit >>= 2;
    }
    /* n is now the remainder x*2^16 - root^2; round to nearest */
    if (n > root) root++;
    return (nsm_real)root; /* <= sqrt(2^47) < 2^24 */
}

nsm_real nsm_div(nsm_real a, nsm_real b)
{
    if (b == 0) return a >= 0 ? NSM_REAL_MAX : NSM_REAL_MIN;
    uint64_t ua = a < 0 ? 0u - (uint64_t)(int64_t)a : (uint64_t)a;
    uint64_t ub = b < 0 ? 0u - (uint64_t)(int64_t)b : (uint64_t)b;
    /* adding floor(ub/2) rounds ties away from zero; for odd ub there are no ties */
    uint64_t q = nsm_udiv64_32((ua << 16) + (ub >> 1), (uint32_t)ub); /* ub <= 2^31; UINT32_MAX: too big */
    if (q > (uint64_t)NSM_REAL_MAX) q = (uint64_t)NSM_REAL_MAX;
    return (a < 0) != (b < 0) ? -(nsm_real)q : (nsm_real)q;
}

nsm_real nsm_from_f32_bits(uint32_t bits, int *ok)
{
    uint32_t exp = (bits >> 23) & 0xFFu;
    uint32_t man = bits & UINT32_C(0x7FFFFF);
    int neg = (bits >> 31) != 0u;
    uint32_t mag;
    if (exp == 0xFFu) { /* Inf or NaN */
        if (ok != NULL) *ok = 0;
        return 0;
    }
    if (exp == 0u) return 0; /* zero or denormal: below 2^-126 */
    man |= UINT32_C(1) << 23;
    /* value = man * 2^(exp - 150), in LSB units man * 2^(exp - 134) */
    if (exp >= 142u) {
        mag = (uint32_t)NSM_REAL_MAX; /* >= 2^15 */
    } else if (exp >= 134u) {
        mag = man << (exp - 134u); /* < 2^24 * 2^7 = 2^31 */
    } else {
        uint32_t sh = 134u - exp; /* >= 1 */
        if (sh > 25u) return 0;   /* < 2^24 / 2^26 = 1/4 LSB */
        mag = (man + (UINT32_C(1) << (sh - 1u))) >> sh;
    }
    return neg ? -(nsm_real)mag : (nsm_real)mag;
}

uint32_t nsm_to_f32_bits(nsm_real x)
{
    uint32_t sign = x < 0 ? UINT32_C(0x80000000) : 0u;
    uint32_t mag = x < 0 ? 0u - (uint32_t)x : (uint32_t)x; /* <= 2^31 */
    if (mag == 0u) return 0u;
    uint32_t msb = 31u - (uint32_t)nlz32(mag); /* msb position: one CLZ */
    uint32_t man;
    if (msb <= 23u) {
        man = mag << (23u - msb);
    } else {
        uint32_t sh = msb - 23u; /* 1..8 */
        uint32_t rem = mag & ((UINT32_C(1) << sh) - 1u);
        uint32_t half = UINT32_C(1) << (sh - 1u);
        man = mag >> sh;
        if (rem > half || (rem == half && (man & 1u) != 0u)) man++; /* ties to even */
        if (man == (UINT32_C(1) << 24)) { man >>= 1; msb++; }
    }
    /* value = mag * 2^-16: biased exponent msb - 16 + 127 */
    return sign | ((msb + 111u) << 23) | (man & UINT32_C(0x7FFFFF));
}

int32_t nsm_to_scaled_int(nsm_real x, nsm_real inv_lsb, int32_t lo, int32_t hi)
{
    int64_t p = (int64_t)x * inv_lsb; /* Q32, |p| <= 2^62 */
    uint64_t m = p < 0 ? 0u - (uint64_t)p : (uint64_t)p;
    int64_t r = (int64_t)((m + (UINT64_C(1) << 31)) >> 32); /* <= 2^30 */
    if (p < 0) r = -r;
    return r < lo ? lo : (r > hi ? hi : (int32_t)r);
}

int nsm_is_finite(nsm_real x)
{
    (void)x;
    return 1;
}

nsm_real nsm_from_float(float f)
{
    uint32_t bits;
    memcpy(&bits, &f, sizeof bits);
    if ((bits & UINT32_C(0x7FFFFFFF)) == UINT32_C(0x7F800000)) {
        return (bits >> 31) != 0u ? NSM_REAL_MIN : NSM_REAL_MAX; /* +-Inf */
    }
    return nsm_from_f32_bits(bits, NULL); /* NaN gives 0 */
}

float nsm_to_float(nsm_real x)
{
    uint32_t bits = nsm_to_f32_bits(x);
    float f;
    memcpy(&f, &bits, sizeof f);
    return f;
}

#else /* float build */

/* ------------------------------------------------------------------------
 * Float build: single-precision <math.h>.
 * ------------------------------------------------------------------------ */

/* 2*pi in three parts (Cody-Waite): P1 has 8 and P2 12 significant bits, so
 * k * P1 and k * P2 are exact for |k| < 2^12 (|x| < 25700 rad). */
#define TWO_PI_P1 6.28125f
#define TWO_PI_P2 1.935482025146484375e-3f /* 4059 / 2^21 */
#define TWO_PI_P3 (-1.7484556000744971e-7f)
#define INV_TWO_PI 0.15915494309189535f
#define PI_F 3.14159265358979f

static uint32_t f32_bits(float f)
{
    uint32_t b;
    memcpy(&b, &f, sizeof b);
    return b;
}

/* pi/2 in three parts (Cody-Waite): k * P1 and k * P2 are exact for |k| < 2^12. */
#define PIO2_P1 1.5703125f
#define PIO2_P2 4.837512969970703125e-4f
#define PIO2_P3 7.54978995489188216e-8f
#define TWO_OVER_PI 0.63661977236758134f
#define SINCOS_FAST_MAX 6000.0f

/* sin and cos of x with one range reduction: x = k pi/2 + r, |r| <= pi/4, then
 * the single-precision minimax polynomials of Cephes' sinf/cosf on r. About a
 * quarter of newlib's sinf + cosf on a Cortex-M4F; |x| beyond 6000 rad falls
 * back to libm. */
static void sincos_f(float x, float *s, float *c)
{
    if (!(x > -SINCOS_FAST_MAX && x < SINCOS_FAST_MAX)) {
        *s = sinf(x);
        *c = cosf(x);
        return;
    }
    float kf = x * TWO_OVER_PI;
    float k = (float)(int32_t)(kf >= 0.0f ? kf + 0.5f : kf - 0.5f); /* VCVT, not libm's rintf */
    float r = ((x - k * PIO2_P1) - k * PIO2_P2) - k * PIO2_P3;
    float z = r * r;
    float sr = ((-1.9515295891e-4f * z + 8.3321608736e-3f) * z - 1.6666654611e-1f) * z * r + r;
    float cr = ((2.443315711809948e-5f * z - 1.388731625493765e-3f) * z + 4.166664568298827e-2f) * z * z - 0.5f * z + 1.0f;
    int q = (int)k & 3; /* two's complement: also right for negative k */
    switch (q) {
    case 0: *s = sr; *c = cr; break;
    case 1: *s = cr; *c = -sr; break;
    case 2: *s = -sr; *c = -cr; break;
    default: *s = -cr; *c = sr; break;
    }
}

nsm_real nsm_sin(nsm_real x_rad)
{
    float s, c;
    sincos_f(x_rad, &s, &c);
    return s;
}

nsm_real nsm_cos(nsm_real x_rad)
{
    float s, c;
    sincos_f(x_rad, &s, &c);
    return c;
}

void nsm_sincos_acc(nsm_acc x_rad, nsm_acc *s, nsm_acc *c) { sincos_f(x_rad, s, c); }

void nsm_sincos_unit(nsm_acc x_rad, nsm_unit *s, nsm_unit *c) { sincos_f(x_rad, s, c); }

/* tanh as the 13/6 rational minimax approximation on [-7.9, 7.9] that Eigen
 * uses for float (generic_fast_tanh_float): |error| <= 4e-7 (measured 3.95e-7
 * against double tanh on [-20, 20]), odd, exactly +-1 beyond the clamp, NaN in
 * NaN out. Seven multiply-adds, four more and one VDIV: a fifth of newlib's
 * tanhf (which goes through expm1f) on a Cortex-M4F. */
nsm_real nsm_tanh(nsm_real x)
{
    const float clamp = 7.90531110763549805f;
    if (x > -0.0004f && x < 0.0004f) return x; /* tanh x = x - x^3/3: below 2^-24 relative */
    float xc = x > clamp ? clamp : (x < -clamp ? -clamp : x);
    float x2 = xc * xc;
    float p = -2.76076847742355e-16f;
    p = p * x2 + 2.00018790482477e-13f;
    p = p * x2 - 8.60467152213735e-11f;
    p = p * x2 + 5.12229709037114e-08f;
    p = p * x2 + 1.48572235717979e-05f;
    p = p * x2 + 6.37261928875436e-04f;
    p = p * x2 + 4.89352455891786e-03f;
    float q = 1.19825839466702e-06f;
    q = q * x2 + 1.18534705686654e-04f;
    q = q * x2 + 2.26843463243900e-03f;
    q = q * x2 + 4.89352518554385e-03f;
    return (p * xc) / q;
}

nsm_real nsm_exp_neg(nsm_real x) { return x >= 0.0f ? 1.0f : expf(x); }

nsm_real nsm_sqrt(nsm_real x) { return x > 0.0f ? sqrtf(x) : 0.0f; }

nsm_real nsm_wrap_pi(nsm_real x_rad)
{
    if (x_rad >= -PI_F && x_rad < PI_F) return x_rad;
    float k = rintf(x_rad * INV_TWO_PI);
    float r = ((x_rad - k * TWO_PI_P1) - k * TWO_PI_P2) - k * TWO_PI_P3;
    /* k may be off by one near the boundaries */
    if (r >= PI_F) r -= 2.0f * PI_F;
    else if (r < -PI_F) r += 2.0f * PI_F;
    return r;
}

nsm_real nsm_from_f32_bits(uint32_t bits, int *ok)
{
    float f;
    if ((bits & UINT32_C(0x7F800000)) == UINT32_C(0x7F800000)) { /* Inf or NaN */
        if (ok != NULL) *ok = 0;
        return 0.0f;
    }
    memcpy(&f, &bits, sizeof f);
    return f;
}

uint32_t nsm_to_f32_bits(nsm_real x) { return f32_bits(x); }

int32_t nsm_to_scaled_int(nsm_real x, nsm_real inv_lsb, int32_t lo, int32_t hi)
{
    float r = roundf(x * inv_lsb);
    int32_t i;
    if (!(r == r)) i = 0; /* NaN */
    else if (r >= 2147483648.0f) i = INT32_MAX;
    else if (r < -2147483648.0f) i = INT32_MIN;
    else i = (int32_t)r; /* in [-2^31, 2^31): exact, defined conversion */
    return i < lo ? lo : (i > hi ? hi : i);
}

int nsm_is_finite(nsm_real x) { return (f32_bits(x) & UINT32_C(0x7F800000)) != UINT32_C(0x7F800000); }

nsm_real nsm_from_float(float f) { return f; }

float nsm_to_float(nsm_real x) { return x; }

#endif
