/* Closed-loop Unity tests: the firmware controller (this build: float or
 * fixed) against the analytic Table 1 arm (RK4, horizontal plane), on the
 * paper's circle from 5 cm off, at 0% and 90% Jacobian uncertainty. */
#include <math.h>

#include "closed_loop.h"
#include "test_util.h"
#include "unity.h"

void setUp(void) {}
void tearDown(void) {}

/* can_loop = 1: the loop as it runs over CAN (a 2^20-count encoder, the drive's
 * 1000 rad/s PLL velocity estimate, one tick between sample and torque). */
static cl_result run_loop(nsm_preset p, nsm_law law, double k, int use_reference, int can_loop)
{
    cl_scenario s;
    cl_result r;
    cl_default(&s, p);
    s.cfg.law = law;
    s.use_reference = use_reference;
    if (can_loop) {
        cl_set_realistic(&s);
        s.cpr = 1048576ul;
    }
    cl_set_uncertainty(&s, k);
    TEST_ASSERT_EQUAL_INT(0, cl_run(&s, &r));
    printf("  %-7s law %d %s Jh x%.1f: RMS %.4f mm (t>=1 s %.4f mm, max %.4f mm), TV %.1f / %.1f N*m/s, peak %.1f / %.1f N*m\n",
           nsm_ctrl_preset_name(p), (int)law, can_loop ? "CAN loop" : "ideal   ", k, r.rms_all_m * 1e3, r.rms_after_m * 1e3, r.max_after_m * 1e3, r.tv_Nm_s[0],
           r.tv_Nm_s[1], r.peak_tau_Nm[0], r.peak_tau_Nm[1]);
    return r;
}

static cl_result run(nsm_preset p, nsm_law law, double k, int use_reference)
{
    return run_loop(p, law, k, use_reference, 0);
}

static void check_tracks_in(double k, int can_loop, double tv_limit)
{
    cl_result r = run_loop(NSM_PRESET_TUNED, NSM_LAW_NSMC, k, 0, can_loop);
    TU_ASSERT_BELOW(r.rms_after_m, 0.5e-3);
    TU_ASSERT_BELOW(r.max_after_m, 2.0e-3);
    TU_ASSERT_BELOW(r.rms_all_m, 15e-3); /* it did start 5 cm away and converged */
    TEST_ASSERT_EQUAL_INT(0, r.ctrl_errors);
    /* no chattering: the torque's total variation (a perfect tracker needs
     * 4.6 N*m/s) stays below a bound measured for this loop (docs/design.md) */
    TU_ASSERT_BELOW(r.tv_Nm_s[0] + r.tv_Nm_s[1], tv_limit);
    /* In the loop the gains were tuned for (the CAN loop), this build tracks
     * with at most twice the error of the exact (double) law, plus 10 um:
     * below a 2^20-count encoder's resolution at the tip. (Without the
     * loop's delay, at 0.1x, the loop is near its stability margin and the
     * double law may drift off: docs/design.md.) */
    if (can_loop) {
        cl_result ref = run_loop(NSM_PRESET_TUNED, NSM_LAW_NSMC, k, 1, can_loop);
        TU_ASSERT_BELOW(r.rms_after_m, 2.0 * ref.rms_after_m + 10e-6);
    }
}

static void check_tracks(double k)
{
    /* ideal sensors, no delay: measured 4-9 N*m/s, but 65 N*m/s at 0.1x, where this
     * loop (not the one the gains were tuned for) sits near its margin */
    check_tracks_in(k, 0, 100.0);
    check_tracks_in(k, 1, 500.0); /* the CAN loop: measured <= 217 N*m/s */
}

/* The envelope preset (online Jacobian-scale estimate): in the CAN loop over 20 s it converges well
 * below the tuned preset's plateau (about 0.42 mm at 0.1x, 0.36 mm at 1.9x over the same run) at both
 * ends of the 90% uncertainty and at 1x; measured in the SIL over 60 s: 0.03 / 0.04 mm. */
static void check_envelope_converges(double k)
{
    cl_scenario s;
    cl_result r;
    cl_default(&s, NSM_PRESET_ENVELOPE);
    cl_set_realistic(&s);
    s.cpr = 1048576ul;
    s.duration_s = 20.0;
    s.metric_from_s = 10.0;
    cl_set_uncertainty(&s, k);
    TEST_ASSERT_EQUAL_INT(0, cl_run(&s, &r));
    printf("  envelope CAN loop Jh x%.1f, 20 s: RMS t>=10 s %.4f mm, max %.4f mm, TV %.1f / %.1f N*m/s\n", k,
           r.rms_after_m * 1e3, r.max_after_m * 1e3, r.tv_Nm_s[0], r.tv_Nm_s[1]);
    TU_ASSERT_BELOW(r.rms_after_m, 0.1e-3);
    TU_ASSERT_BELOW(r.max_after_m, 0.3e-3);
    TEST_ASSERT_EQUAL_INT(0, r.ctrl_errors);
}

static void test_closed_loop_envelope_preset_converges_far_below_the_tuned_plateau(void)
{
    check_envelope_converges(0.1);
    check_envelope_converges(1.0);
    check_envelope_converges(1.9);
}

static void test_closed_loop_tuned_tracks_circle_exact_jacobian(void) { check_tracks(1.0); }
static void test_closed_loop_tuned_tracks_circle_jacobian_x0_1(void) { check_tracks(0.1); }
static void test_closed_loop_tuned_tracks_circle_jacobian_x1_9(void) { check_tracks(1.9); }

static void test_closed_loop_pd_baseline_is_ten_times_worse_under_90pct(void)
{
    const double ks[2] = {0.1, 1.9};
    for (int i = 0; i < 2; i++) {
        cl_result nsmc = run_loop(NSM_PRESET_TUNED, NSM_LAW_NSMC, ks[i], 0, 1);
        cl_result pd = run_loop(NSM_PRESET_TUNED, NSM_LAW_PD, ks[i], 0, 1);
        TU_ASSERT_ABOVE(pd.rms_after_m, 10.0 * nsmc.rms_after_m);
    }
}

static void test_closed_loop_paper_gains_do_not_reach_submm_under_90pct(void)
{
    /* docs/design.md: K_i = 0.01 m/s^2 cannot hold S_e = 0 when Jh is off by
     * 1.9x: the sliding integral must absorb (1 - 1/k) Xd_dot, whose rate is
     * ~0.3 m/s^2. The paper's gains keep ~30 mm of error; recorded here. */
    cl_result b = run(NSM_PRESET_PAPER_B, NSM_LAW_NSMC, 1.9, 0);
    TU_ASSERT_ABOVE(b.rms_after_m, 10e-3);
    cl_result a0 = run(NSM_PRESET_PAPER_A, NSM_LAW_NSMC, 1.0, 0);
    TU_ASSERT_BELOW(a0.rms_after_m, 5e-3); /* without uncertainty they do track */
}

int main(void)
{
    UNITY_BEGIN();
    RUN_TEST(test_closed_loop_tuned_tracks_circle_exact_jacobian);
    RUN_TEST(test_closed_loop_tuned_tracks_circle_jacobian_x0_1);
    RUN_TEST(test_closed_loop_tuned_tracks_circle_jacobian_x1_9);
    RUN_TEST(test_closed_loop_pd_baseline_is_ten_times_worse_under_90pct);
    RUN_TEST(test_closed_loop_paper_gains_do_not_reach_submm_under_90pct);
    RUN_TEST(test_closed_loop_envelope_preset_converges_far_below_the_tuned_plateau);
    return UNITY_END();
}
