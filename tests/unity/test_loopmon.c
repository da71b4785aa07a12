/* Unity tests of the loop-health monitor (nsm_loopmon): each check against a signal whose answer is
 * known: how many ticks a constant saturation takes to trip (from the filter's closed form), a line
 * above / below the high-pass corner, an error that grows after converging, and the settle time. */
#include <math.h>

#include "nsm_loopmon.h"
#include "test_util.h"
#include "unity.h"

void setUp(void) {}
void tearDown(void) {}

#define PI 3.14159265358979

static nsm_loopmon_config cfg(void)
{
    nsm_loopmon_config c;
    c.settle_ticks = 100u;
    c.tau_s = tu_r(0.2);
    c.sat_duty_max = tu_r(0.25);
    c.osc_hp_hz = tu_r(20.0);
    c.osc_max_frac = tu_r(0.1);
    c.div_ratio = tu_r(20.0);
    c.div_floor_m = tu_r(0.002);
    return c;
}

static const double LIM1 = 50.0, LIM2 = 20.0;

static nsm_vec2 v2(double a, double b)
{
    nsm_vec2 v = {{tu_r(a), tu_r(b)}};
    return v;
}

/* Run n ticks of tau(k), dx(k); returns the tick (1-based) of the first fault, 0 if none; *f the fault. */
typedef void (*signal_fn)(unsigned k, double *tau1, double *tau2, double *dx);
static unsigned run(const nsm_loopmon_config *c, signal_fn sig, unsigned n, nsm_fault *f)
{
    nsm_loopmon m;
    const nsm_real lim[2] = {tu_r(LIM1), tu_r(LIM2)};
    nsm_loopmon_init(&m, c, tu_r(1e-3), lim);
    *f = NSM_FAULT_NONE;
    for (unsigned k = 0; k < n; k++) {
        double t1, t2, dx;
        nsm_vec2 tau, e;
        sig(k, &t1, &t2, &dx);
        tau = v2(t1, t2);
        e = v2(dx, 0.0);
        *f = nsm_loopmon_step(&m, c, &tau, &e);
        if (*f != NSM_FAULT_NONE) return k + 1u;
    }
    return 0u;
}

static void smooth(unsigned k, double *t1, double *t2, double *dx)
{
    double t = k * 1e-3;
    *t1 = 30.0 * sin(2 * PI * 0.4 * t); /* the circle's torques: large but slow */
    *t2 = 15.0 * cos(2 * PI * 0.4 * t);
    *dx = 4e-4;
}

static void test_loopmon_a_smooth_loop_never_trips(void)
{
    nsm_loopmon_config c = cfg();
    nsm_fault f;
    TEST_ASSERT_EQUAL_UINT32(0u, run(&c, smooth, 20000u, &f));
}

static void saturated2(unsigned k, double *t1, double *t2, double *dx)
{
    smooth(k, t1, t2, dx);
    *t2 = LIM2; /* joint 2 at its limit from the start (no step: the high-pass sees a constant) */
}

static void test_loopmon_saturation_trips_when_the_filtered_duty_crosses_its_limit(void)
{
    nsm_loopmon_config c = cfg();
    nsm_fault f;
    /* duty after n saturated ticks: 1 - (1 - a)^n, a = 1e-3 / 0.2; crosses 0.25 at n = ln(0.75)/ln(1 - a) */
    double a = 1e-3 / 0.2;
    unsigned want = (unsigned)ceil(log(0.75) / log(1.0 - a));
    unsigned got;
    c.settle_ticks = 0u;
    got = run(&c, saturated2, 5000u, &f);
    TEST_ASSERT_EQUAL_INT(NSM_FAULT_TORQUE_SATURATION, f);
    TEST_ASSERT_UINT32_WITHIN(2u, want, got);
    c.settle_ticks = 1000u; /* armed after settle: the duty is past its limit by then, trips at once */
    TEST_ASSERT_EQUAL_UINT32(1001u, run(&c, saturated2, 5000u, &f));
    c.sat_duty_max = 0; /* check off */
    c.osc_max_frac = 0;
    c.div_ratio = 0;
    TEST_ASSERT_EQUAL_UINT32(0u, run(&c, saturated2, 5000u, &f));
}

static double g_amp, g_hz;
static void line2(unsigned k, double *t1, double *t2, double *dx)
{
    smooth(k, t1, t2, dx);
    if (k >= 1000u) *t2 += g_amp * sin(2 * PI * g_hz * k * 1e-3);
}

static void test_loopmon_oscillation_trips_on_a_72_hz_line_not_on_a_slow_one(void)
{
    nsm_loopmon_config c = cfg();
    nsm_fault f;
    unsigned got;
    /* 72 Hz, 4 N*m amplitude on joint 2: high-passed at 20 Hz it keeps |H| = 72/sqrt(72^2+20^2) of it;
     * RMS 4 |H| / sqrt(2) = 2.72 N*m > 0.1 x 20 N*m: trips, within half a second */
    g_amp = 4.0;
    g_hz = 72.0;
    got = run(&c, line2, 5000u, &f);
    TEST_ASSERT_EQUAL_INT(NSM_FAULT_OSCILLATION, f);
    TEST_ASSERT_TRUE(got > 1000u && got - 1000u < 500u);
    /* 2 N*m at 72 Hz: RMS 1.36 N*m < 2 N*m: no trip */
    g_amp = 2.0;
    TEST_ASSERT_EQUAL_UINT32(0u, run(&c, line2, 8000u, &f));
    /* 4 N*m at 2 Hz (a slow swing the path may ask for): |H| = 0.0995, RMS 0.28 N*m: no trip */
    g_amp = 4.0;
    g_hz = 2.0;
    TEST_ASSERT_EQUAL_UINT32(0u, run(&c, line2, 8000u, &f));
}

