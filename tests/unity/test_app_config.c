/* Unity tests of the application's configuration (nsm_app_config): the
 * defaults, and the exact boundary of every rule of nsm_app_config_check
 * (the last value accepted and the first one rejected). */
#include <math.h>
#include <string.h>

#include "nsm_app_config.h"
#include "nsm_proto.h"
#include "test_util.h"
#include "unity.h"

static nsm_app_config cfg;

void setUp(void) { nsm_app_default_config(&cfg); }

void tearDown(void) {}

static void ok(void) { TEST_ASSERT_EQUAL_INT(NSM_OK, nsm_app_config_check(&cfg)); }
static void rejected(void)
{
    TEST_ASSERT_EQUAL_INT(NSM_ERR_CONFIG, nsm_app_config_check(&cfg));
    setUp();
}

static void test_app_config_defaults_are_valid(void)
{
    ok();
    TEST_ASSERT_EQUAL_UINT32(1000u, cfg.tick_us);
    TEST_ASSERT_EQUAL_UINT32(3u, cfg.tx_frames_per_tick);
    TEST_ASSERT_EQUAL_UINT32(3u, cfg.feedback_timeout_ticks);
    TEST_ASSERT_EQUAL_UINT32(1u, cfg.feedback_hold_ticks);
    TEST_ASSERT_EQUAL_UINT32(50u, cfg.heartbeat_timeout_ticks);
    TEST_ASSERT_EQUAL_INT(NSM_LAW_NSMC, cfg.ctrl.law);
    TEST_ASSERT_EQUAL_INT(NSM_ERR_ARG, nsm_app_config_check(NULL));
    nsm_app_default_config(NULL); /* ignored */
}

static void test_app_config_zero_periods_and_timeouts_are_rejected(void)
{
    cfg.tick_us = 0u;
    rejected();
    cfg.approach_us = 0u;
    rejected();
    cfg.heartbeat_timeout_ticks = 0u;
    rejected();
    cfg.feedback_timeout_ticks = 0u;
    rejected();
    cfg.enable_timeout_ticks = 0u;
    rejected();
    cfg.status_period_ticks = 0u;
    rejected();
    cfg.telemetry_period_ticks = 0u;
    rejected();
    cfg.error_passive_ticks = 0u;
    rejected();
    cfg.hold_us = 0u; /* no hold is fine */
    cfg.laps = 0u;
    ok();
}

static void test_app_config_hold_must_be_shorter_than_the_feedback_timeout(void)
{
    cfg.feedback_hold_ticks = cfg.feedback_timeout_ticks - 1u;
    ok();
    cfg.feedback_hold_ticks = cfg.feedback_timeout_ticks;
    rejected();
    cfg.feedback_hold_ticks = 0u;
    cfg.feedback_timeout_ticks = UINT32_MAX - 2u; /* the largest the saturating ages can tell apart */
    ok();
    cfg.feedback_timeout_ticks = UINT32_MAX - 1u;
    rejected();
}

static void test_app_config_the_budget_must_fit_both_torques(void)
{
    cfg.tx_frames_per_tick = 2u;
    ok();
    cfg.tx_frames_per_tick = 1u;
    rejected();
}

static void test_app_config_thresholds_must_be_positive_and_finite(void)
{
    cfg.max_jump_rad = 0;
    rejected();
    cfg.qd_max_rad_s = 0;
    rejected();
    cfg.max_dqd_rad_s = nsm_neg(tu_r(1.0));
    rejected();
    cfg.max_jump_rad = tu_r(1e-4);
    ok();
#if !TU_FIXED
    cfg.qd_max_rad_s = (nsm_real)INFINITY;
    rejected();
    cfg.max_dqd_rad_s = (nsm_real)NAN;
    rejected();
#endif
}

static void test_app_config_tracking_error_bound_from_0_to_10_m(void)
{
    cfg.track_err_max_m = 0; /* off */
    ok();
    cfg.track_err_max_m = tu_r(10.0);
    ok();
    cfg.track_err_max_m = tu_r(10.01);
    rejected();
    cfg.track_err_max_m = tu_r(-0.01);
    rejected();
}

static void test_app_config_path_and_laps(void)
{
    cfg.path.kind = (nsm_traj_kind)99;
    rejected();
    cfg.laps = 1u;
    ok();
    cfg.laps = 1u;
    cfg.path.duration_us = 0u; /* laps of an endless path */
    rejected();
    cfg.reset_weights_at_tracking = 1;
    ok();
    cfg.reset_weights_at_tracking = 2;
    rejected();
}

static void test_app_config_joint_limits_must_be_an_interval(void)
{
    cfg.q_min_rad[1] = cfg.q_max_rad[1];
    rejected();
    cfg.q_min_rad[0] = tu_r(3.2);
    rejected();
    cfg.q_min_rad[0] = tu_r(-0.1);
    cfg.q_max_rad[0] = tu_r(0.1);
    ok();
}

static void test_app_config_workspace_must_be_an_annulus(void)
{
    /* (r_min == r_max was a case of test_app_invalid_config_is_rejected_and_latched) */
    cfg.r_min_m = cfg.r_max_m;
    rejected();
    cfg.r_min_m = nsm_neg(tu_r(0.01));
    rejected();
    cfg.r_min_m = 0;
    ok();
}

static void test_app_config_torque_limits_must_be_sendable(void)
{
    cfg.ctrl.tau_max_Nm[1] = nsm_from_int(NSM_PROTO_TORQUE_MAX_NM);
    ok();
    cfg.ctrl.tau_max_Nm[1] = nsm_add(nsm_from_int(NSM_PROTO_TORQUE_MAX_NM), tu_r(0.5));
    rejected();
}

static void test_app_config_start_offset_must_be_finite(void)
{
    cfg.start_offset_m.v[0] = tu_r(-0.05);
    ok();
#if !TU_FIXED
    cfg.start_offset_m.v[1] = (nsm_real)NAN;
    rejected();
#endif
}

int main(void)
{
    UNITY_BEGIN();
    RUN_TEST(test_app_config_defaults_are_valid);
    RUN_TEST(test_app_config_zero_periods_and_timeouts_are_rejected);
    RUN_TEST(test_app_config_hold_must_be_shorter_than_the_feedback_timeout);
    RUN_TEST(test_app_config_the_budget_must_fit_both_torques);
    RUN_TEST(test_app_config_thresholds_must_be_positive_and_finite);
    RUN_TEST(test_app_config_tracking_error_bound_from_0_to_10_m);
    RUN_TEST(test_app_config_path_and_laps);
    RUN_TEST(test_app_config_joint_limits_must_be_an_interval);
    RUN_TEST(test_app_config_workspace_must_be_an_annulus);
    RUN_TEST(test_app_config_torque_limits_must_be_sendable);
    RUN_TEST(test_app_config_start_offset_must_be_finite);
    return UNITY_END();
}