static void growing(unsigned k, double *t1, double *t2, double *dx)
{
    smooth(k, t1, t2, dx);
    /* converges from 5 mm to 0.3 mm by 3 s, then grows 2 mm/s from 5 s on */
    *dx = k < 3000u ? 5e-3 - (5e-3 - 3e-4) * k / 3000.0 : 3e-4;
    if (k >= 5000u) *dx += 2e-3 * (k - 5000u) * 1e-3;
}

static void test_loopmon_divergence_trips_at_the_ratio_of_the_converged_error(void)
{
    nsm_loopmon_config c = cfg();
    nsm_fault f;
    /* converged to about 0.3 mm: threshold max(2 mm, 20 x 0.3 mm) = 6 mm, reached by the growth
     * (0.3 + 2 t) mm at t = 2.85 s, plus the filter's lag (0.2 s at 2 mm/s: 0.4 mm, about 0.2 s) */
    unsigned got = run(&c, growing, 12000u, &f);
    TEST_ASSERT_EQUAL_INT(NSM_FAULT_TRACKING_DIVERGED, f);
    TEST_ASSERT_UINT32_WITHIN(120u, 5000u + 2850u + 200u, got);
    c.div_floor_m = tu_r(0.010); /* a 10 mm floor: trips at (10 - 0.3) / 2 s + lag */
    got = run(&c, growing, 12000u, &f);
    TEST_ASSERT_UINT32_WITHIN(120u, 5000u + 4850u + 200u, got);
}

static void saturated_early(unsigned k, double *t1, double *t2, double *dx)
{
    smooth(k, t1, t2, dx);
    /* the reaching transient: at the limit for 60 ms, then down to the path's torque within 200 ms
     * (before settle_ticks ends the duty has decayed) */
    if (k < 60u)
        *t1 = LIM1;
    else if (k < 260u)
        *t1 += (LIM1 - *t1) * (260.0 - k) / 200.0;
}

static void test_loopmon_ignores_the_reaching_transient_and_restarts(void)
{
    nsm_loopmon_config c = cfg();
    nsm_loopmon m;
    const nsm_real lim[2] = {tu_r(LIM1), tu_r(LIM2)};
    nsm_vec2 tau = v2(LIM1, 0.0), e = v2(0.05, 0.0);
    nsm_fault f;
    c.settle_ticks = 1000u;
    TEST_ASSERT_EQUAL_UINT32(0u, run(&c, saturated_early, 5000u, &f));
    c.settle_ticks = 100u;
    nsm_loopmon_init(&m, &c, tu_r(1e-3), lim);
    for (unsigned k = 0; k < 100u; k++) TEST_ASSERT_EQUAL_INT(NSM_FAULT_NONE, nsm_loopmon_step(&m, &c, &tau, &e));
    TEST_ASSERT_TRUE(tu_d(m.duty) > 0.3); /* the filters ran during settle */
    nsm_loopmon_restart(&m);
    TEST_ASSERT_EQUAL_UINT32(0u, m.ticks);
    TEST_ASSERT_TRUE(tu_d(m.duty) == 0.0 && tu_d(m.err_ms) == 0.0);
}

static void test_loopmon_config_is_checked(void)
{
    nsm_loopmon_config c = cfg();
    TEST_ASSERT_TRUE(nsm_loopmon_config_ok(&c));
    c.tau_s = 0;
    TEST_ASSERT_FALSE(nsm_loopmon_config_ok(&c));
    c = cfg();
    c.sat_duty_max = tu_r(1.5);
    TEST_ASSERT_FALSE(nsm_loopmon_config_ok(&c));
    c = cfg();
    c.osc_hp_hz = tu_r(-1.0);
    TEST_ASSERT_FALSE(nsm_loopmon_config_ok(&c));
    c = cfg();
    c.div_ratio = tu_r(-1.0);
    TEST_ASSERT_FALSE(nsm_loopmon_config_ok(&c));
}

int main(void)
{
    UNITY_BEGIN();
    RUN_TEST(test_loopmon_a_smooth_loop_never_trips);
    RUN_TEST(test_loopmon_saturation_trips_when_the_filtered_duty_crosses_its_limit);
    RUN_TEST(test_loopmon_oscillation_trips_on_a_72_hz_line_not_on_a_slow_one);
    RUN_TEST(test_loopmon_divergence_trips_at_the_ratio_of_the_converged_error);
    RUN_TEST(test_loopmon_ignores_the_reaching_transient_and_restarts);
    RUN_TEST(test_loopmon_config_is_checked);
    return UNITY_END();
}
